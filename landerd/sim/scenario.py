"""Landing scenarios: YAML files loaded into frozen dataclasses, validated like the config.

The field names are a contract (issue 4); fields beyond it are extensions with defaults, so a
file written to the contract loads unchanged. A bad value is one :class:`ConfigError` naming
the file and the dotted key, e.g. ``gusty.yaml: platform.motion.type: must be one of ...``.

Built-in scenarios live in ``landerd/sim/scenarios/*.yaml``; :func:`resolve_scenarios` turns
``paper`` / ``all`` / file paths into scenarios.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import yaml

from landerd.config import ConfigError, config_from_dict, param, section

BUILTIN_DIR = Path(__file__).resolve().parent / "scenarios"
# Table I of the paper: static / moving at 1 m/s, each without and with an obstacle.
PAPER = ("static", "static_obstacle", "moving", "moving_obstacle")


@dataclass(frozen=True)
class DroneStart:
    start: tuple[float, ...] = param((0.0, 0.0, 0.0), length=3, doc="m; z below the gear rests")
    yaw: float = param(0.0, doc="rad")


@dataclass(frozen=True)
class Deck:
    size: tuple[float, ...] = param((0.8, 0.8), gt=0, length=2, doc="m, footprint lx, ly")
    height: float = param(0.3, ge=0, doc="m, deck top above the ground")


@dataclass(frozen=True)
class Motion:
    """Platform path; the deck stays axis-aligned (yaw 0), like a cart pushed without turning."""

    type: Literal["static", "line", "circle", "waypoints", "random"] = param("static")
    start: tuple[float, ...] = param((3.0, 0.0), length=2, doc="m (static, line, random)")
    velocity: tuple[float, ...] = param((0.0, 0.0), length=2, doc="m/s (line; random: heading)")
    center: tuple[float, ...] = param((0.0, 0.0), length=2, doc="m (circle)")
    radius: float = param(2.0, gt=0, doc="m (circle)")
    speed: float = param(1.0, ge=0, doc="m/s (circle, waypoints, random)")
    points: tuple[tuple[float, ...], ...] = param((), doc="[[x, y], ...] (waypoints)")
    turn_std: float = param(0.5, ge=0, doc="rad/s, std of the wandering turn rate (random)")
    # extensions
    phase: float = param(0.0, doc="rad, start angle on the circle")
    speed_std: float = param(0.0, ge=0, doc="m/s, std of the speed wander (random)")
    turn_tau: float = param(1.0, gt=0, doc="s, correlation time of the turn rate (random)")
    start_time: float = param(0.0, ge=0, doc="s, the platform waits until then")

    def _check(self) -> Iterator[tuple[str, str]]:
        for i, pt in enumerate(self.points):
            if len(pt) != 2:
                yield f"points[{i}]", f"must have 2 elements, got {len(pt)}"
        if self.type == "waypoints" and len(self.points) < 2:
            yield "points", "waypoints need at least 2 points"


@dataclass(frozen=True)
class Platform:
    deck: Deck = section(Deck)
    motion: Motion = section(Motion)


@dataclass(frozen=True)
class Obstacle:
    """A vertical cylinder standing on the ground."""

    position: tuple[float, ...] = param((0.0, 0.0), length=2, doc="m")
    radius: float = param(0.2, gt=0, doc="m")
    height: float = param(10.0, gt=0, doc="m (extension)")


@dataclass(frozen=True)
class Wind:
    mean: tuple[float, ...] = param((0.0, 0.0, 0.0), length=3, doc="m/s, air velocity")
    gust_std: float = param(0.0, ge=0, doc="m/s per axis (Ornstein-Uhlenbeck)")
    gust_tau: float = param(1.5, gt=0, doc="s, gust correlation time (extension)")


@dataclass(frozen=True)
class Dropout:
    object: Literal["drone", "platform"] = param("drone")
    start: float = param(0.0, ge=0, doc="s")
    end: float = param(0.0, ge=0, doc="s")

    def _check(self) -> Iterator[tuple[str, str]]:
        if self.end < self.start:
            yield "end", f"must be >= start ({self.start})"


@dataclass(frozen=True)
class Mocap:
    rate: float = param(100.0, gt=0, le=1000, doc="Hz")
    latency: float = param(0.01, ge=0, le=1.0, doc="s, capture to delivery")
    position_std: float = param(0.001, ge=0, doc="m")
    attitude_std: float = param(0.005, ge=0, doc="rad")
    dropouts: tuple[Dropout, ...] = param(())


@dataclass(frozen=True)
class Truth:
    """How the simulated airframe differs from the controller's model (the vehicle config)."""

    mass_scale: float = param(1.03, gt=0)
    thrust_scale: float = param(0.97, gt=0)
    inertia_scale: float = param(1.0, gt=0)
    # extensions
    motor_tau: float = param(0.03, ge=0, doc="s, first-order rotor thrust lag")
    drag: tuple[float, ...] = param((0.25, 0.25, 0.15), ge=0, length=3, doc="1/s, linear drag")
    physics_rate: float = param(400.0, ge=200, le=5000, doc="Hz, RK4 and inner rate loop")
    rate_gains: tuple[float, ...] = param(
        (18.0, 18.0, 8.0), gt=0, length=3, doc="1/s, rate-loop P (roll, pitch, yaw)"
    )
    rate_integral: float = param(1.0, ge=0, doc="1/s, rate-loop I relative to P (ArduPilot: I = P)")
    gyro_std: float = param(0.002, ge=0, doc="rad/s, autopilot gyro noise (telemetry)")
    gyro_filter_hz: float = param(
        0.0, ge=0, doc="Hz, rate-loop gyro low-pass (ArduPilot INS_GYRO_FILTER is 20); 0: none"
    )
    accel_std: float = param(
        0.2, ge=0, doc="m/s^2, accelerometer noise per HIGHRES_IMU sample (after the filter)"
    )
    accel_bias: tuple[float, ...] = param(
        (0.08, -0.06, 0.0), length=3, doc="m/s^2, body FLU, the accelerometer's calibration error"
    )
    accel_filter_hz: float = param(
        20.0, gt=0, doc="Hz, the accelerometer's low-pass (ArduPilot INS_ACCEL_FILTER)"
    )
    hover_throttle: float | None = param(
        None, gt=0, lt=1, doc="MOT_THST_HOVER the autopilot reports; null: nominal airframe's"
    )
    # the airframe's own aerodynamics (landerd/sim/airframe.py), none of them in the controller
    motor_scales: tuple[float, ...] = param(
        (1.0, 1.0, 1.0, 1.0), gt=0, length=4, doc="each rotor's thrust, x (Quad X order)"
    )
    rotor_drag: float = param(
        0.01, ge=0, doc="s/m, blade-flapping drag: thrust x air velocity, body x-y"
    )
    ground_effect_body: float = param(
        0.5, ge=0, doc="K_b, the body term of the truth's per-rotor ground-effect law"
    )
    command_delay: float = param(
        0.0, ge=0, le=0.2, doc="s, companion to autopilot: each setpoint arrives this late"
    )


