"""The stand-in's parameter table: the ArduCopter parameters landerd and its tools touch.

Defaults are those a real ArduCopter 4.7-dev SITL reports after ``-w`` with ArduPilot's
``copter.parm`` (../shared/reference/ardupilot-sitl/A_builtin_params.csv), with the MAVLink
parameter type it reports, so that a stand-in started without a parameter file looks like a
freshly wiped SITL: GUID_OPTIONS 0, ATC_ANGLE_BOOST 1, GPS navigation. A ``.parm`` file (the
format ArduPilot's ``--defaults`` reads, e.g. ``landerd/sim/sitl_params.parm``) overrides them.
"""

from __future__ import annotations

import math
import struct
from pathlib import Path

# The parameters the simulator's autopilots (stand-in and SITL) boot with.
SITL_PARAMS = Path(__file__).resolve().parent / "sitl_params.parm"

# MAV_PARAM_TYPE
INT8, INT16, INT32, REAL32 = 2, 4, 6, 9

# name, value, MAV_PARAM_TYPE (as the real SITL reports them)
DEFAULTS: tuple[tuple[str, float, int], ...] = (
    ("FORMAT_VERSION", 120, INT16),
    ("FRAME_CLASS", 1, INT8),
    ("FRAME_TYPE", 0, INT8),
    ("MAV_SYSID", 1, INT16),
    ("MAV_GCS_SYSID", 255, INT16),
    ("GUID_OPTIONS", 0, INT32),
    ("GUID_TIMEOUT", 3.0, REAL32),
    ("MOT_THST_HOVER", 0.39, REAL32),
    ("MOT_HOVER_LEARN", 2, INT8),
    ("MOT_THST_EXPO", 0.65, REAL32),
    ("MOT_SPIN_ARM", 0.10, REAL32),
    ("MOT_SPIN_MIN", 0.15, REAL32),
    ("MOT_SPIN_MAX", 0.95, REAL32),
    ("MOT_PWM_MIN", 1000, INT16),
    ("MOT_PWM_MAX", 2000, INT16),
    ("MOT_SPOOL_TIME", 0.5, REAL32),
    ("MOT_SAFE_TIME", 1.0, REAL32),
    ("ATC_ANGLE_BOOST", 1, INT8),
    ("ATC_INPUT_TC", 0.15, REAL32),
    ("ATC_ACCEL_R_MAX", 110000.0, REAL32),
    ("ATC_ACCEL_P_MAX", 110000.0, REAL32),
    ("ATC_ACCEL_Y_MAX", 27000.0, REAL32),
    ("ATC_ANG_RLL_P", 4.5, REAL32),
    ("ATC_ANG_PIT_P", 4.5, REAL32),
    ("ATC_ANG_YAW_P", 4.5, REAL32),
    ("ATC_RATE_FF_ENAB", 1, INT8),
    ("ATC_RAT_RLL_P", 0.135, REAL32),
    ("ATC_RAT_RLL_I", 0.135, REAL32),
    ("ATC_RAT_RLL_D", 0.0036, REAL32),
    ("ATC_RAT_PIT_P", 0.135, REAL32),
    ("ATC_RAT_PIT_I", 0.135, REAL32),
    ("ATC_RAT_PIT_D", 0.0036, REAL32),
    ("ATC_RAT_YAW_P", 0.30, REAL32),
    ("ATC_RAT_YAW_I", 0.02, REAL32),
    ("ATC_SLEW_YAW", 6000.0, REAL32),
    ("ANGLE_MAX", 3000, INT16),
    ("WPNAV_SPEED", 1000.0, REAL32),
    ("WPNAV_SPEED_UP", 250.0, REAL32),
    ("WPNAV_SPEED_DN", 150.0, REAL32),
    ("WPNAV_ACCEL", 250.0, REAL32),
    ("WPNAV_ACCEL_Z", 100.0, REAL32),
    ("PILOT_SPEED_UP", 250, INT16),
    ("PILOT_SPEED_DN", 0, INT16),
    ("PILOT_ACCEL_Z", 250, INT16),
    ("PSC_POSZ_P", 1.0, REAL32),
    ("PSC_VELZ_P", 5.0, REAL32),
    ("PSC_ACCZ_P", 0.5, REAL32),
    ("PSC_ACCZ_I", 1.0, REAL32),
    ("PSC_POSXY_P", 1.0, REAL32),
    ("PSC_VELXY_P", 2.0, REAL32),
    ("LAND_SPEED", 50, INT16),
    ("LAND_SPEED_HIGH", 0, INT16),
    ("LAND_ALT_LOW", 1000, INT16),
    ("DISARM_DELAY", 10, INT8),
    ("ARMING_CHECK", 1, INT32),
    ("SIM_IMU_COUNT", 2, INT8),
    ("FS_EKF_ACTION", 1, INT8),
    ("FS_EKF_THRESH", 0.8, REAL32),
    ("FS_THR_ENABLE", 1, INT8),
    ("FS_GCS_ENABLE", 0, INT8),
    ("AHRS_EKF_TYPE", 3, INT8),
    ("EK3_SRC1_POSXY", 3, INT8),
    ("EK3_SRC1_VELXY", 3, INT8),
    ("EK3_SRC1_POSZ", 1, INT8),
    ("EK3_SRC1_VELZ", 3, INT8),
    ("EK3_SRC1_YAW", 1, INT8),
    ("VISO_TYPE", 0, INT8),
    ("VISO_DELAY_MS", 10, INT16),
    ("GPS1_TYPE", 1, INT8),
    ("SIM_GPS1_ENABLE", 1, INT8),
    ("SIM_OPOS_LAT", -35.363262, REAL32),
    ("SIM_OPOS_LNG", 149.165237, REAL32),
    ("SIM_OPOS_ALT", 584.0, REAL32),
    ("SERVO1_FUNCTION", 33, INT16),
    ("SERVO2_FUNCTION", 34, INT16),
    ("SERVO3_FUNCTION", 35, INT16),
    ("SERVO4_FUNCTION", 36, INT16),
    ("SIM_RATE_HZ", 1200, INT16),
    ("SCHED_LOOP_RATE", 400, INT16),
    ("TKOFF_SLEW_TIME", 2.0, REAL32),
    ("RTL_ALT", 1500, INT32),
)


