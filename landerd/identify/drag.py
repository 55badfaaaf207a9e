"""Air drag from a landerd flight file: the estimator's external acceleration against speed.

The drone estimator learns ``d``, what pushes the vehicle beyond the model (``vehicle.drag``
included, as the file's own config says). Drag is the part of ``-k0 v + d`` that grows with
the velocity: per flight, ``d_xy - k0 v_xy = w_xy - k v_xy`` by least squares, one k for x and
y (a quad is symmetric in yaw; linear drag and rotor drag both act on the horizontal
velocity), an intercept per axis for a steady wind. Only airborne landing and hold phases out
of ground effect count; a flight whose horizontal speed hardly varies says nothing about k
(a hover with rate steps: ``landerd identify --fly``), and the fit is then None. ArduPilot's
logs have no such estimate, so only landerd MCAP files give a drag fit.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

_PHASES = ("HOLD", "APPROACH", "TRACK", "DESCEND", "ABORT")
_FREE_AIR = 0.6  # m, centre height above which a sample counts (no ground effect)
_MIN_SPEED_STD = 0.3  # m/s, horizontal speed spread below which k is not identifiable
_MIN_SAMPLES = 50


@dataclass(frozen=True)
class DragFit:
    k: float  # 1/s, horizontal drag per unit mass
    k_model: float  # 1/s, the flight's own vehicle.drag (x), already inside its estimate
    wind: tuple[float, float]  # m/s^2, the steady part (intercepts)
    rms: float  # m/s^2, residual
    rms_zero: float  # m/s^2, of the steady part alone (no drag)
    speed_std: float  # m/s
    samples: int


def fit_drag(path: str | Path) -> DragFit | None:
    """The horizontal drag of the flight in ``path`` (a landerd MCAP), or None."""
    from landerd.io.mcap_files import file_metadata, iter_topic

    path = Path(path)
    try:
        meta = file_metadata(path)
    except Exception:
        return None  # not an MCAP (a tlog, a DataFlash log)
    vehicle = json.loads(meta.get("config", "{}")).get("vehicle", {})
    k0 = np.asarray(vehicle.get("drag", (0.0, 0.0, 0.0)), dtype=float)[0:2]
    v, y = [], []
    for rec in iter_topic(path, "/landerd/step"):
        est, d = rec.get("estimate"), rec.get("disturbance")
        if rec.get("phase") not in _PHASES or est is None or d is None or len(est) != 12:
            continue
        if not (est[2] > _FREE_AIR and all(math.isfinite(float(a)) for a in (*est, *d))):
            continue
        vel = np.asarray(est[3:5], dtype=float)
        v.append(vel)
        y.append(np.asarray(d[0:2], dtype=float) - k0 * vel)
    if len(v) < _MIN_SAMPLES:
        return None
    vv, yy = np.array(v), np.array(y)
    speed_std = float(np.sqrt(np.mean(np.var(vv, axis=0))))
    if speed_std < _MIN_SPEED_STD:
        return None
    # unknowns [k, w_x, w_y]: y_x = w_x - k v_x, y_y = w_y - k v_y
    n = len(vv)
    a = np.zeros((2 * n, 3))
    a[:n, 0], a[n:, 0] = -vv[:, 0], -vv[:, 1]
    a[:n, 1], a[n:, 2] = 1.0, 1.0
    b = np.concatenate([yy[:, 0], yy[:, 1]])
    theta, *_ = np.linalg.lstsq(a, b, rcond=None)
    res = a @ theta - b
    zero = b - np.concatenate([np.full(n, yy[:, 0].mean()), np.full(n, yy[:, 1].mean())])
    return DragFit(
        k=float(theta[0]),
        k_model=float(k0[0]),
        wind=(float(theta[1]), float(theta[2])),
        rms=float(np.sqrt(np.mean(res**2))),
        rms_zero=float(np.sqrt(np.mean(zero**2))),
        speed_std=speed_std,
        samples=n,
    )