@dataclass(frozen=True)
class Operator:
    """When the simulated operator commands (extension)."""

    arm: float = param(0.5, ge=0, doc="s")
    land: float = param(7.0, ge=0, doc="s")
    land_retries: int = param(2, ge=0, doc="'land' again after an abort, once back in HOLD")
    retry_after: float = param(2.0, ge=0, doc="s in HOLD before the operator tries again")


@dataclass(frozen=True)
class Scenario:
    name: str = param("")
    seed: int = param(0)
    time_limit: float = param(60.0, gt=0, doc="s, simulated")
    drone: DroneStart = section(DroneStart)
    platform: Platform = section(Platform)
    obstacles: tuple[Obstacle, ...] = param(())
    wind: Wind = section(Wind)
    mocap: Mocap = section(Mocap)
    truth: Truth = section(Truth)
    operator: Operator = section(Operator)
    description: str = param("")

    def _check(self) -> Iterator[tuple[str, str]]:
        if self.operator.land < self.operator.arm:
            yield "operator.land", f"must be >= operator.arm ({self.operator.arm})"
        if self.operator.land >= self.time_limit:
            yield "operator.land", f"must be < time_limit ({self.time_limit})"

    def with_seed(self, seed: int) -> Scenario:
        return dataclasses.replace(self, seed=seed)

    def without_disturbances(self) -> Scenario:
        """The same geometry on a perfect plant: model parameters, no wind, noise or lag."""
        return dataclasses.replace(
            self,
            wind=Wind(),
            mocap=Mocap(position_std=0.0, attitude_std=0.0, latency=0.0, rate=self.mocap.rate),
            truth=dataclasses.replace(
                self.truth,
                mass_scale=1.0,
                thrust_scale=1.0,
                inertia_scale=1.0,
                motor_tau=0.0,
                drag=(0.0, 0.0, 0.0),
                gyro_std=0.0,
                gyro_filter_hz=0.0,
                accel_std=0.0,
                accel_bias=(0.0, 0.0, 0.0),
                motor_scales=(1.0, 1.0, 1.0, 1.0),
                rotor_drag=0.0,
            ),
        )


def scenario_from_dict(data: Any, file: str | Path | None = None) -> Scenario:
    """Validate plain data (a parsed YAML file) into a :class:`Scenario`."""
    scenario = config_from_dict(data if data is not None else {}, file=file, cls=Scenario)
    if not scenario.name:
        name = Path(file).stem if file is not None else "scenario"
        scenario = dataclasses.replace(scenario, name=name)
    return scenario


def load_scenario(path: str | Path) -> Scenario:
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as exc:
        raise ConfigError(path, "", f"cannot read: {exc.strerror or exc}") from None
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise ConfigError(path, "", f"not valid YAML: {exc}") from None
    return scenario_from_dict(data, file=path)


def builtin_names() -> list[str]:
    """Every built-in scenario, the paper's four first."""
    names = sorted(p.stem for p in BUILTIN_DIR.glob("*.yaml"))
    return [n for n in PAPER if n in names] + [n for n in names if n not in PAPER]


def builtin(name: str) -> Scenario:
    path = BUILTIN_DIR / f"{name}.yaml"
    if not path.is_file():
        raise ConfigError(None, "", f"no built-in scenario {name!r} (have: {builtin_names()})")
    return load_scenario(path)


def resolve_scenarios(specs: Sequence[str]) -> list[Scenario]:
    """``paper``, ``all``, built-in names and YAML file paths, in order, without repeats."""
    out: list[Scenario] = []
    for spec in specs:
        if spec == "paper":
            out.extend(builtin(n) for n in PAPER)
        elif spec == "all":
            out.extend(builtin(n) for n in builtin_names())
        elif Path(spec).suffix in (".yaml", ".yml") or Path(spec).is_file():
            out.append(load_scenario(spec))
        else:
            out.append(builtin(spec))
    seen: set[str] = set()
    unique = []
    for sc in out:
        if sc.name not in seen:
            seen.add(sc.name)
            unique.append(sc)
    return unique


def deck_contains(deck: Deck, centre_xy: Sequence[float], point_xy: Sequence[float]) -> bool:
    """Whether a point lies over the (axis-aligned) deck footprint."""
    return (
        abs(point_xy[0] - centre_xy[0]) <= 0.5 * deck.size[0]
        and abs(point_xy[1] - centre_xy[1]) <= 0.5 * deck.size[1]
    )
