"""The control server on a real Unix socket under fuzzed traffic: every request line gets one
reply, the bytes may arrive in any chunking, and the server still answers afterwards."""

from __future__ import annotations

import json
import random
import socket
from collections.abc import Iterator
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from landerd.faults import fuzz
from landerd.io.control import MAX_LINE, request
from tests.io.test_control import ServerThread


@pytest.fixture(scope="module")
def served(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Path]:
    path = tmp_path_factory.mktemp("ctl") / "control.sock"
    s = ServerThread(path, fuzz._control_handler)
    yield path
    s.stop()


def _exchange(path: Path, payload: bytes, cuts: list[int]) -> list[dict]:
    with socket.socket(socket.AF_UNIX, socket.SOCK_STREAM) as s:
        s.settimeout(10)
        s.connect(str(path))
        last = 0
        for cut in [*sorted(c % (len(payload) + 1) for c in cuts), len(payload)]:
            s.sendall(payload[last:cut])
            last = max(last, cut)
        s.shutdown(socket.SHUT_WR)
        data = b""
        while chunk := s.recv(65536):
            data += chunk
    return [json.loads(line) for line in data.splitlines()]


@settings(
    max_examples=40,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture],
)
@given(
    rng=st.randoms(use_true_random=False),
    n=st.integers(1, 12),
    cuts=st.lists(st.integers(0, 10**6), max_size=6),
)
def test_fuzzed_lines_each_get_one_reply(
    served: Path, rng: random.Random, n: int, cuts: list[int]
) -> None:
    lines = [fuzz.draw("control", rng) for _ in range(n)]
    replies = _exchange(served, b"".join(lines), cuts)
    expected = sum(1 for line in lines if line.strip())
    assert len(replies) == expected
    assert all(isinstance(r["ok"], bool) for r in replies)
    assert request(served, "status")["ok"]


def test_oversized_line_in_fuzzed_traffic_closes_only_that_connection(served: Path) -> None:
    rng = random.Random(3)
    before = [fuzz.draw("control", rng) for _ in range(5)]
    big = b'{"cmd":"status","pad":"' + rng.randbytes(MAX_LINE).hex().encode() + b'"}\n'
    replies = _exchange(served, b"".join([*before, big, b'{"cmd":"status"}\n']), [7, 300])
    assert len(replies) == sum(1 for line in before if line.strip()) + 1
    assert "longer than" in replies[-1]["error"]
    assert request(served, "status")["ok"]
