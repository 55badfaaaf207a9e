"""The fault matrix's "bad config files" row: configuration files as a user gets them wrong.

Each case is loaded the way the daemon loads it (``load_config``) and must be one error naming
the file and the dotted key; a few also go through ``landerd check-config`` and ``landerd run``
as processes, which must exit 2 with one line on stderr and start nothing (no control socket,
no flight log). The same table drives tests/test_bad_configs.py.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

from landerd.config import ConfigError, load_config

# (case id, file text, dotted key ("" = the file itself), fragment of the message)
CASES: list[tuple[str, str, str, str]] = [
    ("unknown section", "vehicel: {mass: 1.5}\n", "vehicel", "unknown key"),
    ("unknown key", "daemon: {rate: 10}\n", "daemon.rate", "unknown key"),
    (
        "removed key",  # an old file: says why it went and what replaces it
        "controller: {model: paper, inertia_scale: 6.0}\n",
        "controller.inertia_scale",
        "removed (issue 14)",
    ),
    (
        "word for a number",
        "controller: {horizon_steps: ten}\n",
        "controller.horizon_steps",
        "integer",
    ),
    (
        "bool for an int",
        "controller: {horizon_steps: true}\n",
        "controller.horizon_steps",
        "integer",
    ),
    ("float for an int", "controller: {max_iter: 10.5}\n", "controller.max_iter", "integer"),
    ("too fast a loop", "daemon: {rate_hz: 500}\n", "daemon.rate_hz", "<= 100"),
    ("zero mass", "vehicle: {mass: 0}\n", "vehicle.mass", "> 0"),
    ("NaN", "vehicle: {mass: .nan}\n", "vehicle.mass", "finite"),
    ("infinity", "mission: {hold_altitude: .inf}\n", "mission.hold_altitude", "finite"),
    ("unknown solver", "controller: {solver: magic}\n", "controller.solver", "one of"),
    ("short weight vector", "controller: {q: [1, 2]}\n", "controller.q", "12 elements"),
    ("negative element", "vehicle: {inertia: [0.01, -1, 0.02]}\n", "vehicle.inertia[1]", "> 0"),
    ("scalar for a list", "vicon: {allowed_sources: 10.0.0.1}\n", "vicon.allowed_sources", "list"),
    ("section not a mapping", "daemon: 5\n", "daemon", "mapping"),
    (
        "nested section not a mapping",
        "controller: {bounds: [1, 2]}\n",
        "controller.bounds",
        "mapping",
    ),
    ("string for a bool", 'recorder: {fsync: "yes"}\n', "recorder.fsync", "true or false"),
    ("number for a string", "mavlink: {url: 14550}\n", "mavlink.url", "string"),
    ("port out of range", "vicon: {port: 70000}\n", "vicon.port", "< 65536"),
    ("cannot lift", "vehicle: {thrust_max: 2.0}\n", "vehicle.thrust_max", "cannot lift"),
    (
        "ceiling below hover",
        "controller: {bounds: {thrust_ceiling: 0.4}}\n",
        "controller.bounds.thrust_ceiling",
        "cannot hold the mass",
    ),
    (
        "pose ages out of order",
        "mission: {pose_coast_age: 1.0}\n",
        "mission.pose_abort_age",
        "pose_coast_age <",
    ),
    (
        "radius per obstacle",
        "vicon: {obstacle_names: [pole]}\n",
        "vicon.obstacle_radii",
        "one radius",
    ),
    (
        "name too long for VICON",
        f"vicon: {{drone_name: {'d' * 30}}}\n",
        "vicon.drone_name",
        "1..24 bytes",
    ),
    ("same name twice", "vicon: {platform_name: drone}\n", "vicon.obstacle_names", "must differ"),
    ("duplicate key", "daemon: {rate_hz: 10}\ndaemon: {rate_hz: 20}\n", "daemon", "duplicate key"),
    (
        "duplicate nested key",
        "daemon:\n  rate_hz: 10\n  rate_hz: 50\n",
        "daemon.rate_hz",
        "duplicate key",
    ),
    (
        "signing key missing",
        "mavlink: {signing_key_file: /nonexistent/landerd.key}\n",
        "mavlink.signing_key_file",
        "cannot read",
    ),
    ("not YAML", "daemon: {rate_hz: [\n", "", "not valid YAML"),
    ("a list, not a mapping", "- daemon\n- rate_hz\n", "", "mapping"),
    ("tab indentation", "daemon:\n\trate_hz: 10\n", "", "not valid YAML"),
]

# the cases also run through the command line (each costs two interpreter starts)
CLI_CASES = (
    "too fast a loop",
    "duplicate nested key",
    "not YAML",
    "signing key missing",
    "unknown section",
    "removed key",
)


def loaded_problem(workdir: Path, case: tuple[str, str, str, str]) -> str:
    """'' if the file is one error naming itself and the key, else what is wrong."""
    name, text, key, fragment = case
    path = workdir / "landerd.yaml"
    path.write_text(text)
    try:
        load_config(path)
    except ConfigError as err:
        one_line = "\n" not in str(err).strip()
        if err.file == str(path) and err.key == key and fragment in err.message and one_line:
            return ""
        return f"{name}: {err}"
    return f"{name}: accepted"


def cli(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "landerd.cli", *args], capture_output=True, text=True, timeout=60
    )


def cli_problem(workdir: Path, case: tuple[str, str, str, str]) -> tuple[str, bool]:
    """('' or what is wrong, whether ``landerd run`` left anything behind) for one case."""
    name, text, key, _ = case
    path = workdir / "bad.yaml"
    path.write_text(text)
    sock, logs = workdir / "control.sock", workdir / "logs"
    problems = []
    check = cli("check-config", str(path))
    run = cli("run", "--config", str(path), "--socket", str(sock), "--log-dir", str(logs))
    for what, proc in (("check-config", check), ("run", run)):
        lines = proc.stderr.strip().splitlines()
        if (
            proc.returncode != 2
            or len(lines) != 1
            or str(path) not in lines[0]
            or key not in lines[0]
        ):
            problems.append(f"{what} exit {proc.returncode}: {proc.stderr.strip()[:200]!r}")
    started = sock.exists() or logs.exists()
    return (f"{name}: {'; '.join(problems)}" if problems else ""), started
