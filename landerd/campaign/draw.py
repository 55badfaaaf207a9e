"""Run ``i`` of a campaign, decided by ``(campaign seed, i)`` alone.

Each dispersion draws from its own stream, ``SeedSequence([seed, i, crc32(key)])``, the scenario
from ``[seed, i, 0]`` and the world's noise seed from ``[seed, i]``: a run does not depend on
which worker flies it, in which order, nor on the other runs; adding a dispersion leaves the
others' draws as they were. A value outside what the field takes (a normal's tail) is drawn
again from the same stream, so the law is truncated at the field's limits.
"""

from __future__ import annotations

import dataclasses
import math
import zlib
from dataclasses import dataclass
from typing import Any

import numpy as np

from landerd.campaign.laws import Poles
from landerd.campaign.obstacles import draw_poles
from landerd.campaign.spec import CONFIG_PREFIX, OBSTACLES_KEY, Campaign
from landerd.config import Config, ConfigError, config_from_dict, to_dict
from landerd.sim.scenario import Obstacle, Scenario, scenario_from_dict

_REDRAWS = 100


@dataclass(frozen=True)
class DrawnRun:
    index: int
    scenario: Scenario  # with the drawn values (its name is the base scenario's)
    config: Config
    seed: int  # the world's noise seed
    drawn: dict[str, Any]  # key -> value, as plain JSON data


def draw_run(campaign: Campaign, index: int) -> DrawnRun:
    base_seq = np.random.SeedSequence([campaign.seed, index])
    world_seed = int(base_seq.generate_state(1)[0])
    pick = np.random.default_rng(np.random.SeedSequence([campaign.seed, index, 0]))
    base = campaign.scenarios[int(pick.integers(len(campaign.scenarios)))]
    values: dict[str, Any] = {}
    scenario, config = base, campaign.config
    for d in campaign.dispersions:
        if isinstance(d.law, Poles):
            continue  # placed last, around the drawn start and platform
        rng = np.random.default_rng(np.random.SeedSequence([campaign.seed, index, _key_id(d.key)]))
        for attempt in range(_REDRAWS):
            value = d.law.draw(rng)
            try:  # one key at a time onto what is drawn so far (cross-field checks included)
                scenario, config = with_values(scenario, config, {d.key: value})
            except ConfigError as exc:
                if attempt == _REDRAWS - 1:
                    raise ConfigError(None, f"dispersions.{d.key}", exc.message) from None
                continue
            values[d.key] = value
            break
    drawn: dict[str, Any] = {"scenario": base.name, **{k: _plain(v) for k, v in values.items()}}
    for d in campaign.dispersions:
        if isinstance(d.law, Poles):
            rng = np.random.default_rng(
                np.random.SeedSequence([campaign.seed, index, _key_id(d.key)])
            )
            poles = draw_poles(d.law, scenario, world_seed, config.vehicle.radius, rng)
            scenario = dataclasses.replace(scenario, obstacles=tuple(poles))
            drawn[OBSTACLES_KEY] = [[*o.position, o.radius] for o in poles]
    return DrawnRun(index, scenario, config, world_seed, drawn)


def with_values(
    scenario: Scenario, config: Config, values: dict[str, Any]
) -> tuple[Scenario, Config]:
    """The scenario and config with the dotted values set, validated (ConfigError names the key)."""
    sc_data = dataclasses.asdict(scenario)
    cfg_data = to_dict(config)
    for key, value in values.items():
        if key.startswith(CONFIG_PREFIX):
            _set(cfg_data, key[len(CONFIG_PREFIX) :], value)
        else:
            _set(sc_data, key, value)
            if key == "platform.motion.speed" and scenario.platform.motion.type == "line":
                _set(sc_data, "platform.motion.velocity", _line_velocity(scenario, float(value)))
    new_sc = scenario_from_dict(sc_data, file=f"{scenario.name} (dispersed)")
    touches_config = any(k.startswith(CONFIG_PREFIX) for k in values)
    new_cfg = config_from_dict(cfg_data, file="config (dispersed)") if touches_config else config
    return new_sc, new_cfg


def _line_velocity(scenario: Scenario, speed: float) -> list[float]:
    vx, vy = scenario.platform.motion.velocity
    norm = math.hypot(vx, vy)
    if norm == 0.0:
        return [speed, 0.0]
    return [vx / norm * speed, vy / norm * speed]


def _set(data: dict[str, Any], dotted: str, value: Any) -> None:
    *parents, last = dotted.split(".")
    for part in parents:
        data = data[part]
    data[last] = list(value) if isinstance(value, tuple) else value


def _key_id(key: str) -> int:
    return zlib.crc32(key.encode()) + 1  # 0 is the scenario pick's


def _plain(value: Any) -> Any:
    if isinstance(value, tuple):
        return [_plain(v) for v in value]
    if isinstance(value, Obstacle):
        return [*value.position, value.radius]
    return value
