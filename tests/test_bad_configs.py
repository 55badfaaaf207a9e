"""Bad configuration files, as a user writes them: each is one clear error that names the
file and the dotted key (the fault matrix's "bad config files" row).

Every case is loaded the way the daemon loads it (``load_config``); some also go through
``landerd check-config`` and ``landerd run`` as subprocesses, which must exit 2 with exactly
one line on stderr and nothing started."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from landerd.config import ConfigError, load_config
from landerd.faults.bad_configs import CASES, CLI_CASES
from landerd.sim.scenario import load_scenario


@pytest.mark.parametrize(
    ("text", "key", "fragment"), [c[1:] for c in CASES], ids=[c[0] for c in CASES]
)
def test_each_bad_file_is_one_error_naming_file_and_key(
    tmp_path: Path, text: str, key: str, fragment: str
) -> None:
    path = tmp_path / "landerd.yaml"
    path.write_text(text)
    with pytest.raises(ConfigError) as info:
        load_config(path)
    err = info.value
    assert err.file == str(path)
    assert err.key == key
    assert fragment in err.message
    assert str(err).startswith(f"{path}: {key}: " if key else f"{path}: ")
    assert "\n" not in str(err).strip()  # one line: no YAML dump, no traceback


def test_missing_file_names_it(tmp_path: Path) -> None:
    path = tmp_path / "nope.yaml"
    with pytest.raises(ConfigError, match="cannot read"):
        load_config(path)


def test_empty_file_and_defaults_are_not_errors(tmp_path: Path) -> None:
    path = tmp_path / "empty.yaml"
    path.write_text("")
    load_config(path)  # every default


def _cli(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "landerd.cli", *args], capture_output=True, text=True, timeout=60
    )


@pytest.mark.parametrize("case", CLI_CASES)
def test_check_config_and_run_exit_2_with_one_line(tmp_path: Path, case: str) -> None:
    _, text, key, fragment = next(c for c in CASES if c[0] == case)
    path = tmp_path / "bad.yaml"
    path.write_text(text)
    check = _cli("check-config", str(path))
    assert check.returncode == 2
    lines = check.stderr.strip().splitlines()
    assert len(lines) == 1, check.stderr
    assert str(path) in lines[0] and key in lines[0] and fragment in lines[0]
    sock = tmp_path / "control.sock"
    run = _cli(
        "run", "--config", str(path), "--socket", str(sock), "--log-dir", str(tmp_path / "logs")
    )
    assert run.returncode == 2
    lines = run.stderr.strip().splitlines()
    assert len(lines) == 1, run.stderr
    assert str(path) in lines[0] and key in lines[0]
    assert not sock.exists() and not (tmp_path / "logs").exists()  # nothing was started


def test_a_flag_that_breaks_the_config_names_the_flagged_key(tmp_path: Path) -> None:
    run = _cli("run", "--vicon-port", "70000", "--socket", str(tmp_path / "s.sock"))
    assert run.returncode == 2
    assert "vicon.port" in run.stderr and "(with flags)" in run.stderr


def test_a_signing_key_others_can_read_is_refused(tmp_path: Path) -> None:
    key = tmp_path / "mavlink.key"
    key.write_text("ab" * 32 + "\n")
    config = tmp_path / "signed.yaml"
    config.write_text(f"mavlink: {{signing_key_file: {key}}}\n")
    for mode in (0o644, 0o640, 0o604, 0o620):
        key.chmod(mode)
        check = _cli("check-config", str(config))
        assert check.returncode == 2
        (line,) = check.stderr.strip().splitlines()
        assert "mavlink.signing_key_file" in line and f"mode {mode:04o}" in line
    key.chmod(0o600)
    assert _cli("check-config", str(config)).returncode == 0


def test_run_refuses_an_open_vicon_bind_without_sources(tmp_path: Path) -> None:
    """VICON's UDP stream is not authenticated: on a bind other hosts reach, `run` needs the
    sources listed or `[any]` said; nothing is started (the default config binds 0.0.0.0)."""
    sock = tmp_path / "control.sock"
    for config in (None, tmp_path / "open.yaml"):
        args = ["run", "--socket", str(sock), "--log-dir", str(tmp_path / "logs")]
        if config is not None:
            config.write_text("vicon: {bind: 0.0.0.0, allowed_sources: []}\n")
            args += ["--config", str(config)]
        run = _cli(*args)
        assert run.returncode == 2
        (line,) = run.stderr.strip().splitlines()
        assert "vicon.allowed_sources" in line and "'0.0.0.0'" in line and "[any]" in line
        assert str(config or "configs/default.yaml") in line
        assert not sock.exists() and not (tmp_path / "logs").exists()


def test_bad_scenario_file_names_file_and_key(tmp_path: Path) -> None:
    path = tmp_path / "sc.yaml"
    path.write_text(
        "platform: {motion: {type: teleport}}\nmocap: {dropouts: [{object: drone, start: 5, end: 1}]}\n"
    )
    with pytest.raises(ConfigError) as info:
        load_scenario(path)
    assert str(info.value).startswith(f"{path}: platform.motion.type: ")