def as_float32(value: float) -> float:
    """The value as the autopilot stores and sends it (PARAM_VALUE carries a float32)."""
    return struct.unpack("<f", struct.pack("<f", float(value)))[0]


class ParamTable:
    """Named parameters in a fixed order (PARAM_VALUE's param_index), with their types."""

    def __init__(self, overrides: dict[str, float] | None = None) -> None:
        self._names = [name for name, _, _ in DEFAULTS]
        self._types = {name: kind for name, _, kind in DEFAULTS}
        self._values: dict[str, float] = {}
        for name, value, _ in DEFAULTS:
            self._values[name] = self._coerce(name, value)
        for name, value in (overrides or {}).items():
            self.set(name, value, create=True)

    def _coerce(self, name: str, value: float) -> float:
        if self._types[name] == REAL32:
            return as_float32(value)
        return float(round(value))

    def __contains__(self, name: str) -> bool:
        return name in self._values

    def __len__(self) -> int:
        return len(self._names)

    def __getitem__(self, name: str) -> float:
        return self._values[name]

    @property
    def names(self) -> list[str]:
        return list(self._names)

    def type_of(self, name: str) -> int:
        return self._types[name]

    def index_of(self, name: str) -> int:
        return self._names.index(name)

    def name_at(self, index: int) -> str | None:
        return self._names[index] if 0 <= index < len(self._names) else None

    def set(self, name: str, value: float, create: bool = False) -> bool:
        """Set a parameter; an unknown name is refused (``create``: added as REAL32)."""
        if not math.isfinite(float(value)):
            return False
        if name not in self._values:
            if not create:
                return False
            self._names.append(name)
            self._types[name] = REAL32
        self._values[name] = self._coerce(name, value)
        return True


def load_parm_file(path: str | Path) -> dict[str, float]:
    """Read an ArduPilot ``.parm`` file: ``NAME VALUE`` (or ``NAME,VALUE``) lines, ``#`` comments."""
    out: dict[str, float] = {}
    for lineno, raw in enumerate(Path(path).read_text().splitlines(), 1):
        line = raw.split("#", 1)[0].strip()
        if not line:
            continue
        parts = line.replace(",", " ").split()
        if len(parts) != 2:
            raise ValueError(f"{path}:{lineno}: expected 'NAME VALUE', got {raw!r}")
        try:
            out[parts[0]] = float(parts[1])
        except ValueError:
            raise ValueError(f"{path}:{lineno}: {parts[1]!r} is not a number") from None
    return out
