"""The campaign file: what to fly and what to disperse (a contract; issue 13).

.. code-block:: yaml

    name: envelope
    seed: 7
    runs: 1000
    scenarios: [paper]          # names, `paper`, `all`, or scenario files; one drawn per run
    config: my-landerd.yaml     # optional landerd configuration (else the defaults)
    dispersions:                # dotted scenario keys, or `config.` keys; one law each
      truth.mass_scale: {uniform: [0.95, 1.10]}
      wind.mean: {normal: {mean: [0, 0, 0], std: [0.5, 0.5, 0]}}
      drone.start: {box: [[-1, -1, 0], [1, 1, 0]]}
      config.daemon.rate_hz: {choice: [10, 20]}
      obstacles: {poles: {count: [0, 3]}}

Checked at load, each error naming the key: unknown keys, laws that do not fit the field
(a scalar law on a vector, a vector of the wrong length), and values the field cannot take
(uniform and box ends, a normal's mean and every choice are tried on every scenario).
``platform.motion.speed`` also sets the speed of a ``line`` motion (along its velocity).
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import types
import typing
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml

from landerd.campaign.laws import Box, Choice, Law, Normal, Poles, Uniform, parse_law
from landerd.config import Config, ConfigError, load_config, to_dict
from landerd.sim.scenario import Scenario, resolve_scenarios

CONFIG_PREFIX = "config."
OBSTACLES_KEY = "obstacles"
_TOP_KEYS = ("name", "seed", "runs", "scenarios", "config", "dispersions", "description")


@dataclass(frozen=True)
class Dispersion:
    key: str  # dotted, as written ("truth.mass_scale", "config.daemon.rate_hz")
    law: Law
    raw: Any  # the law as written (for the record and the fingerprint)


@dataclass(frozen=True)
class Campaign:
    """A parsed campaign: plain data that crosses to Dask workers (scenarios resolved)."""

    name: str
    seed: int
    runs: int
    scenarios: tuple[Scenario, ...]
    dispersions: tuple[Dispersion, ...]
    config: Config
    description: str = ""

    def fingerprint(self) -> str:
        """What decides every run's result (not ``runs``): a resumed OUT must match it."""
        data = {
            "seed": self.seed,
            "scenarios": [dataclasses.asdict(s) for s in self.scenarios],
            "dispersions": [[d.key, d.raw] for d in self.dispersions],
            "config": to_dict(self.config),
        }
        text = json.dumps(data, sort_keys=True, default=list)
        return hashlib.sha256(text.encode()).hexdigest()[:16]


def load_campaign(path: str | Path) -> Campaign:
    path = Path(path)
    try:
        data = yaml.safe_load(path.read_text())
    except OSError as exc:
        raise ConfigError(path, "", f"cannot read: {exc.strerror or exc}") from None
    except yaml.YAMLError as exc:
        raise ConfigError(path, "", f"not valid YAML: {' '.join(str(exc).split())}") from None
    return campaign_from_dict(data, file=path)


def campaign_from_dict(data: Any, file: str | Path | None = None) -> Campaign:
    if not isinstance(data, dict):
        raise ConfigError(file, "", "a campaign file must be a mapping")
    for key in data:
        if key not in _TOP_KEYS:
            raise ConfigError(file, str(key), f"unknown key (known: {', '.join(_TOP_KEYS)})")
    base = Path(file).parent if file is not None else Path.cwd()
    name = data.get("name", Path(file).stem if file is not None else "campaign")
    if not isinstance(name, str) or not name:
        raise ConfigError(file, "name", f"must be a non-empty string, got {name!r}")
    seed = _integer(data.get("seed", 0), "seed", file, minimum=0)
    runs = _integer(data.get("runs", 100), "runs", file, minimum=1)
    specs = data.get("scenarios", ["paper"])
    if isinstance(specs, str):
        specs = [specs]
    if not isinstance(specs, list) or not specs or not all(isinstance(s, str) for s in specs):
        raise ConfigError(file, "scenarios", "must be a non-empty list of names or files")
    resolved = [str(base / s) if s.endswith((".yaml", ".yml")) else s for s in specs]
    try:
        scenarios = tuple(resolve_scenarios(resolved))
    except ConfigError as exc:
        raise ConfigError(file, "scenarios", str(exc)) from None
    config = Config()
    if data.get("config") is not None:
        if not isinstance(data["config"], str):
            raise ConfigError(file, "config", "must be the path of a landerd configuration file")
        config = load_config(base / data["config"])
    raw = data.get("dispersions") or {}
    if not isinstance(raw, dict):
        raise ConfigError(file, "dispersions", "must be a mapping of dotted keys to laws")
    dispersions = tuple(
        _dispersion(str(k), v, scenarios, config, file) for k, v in sorted(raw.items())
    )
    description = data.get("description", "")
    return Campaign(name, seed, runs, scenarios, dispersions, config, str(description))


