"""The laws a dispersed value is drawn from, parsed from the campaign file and drawn by a
numpy Generator.

=================================  ==============================================================
``{uniform: [lo, hi]}``            scalar in [lo, hi] (an integer field: an integer, both ends in)
``{normal: {mean: m, std: s}}``    scalar, or a vector with ``m`` and ``s`` lists of its length
``{box: [[lo, ...], [hi, ...]]}``  vector, each component uniform in its [lo, hi]
``{choice: [a, b, ...]}``          one of the values, equally likely
``{poles: {...}}``                 the ``obstacles`` key only: 0..n poles between drone and deck
=================================  ==============================================================

A bad law is a :class:`ConfigError` naming ``dispersions.<key>``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from landerd.config import ConfigError

Value = float | int | tuple[float, ...] | Any


@dataclass(frozen=True)
class Uniform:
    lo: float
    hi: float
    integer: bool = False

    def draw(self, rng: np.random.Generator) -> Value:
        if self.integer:
            return int(rng.integers(int(self.lo), int(self.hi), endpoint=True))
        return float(rng.uniform(self.lo, self.hi))

    def extremes(self) -> list[Value]:
        return [int(self.lo), int(self.hi)] if self.integer else [self.lo, self.hi]


@dataclass(frozen=True)
class Normal:
    mean: tuple[float, ...]
    std: tuple[float, ...]
    vector: bool

    def draw(self, rng: np.random.Generator) -> Value:
        v = rng.normal(np.array(self.mean), np.array(self.std))
        return tuple(float(c) for c in v) if self.vector else float(v[0])

    def extremes(self) -> list[Value]:
        return [self.mean if self.vector else self.mean[0]]


@dataclass(frozen=True)
class Box:
    lo: tuple[float, ...]
    hi: tuple[float, ...]

    def draw(self, rng: np.random.Generator) -> Value:
        return tuple(float(c) for c in rng.uniform(np.array(self.lo), np.array(self.hi)))

    def extremes(self) -> list[Value]:
        return [self.lo, self.hi]


@dataclass(frozen=True)
class Choice:
    values: tuple[Any, ...]

    def draw(self, rng: np.random.Generator) -> Value:
        return self.values[int(rng.integers(len(self.values)))]

    def extremes(self) -> list[Value]:
        return list(self.values)


@dataclass(frozen=True)
class Poles:
    """0..n vertical poles near the straight line from the drone's start to the deck.

    Pole ``k`` stands at the fraction ``along`` of that line (the deck where the operator asks
    to land), ``offset`` metres to its side, with radius ``radius``; a pole closer to the
    drone's start, to the deck's path or to another pole than ``clearance`` (beyond both
    surfaces) is drawn again (see :mod:`.obstacles`).
    """

    count: tuple[int, int]
    radius: tuple[float, float]
    along: tuple[float, float]
    offset: tuple[float, float]
    clearance: float

    def extremes(self) -> list[Value]:
        return []


Law = Uniform | Normal | Box | Choice | Poles
LAW_NAMES = ("uniform", "normal", "box", "choice", "poles")


def parse_law(raw: Any, key: str, file: str | Path | None) -> Law:
    """One law from its YAML form (shape checks against the field come later)."""
    where = f"dispersions.{key}"
    if not isinstance(raw, dict) or len(raw) != 1:
        raise ConfigError(file, where, f"must be one law, a mapping with one of {LAW_NAMES}")
    ((name, body),) = raw.items()
    if name == "uniform":
        lo, hi = _pair(body, where + ".uniform", file)
        return Uniform(lo, hi)
    if name == "normal":
        if not isinstance(body, dict) or set(body) != {"mean", "std"}:
            raise ConfigError(file, where + ".normal", "must be {mean: ..., std: ...}")
        vector = isinstance(body["mean"], list)
        mean = _numbers(body["mean"], where + ".normal.mean", file)
        std = _numbers(body["std"], where + ".normal.std", file)
        if len(mean) != len(std) or isinstance(body["std"], list) != vector:
            raise ConfigError(file, where + ".normal", "mean and std must have the same shape")
        if any(s < 0 for s in std):
            raise ConfigError(file, where + ".normal.std", f"must be >= 0, got {list(std)}")
        return Normal(mean, std, vector)
    if name == "box":
        if not isinstance(body, list) or len(body) != 2:
            raise ConfigError(file, where + ".box", "must be [[lo, ...], [hi, ...]]")
        lo = _numbers(body[0], where + ".box[0]", file, vector=True)
        hi = _numbers(body[1], where + ".box[1]", file, vector=True)
        if len(lo) != len(hi):
            raise ConfigError(file, where + ".box", "lo and hi must have the same length")
        if any(a > b for a, b in zip(lo, hi, strict=True)):
            raise ConfigError(file, where + ".box", f"lo must be <= hi, got {list(lo)} {list(hi)}")
        return Box(lo, hi)
    if name == "choice":
        if not isinstance(body, list) or not body:
            raise ConfigError(file, where + ".choice", "must be a non-empty list of values")
        return Choice(tuple(tuple(v) if isinstance(v, list) else v for v in body))
    if name == "poles":
        return _parse_poles(body, where + ".poles", file)
    raise ConfigError(file, where, f"unknown law {name!r} (known: {', '.join(LAW_NAMES)})")


def _parse_poles(body: Any, where: str, file: str | Path | None) -> Poles:
    known = {"count", "radius", "along", "offset", "clearance"}
    if not isinstance(body, dict):
        raise ConfigError(file, where, "must be a mapping")
    for k in body:
        if k not in known:
            raise ConfigError(
                file, f"{where}.{k}", f"unknown key (known: {', '.join(sorted(known))})"
            )
    count = _pair(body.get("count", [0, 1]), where + ".count", file)
    if any(c != int(c) or c < 0 for c in count):
        raise ConfigError(file, where + ".count", f"must be integers >= 0, got {list(count)}")
    radius = _pair(body.get("radius", [0.1, 0.3]), where + ".radius", file)
    if radius[0] <= 0:
        raise ConfigError(file, where + ".radius", f"must be > 0, got {list(radius)}")
    along = _pair(body.get("along", [0.3, 0.7]), where + ".along", file)
    if along[0] < 0 or along[1] > 1:
        raise ConfigError(file, where + ".along", f"must lie in [0, 1], got {list(along)}")
    offset = _pair(body.get("offset", [-0.5, 0.5]), where + ".offset", file)
    clearance = body.get("clearance", 0.5)
    if isinstance(clearance, bool) or not isinstance(clearance, (int, float)) or clearance < 0:
        raise ConfigError(file, where + ".clearance", f"must be a number >= 0, got {clearance!r}")
    return Poles((int(count[0]), int(count[1])), radius, along, offset, float(clearance))


def _pair(raw: Any, where: str, file: str | Path | None) -> tuple[float, float]:
    if not isinstance(raw, list) or len(raw) != 2:
        raise ConfigError(file, where, f"must be [lo, hi], got {raw!r}")
    lo, hi = _numbers(raw, where, file)
    if lo > hi:
        raise ConfigError(file, where, f"lo must be <= hi, got [{lo}, {hi}]")
    return lo, hi


def _numbers(
    raw: Any, where: str, file: str | Path | None, vector: bool = False
) -> tuple[float, ...]:
    items = raw if isinstance(raw, list) else ([raw] if not vector else None)
    if items is None:
        raise ConfigError(file, where, f"must be a list of numbers, got {raw!r}")
    out = []
    for v in items:
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise ConfigError(file, where, f"must be finite numbers, got {raw!r}")
        out.append(float(v))
    return tuple(out)
