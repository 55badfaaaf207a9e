"""Property tests: no input makes a parser raise, the receiver count an internal error, or the
control server give a reply it cannot write. Hypothesis draws the ``Random`` that feeds the
generators of landerd/faults/fuzz.py (the ones ``landerd bench fuzz`` runs for the long run),
plus its own arbitrary bytes."""

from __future__ import annotations

import asyncio
import random
import warnings

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from landerd.faults import fuzz
from landerd.io.vicon import ViconDecodeError, decode_datagram, decode_json_pose

EXAMPLES = settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
rngs = st.randoms(use_true_random=False)


@pytest.fixture(autouse=True)
def _quiet_numpy():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # NaN payloads; outcomes are checked
        yield


@pytest.mark.parametrize("gen", fuzz.TARGETS["vicon"].generators, ids=lambda g: g.__name__)
@EXAMPLES
@given(rng=rngs)
def test_vicon_generators(gen, rng: random.Random) -> None:
    outcome = fuzz.check_vicon(gen(rng), fuzz._Receiver())
    assert outcome == "accepted" or outcome.startswith("rejected:")


@pytest.mark.parametrize("gen", fuzz.TARGETS["json_pose"].generators, ids=lambda g: g.__name__)
@EXAMPLES
@given(rng=rngs)
def test_json_pose_generators(gen, rng: random.Random) -> None:
    outcome = fuzz.check_json_pose(gen(rng), fuzz._Receiver())
    assert outcome == "accepted" or outcome.startswith("rejected:")


@pytest.mark.parametrize("gen", fuzz.TARGETS["control"].generators, ids=lambda g: g.__name__)
@EXAMPLES
@given(rng=rngs)
def test_control_generators(gen, rng: random.Random) -> None:
    outcome = asyncio.run(fuzz.check_control(gen(rng), fuzz.control_server()))
    assert outcome == "accepted" or outcome.startswith("rejected:")


@EXAMPLES
@given(data=st.binary(max_size=1200))
def test_arbitrary_bytes_into_both_decoders_and_the_receiver(data: bytes) -> None:
    receiver = fuzz._Receiver()
    for decode in (decode_datagram, decode_json_pose):
        try:
            decode(data)
        except ViconDecodeError as exc:
            assert exc.reason  # a named drop reason, never another exception
    receiver.feed(data)
    receiver.feed(b'{"' + data)
    assert receiver.receiver.datagrams == 2


@EXAMPLES
@given(line=st.binary(max_size=600))
def test_arbitrary_control_lines(line: bytes) -> None:
    outcome = asyncio.run(fuzz.check_control(line + b"\n", fuzz.control_server()))
    assert outcome == "accepted" or outcome.startswith("rejected:")


def test_known_killers_are_rejected_by_reason() -> None:
    """The inputs that raised before the parsers caught them (found by this fuzzing)."""
    huge_int = b'{"name":"drone","position":[' + b"9" * 400 + b',0,0],"euler":[0,0,0]}'
    deep = b'{"position":' + b"[" * 1010
    for data in (huge_int, deep):
        with pytest.raises(ViconDecodeError) as err:
            decode_json_pose(data)
        assert err.value.reason == "bad_json"
    server = fuzz.control_server()
    for line in (b"[" * 4000 + b"\n", b'{"cmd":"status","x":' + b"9" * 4400 + b"}\n"):
        reply = asyncio.run(server.answer(line))
        assert reply["ok"] is False and reply["error"].startswith("bad JSON")