def _integer(value: Any, key: str, file: str | Path | None, minimum: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value < minimum:
        raise ConfigError(file, key, f"must be an integer >= {minimum}, got {value!r}")
    return value


# ------------------------------------------------------------------------ the fields


def field_type(cls: type, dotted: str) -> Any:
    """The type hint of the field at ``dotted`` in dataclass ``cls``, or KeyError naming it."""
    tp: Any = cls
    for part in dotted.split("."):
        if not dataclasses.is_dataclass(tp):
            raise KeyError(part)
        hints = typing.get_type_hints(tp)
        if part not in hints:
            raise KeyError(part)
        tp = hints[part]
    return tp


def _shape(tp: Any) -> tuple[str, int | None]:
    """("scalar" | "integer" | "vector" | "other", vector length or None if any)."""
    origin = typing.get_origin(tp)
    if origin in (typing.Union, types.UnionType):
        args = [a for a in typing.get_args(tp) if a is not type(None)]
        return _shape(args[0])
    if tp is float:
        return "scalar", None
    if tp is int:
        return "integer", None
    if origin is tuple:
        return "vector", None
    return "other", None


def _dispersion(
    key: str, raw: Any, scenarios: tuple[Scenario, ...], config: Config, file: str | Path | None
) -> Dispersion:
    where = f"dispersions.{key}"
    law = parse_law(raw, key, file)
    if key == OBSTACLES_KEY or isinstance(law, Poles):
        if key != OBSTACLES_KEY or not isinstance(law, Poles):
            raise ConfigError(file, where, "the obstacles key takes the poles law, and only it")
        return Dispersion(key, law, raw)
    cls, dotted = (
        (Config, key[len(CONFIG_PREFIX) :])
        if key.startswith(CONFIG_PREFIX)
        else (
            Scenario,
            key,
        )
    )
    try:
        tp = field_type(cls, dotted)
    except KeyError as exc:
        raise ConfigError(
            file, where, f"no such {cls.__name__.lower()} key ({exc.args[0]!r})"
        ) from None
    kind, _ = _shape(tp)
    if kind == "other" and not isinstance(law, Choice):
        raise ConfigError(file, where, "this field takes only the choice law")
    if kind in ("scalar", "integer") and (isinstance(law, Box) or getattr(law, "vector", False)):
        raise ConfigError(file, where, "a scalar field takes uniform, a scalar normal or choice")
    if kind == "vector" and (
        isinstance(law, Uniform) or (isinstance(law, Normal) and not law.vector)
    ):
        raise ConfigError(file, where, "a vector field takes box, a vector normal or choice")
    if kind == "integer" and isinstance(law, Normal):
        raise ConfigError(file, where, "an integer field takes uniform or choice")
    if kind == "integer" and isinstance(law, Uniform):
        if law.lo != int(law.lo) or law.hi != int(law.hi):
            raise ConfigError(file, where, "an integer field's uniform ends must be integers")
        law = dataclasses.replace(law, integer=True)
    # every value the law can reach at its ends must be one the field takes, on every scenario
    from landerd.campaign.draw import with_values  # draw imports us

    for value in law.extremes():
        for sc in scenarios:
            try:
                with_values(sc, config, {key: value})
            except ConfigError as exc:
                raise ConfigError(
                    file, where, f"{value!r} is impossible for {sc.name}: {exc.key}: {exc.message}"
                ) from None
    return Dispersion(key, law, raw)


def campaign_from_record(data: dict[str, Any], file: str | Path | None = None) -> Campaign:
    """The campaign as ``OUT/campaign.json`` keeps it (scenarios and config as they were)."""
    from landerd.config import config_from_dict
    from landerd.sim.scenario import scenario_from_dict

    scenarios = tuple(scenario_from_dict(s, file=file) for s in data["scenarios"])
    config = config_from_dict(data["config"], file=file)
    dispersions = tuple(
        _dispersion(k, v, scenarios, config, file) for k, v in sorted(data["dispersions"].items())
    )
    return Campaign(data["name"], int(data["seed"]), 1, scenarios, dispersions, config)
