"""The fault matrix end to end: the real daemon process flying the simulated world (truth
physics, ArduCopter stand-in, VICON emitter) over loopback, one injected fault per row.

Rows that honestly share a flight share one daemon (see landerd/faults/matrix.py); each row
is its own test asserting the defined behaviour and that the flight's MCAP is intact (read
front to back; a torn one restored by ``landerd log recover``). ``landerd bench faults``
runs the same functions.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from landerd.faults import matrix

pytestmark = pytest.mark.slow

_cache: dict[str, dict[str, matrix.Row]] = {}


def _flight(name: str, tmp_path_factory: pytest.TempPathFactory) -> dict[str, matrix.Row]:
    if name not in _cache:
        workdir: Path = tmp_path_factory.mktemp(f"faults-{name}")
        _cache[name] = {r.name: r for r in matrix.FLIGHTS[name](workdir)}
    return _cache[name]


ROWS = [
    ("link", "vicon_json_control_garbage"),
    ("link", "control_socket_oversized_unknown_permission"),
    ("link", "third_party_unsigned_or_wrongly_signed"),
    ("link", "mavlink_link_cut_2s"),
    ("link", "daemon_sigkill_mid_flight"),
    ("descent", "pose_lost_0.2s_in_descent"),
    ("descent", "pose_lost_1s_in_descent"),
    ("descent", "platform_occluded_in_descent"),
    ("descent", "worker_sigkill_mid_descent"),
    ("descent", "solver_fails_and_times_out"),
    ("descent", "pose_lost_for_good"),
    ("disk", "log_directory_full"),
]


@pytest.mark.parametrize(("flight", "row"), ROWS, ids=[r for _, r in ROWS])
def test_fault_row(flight: str, row: str, tmp_path_factory: pytest.TempPathFactory) -> None:
    result = _flight(flight, tmp_path_factory)[row]
    if flight == "disk" and result.outcome.startswith("cannot mount a tmpfs"):
        pytest.skip(result.outcome)
    # A flight that never reached the phase this fault is injected in (a daemon that cannot
    # take off, say) leaves the row unexercised: that is a failure, not an expected one.
    assert not result.outcome.startswith(matrix.BLOCKED), f"{row} not exercised: {result.outcome}"
    assert result.ok, f"{row}: expected {result.expected!r}; got {result.outcome}"
    assert result.log_intact, f"{row}: flight log not intact: {result.outcome}"


def test_every_row_of_the_issue_is_covered() -> None:
    covered = {r for _, r in ROWS} | {"bad_config_files"}  # bad configs: tests/test_bad_configs.py
    assert covered == set(matrix.EXPECTED)
