"""Configuration: defaults load, every bad value is one error naming file and key."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import pytest
import yaml

from landerd.cli import main as cli_main
from landerd.config import (
    DEFAULT_CONFIG,
    Config,
    ConfigError,
    config_from_dict,
    load_config,
    to_dict,
)


def test_default_file_loads_and_lists_every_key() -> None:
    cfg = load_config(DEFAULT_CONFIG)
    assert cfg == Config()  # the file says what the code defaults to
    assert yaml.safe_load(DEFAULT_CONFIG.read_text()) == to_dict(Config())


def test_config_is_frozen() -> None:
    cfg = Config()
    with pytest.raises(dataclasses.FrozenInstanceError):
        cfg.vehicle.mass = 2.0  # type: ignore[misc]


@pytest.mark.parametrize(
    ("data", "key", "fragment"),
    [
        ({"controller": {"horizon_steps": 0}}, "controller.horizon_steps", ">= 1"),
        ({"controller": {"horizon_steps": 2.5}}, "controller.horizon_steps", "integer"),
        ({"vehicle": {"mass": -1.5}}, "vehicle.mass", "> 0"),
        ({"vehicle": {"mass": "heavy"}}, "vehicle.mass", "number"),
        ({"vehicle": {"mass": float("nan")}}, "vehicle.mass", "finite"),
        ({"vehicle": {"thrust_max": 2.0}}, "vehicle.thrust_max", "cannot lift"),
        ({"controller": {"q": [1, 2, 3]}}, "controller.q", "12 elements"),
        ({"controller": {"q": [1] * 11 + [-1]}}, "controller.q[11]", ">= 0"),
        ({"controller": {"solver": "magic"}}, "controller.solver", "one of"),
        ({"controller": {"bounds": {"tilt_max": 2.0}}}, "controller.bounds.tilt_max", "< 1.5"),
        ({"controller": {"bounds": 3}}, "controller.bounds", "mapping"),
        ({"controler": {}}, "controler", "unknown key"),
        ({"controller": {"horizon": 10}}, "controller.horizon", "unknown key"),
    ],
)
def test_bad_values_name_file_and_key(data: dict, key: str, fragment: str) -> None:
    with pytest.raises(ConfigError) as info:
        config_from_dict(data, file="my.yaml")
    assert info.value.key == key
    assert str(info.value).startswith(f"my.yaml: {key}: ")
    assert fragment in info.value.message


def test_partial_file_keeps_other_defaults(tmp_path: Path) -> None:
    path = tmp_path / "c.yaml"
    path.write_text("controller:\n  horizon_steps: 20\n")
    cfg = load_config(path)
    assert cfg.controller.horizon_steps == 20
    assert cfg.vehicle == Config().vehicle


def test_check_config_command(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    good = tmp_path / "good.yaml"
    good.write_text("vehicle: {mass: 1.6}\n")
    assert cli_main(["check-config", str(good)]) == 0
    bad = tmp_path / "bad.yaml"
    bad.write_text("vehicle: {mass: 0}\n")
    assert cli_main(["check-config", str(bad)]) == 2
    err = capsys.readouterr().err
    assert f"{bad}: vehicle.mass: must be > 0" in err
    assert cli_main(["check-config", str(tmp_path / "missing.yaml")]) == 2
    broken = tmp_path / "broken.yaml"
    broken.write_text("vehicle: [\n")
    assert cli_main(["check-config", str(broken)]) == 2
    assert "not valid YAML" in capsys.readouterr().err


def test_check_config_warns_of_a_foxglove_server_beyond_loopback(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    for host in ("127.0.0.1", "localhost", "::1", "127.0.0.2"):
        path = tmp_path / "loopback.yaml"
        path.write_text(f"foxglove: {{enabled: true, host: '{host}'}}\n")
        assert cli_main(["check-config", str(path)]) == 0
        assert "warning" not in capsys.readouterr().err
    for host in ("0.0.0.0", "192.168.1.20", "drone.local"):
        path = tmp_path / "open.yaml"
        path.write_text(f"foxglove: {{enabled: true, host: '{host}'}}\n")
        assert cli_main(["check-config", str(path)]) == 0  # legal: a decision, not an error
        captured = capsys.readouterr()
        assert f"warning: {path}: foxglove.host: '{host}' is beyond loopback" in captured.err
        assert "(1 warning(s))" in captured.out


def test_bad_foxglove_values_name_their_key(tmp_path: Path) -> None:
    from landerd.config import ConfigError, load_config

    for text, key in (
        ("foxglove: {port: 70000}\n", "foxglove.port"),
        ("foxglove: {host: ''}\n", "foxglove.host"),
        ("foxglove: {backlog: 1}\n", "foxglove.backlog"),
        ("foxglove: {enabled: 1}\n", "foxglove.enabled"),
    ):
        path = tmp_path / "bad.yaml"
        path.write_text(text)
        with pytest.raises(ConfigError) as exc:
            load_config(path)
        assert exc.value.key == key


def test_run_foxglove_flag_sets_the_section_and_a_bad_address_is_an_error() -> None:
    import argparse

    from landerd.cli.run import add_arguments, config_from_args
    from landerd.config import ConfigError

    parser = argparse.ArgumentParser()
    add_arguments(parser)
    assert not config_from_args(parser.parse_args([])).foxglove.enabled
    bare = config_from_args(parser.parse_args(["--foxglove"])).foxglove
    assert (bare.enabled, bare.host, bare.port) == (True, "127.0.0.1", 8765)
    port = config_from_args(parser.parse_args(["--foxglove", "9000"])).foxglove
    assert (port.host, port.port) == ("127.0.0.1", 9000)
    wide = config_from_args(parser.parse_args(["--foxglove", "0.0.0.0:8765"])).foxglove
    assert wide.host == "0.0.0.0"
    with pytest.raises(ConfigError) as exc:
        config_from_args(parser.parse_args(["--foxglove", "here:port"]))
    assert exc.value.key == "--foxglove"
