"""Flight recorder: real MCAP files read back with mcap's readers, real processes killed."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import textwrap
import threading
import time
from pathlib import Path

import jsonschema
import numpy as np
import pytest
from mcap.reader import make_reader
from mcap.stream_reader import StreamReader

from landerd.cli import main as cli_main
from landerd.config import RecorderConfig
from landerd.io import flight_topics as ft
from landerd.io.mcap_files import ReadResult, file_metadata, iter_messages, iter_topic, recover
from landerd.io.recorder import Recorder
from landerd.types import (
    Action,
    Event,
    LandedState,
    Observations,
    ObstacleObs,
    Pose,
    Setpoint,
    Solution,
    SolveStatus,
    StepResult,
    Telemetry,
    rotation_matrix,
)

N = 10


def make_step(t: float, k: int = 0) -> tuple[StepResult, Observations]:
    """A step as the pilot would produce it, with values that identify tick k."""
    rng = np.random.default_rng(k)
    x_pred = rng.normal(size=(N + 1, 12)) * 0.3
    x_pred[:, 0] = np.linspace(0, 1, N + 1) + k
    sol = Solution(
        u0=np.full(4, 3.6 + k * 1e-3),
        x_pred=x_pred,
        u_pred=rng.uniform(2, 5, size=(N, 4)),
        status=SolveStatus.OK,
        iterations=4,
        solve_time=0.012,
        solver="rti",
    )
    estimate = x_pred[0].copy()
    estimate[11] = np.nan  # must be written as null
    result = StepResult(
        t=t,
        phase="approach",
        setpoint=Setpoint(
            t=t, body_rates=np.array([0.1, -0.2, 0.05]), thrust_n=14.7, thrust_norm=0.39
        ),
        actions=(Action.SET_MODE_GUIDED,) if k == 0 else (),
        events=(Event(t, "transition", "hold -> approach", {"reason": "platform seen"}),)
        if k == 0
        else (),
        estimate=estimate,
        platform_position=np.array([2.0, 1.0, 0.3]),
        platform_velocity=np.array([0.5, 0.0, 0.0]),
        platform_prediction=np.column_stack(
            [np.linspace(2, 2.5, N + 1), np.ones(N + 1), np.full(N + 1, 0.3)]
        ),
        disturbance=np.zeros(3),
        solution=sol,
    )
    obs = Observations(
        drone=Pose(t - 0.01, estimate[:3].copy(), estimate[6:9].copy()),
        platform=Pose(t - 0.01, np.array([2.0, 1.0, 0.3]), np.array([0.0, 0.0, 0.4])),
        obstacles=(ObstacleObs(np.array([1.0, 0.5]), 0.25),),
        telemetry=Telemetry(t=t, armed=True, mode="GUIDED", landed=LandedState.IN_AIR),
    )
    return result, obs


def _cfg(tmp_path: Path, **kw: object) -> RecorderConfig:
    return RecorderConfig(log_dir=str(tmp_path / "flights"), **kw)


def test_a_flight_reads_back_with_mcaps_indexed_reader(tmp_path: Path) -> None:
    rec = Recorder(_cfg(tmp_path), metadata={"config": {"rate_hz": 10}}, clock_offset=1.7e9)
    for k in range(30):
        result, obs = make_step(100.0 + 0.1 * k, k)
        assert rec.record_step(result, obs)
        rec.record_pose("drone", obs.drone)
        rec.record_mavlink("ATTITUDE", result.t, {"roll": 0.01 * k, "pitch": 0.0, "yaw": 1.0})
    rec.record("/landerd/custom", 104.0, {"note": "anything"})
    rec.close()
    assert rec.path.parent == tmp_path / "flights" and rec.path.name.startswith("flight-")
    assert rec.stats()["dropped_queue_full"] == 0 and rec.stats()["error"] is None

    with open(rec.path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        assert summary is not None
        stats = summary.statistics.channel_message_counts
        counts = {summary.channels[c].topic: n for c, n in stats.items()}
        schemas = {ch.topic: summary.schemas[ch.schema_id].name for ch in summary.channels.values()}
    assert counts == {
        "/landerd/step": 30, "/tf": 30, "/horizon": 30, "/platform/prediction": 30, "/scene": 30,
        "/vicon/drone": 30, "/mavlink/ATTITUDE": 30, "/log": 1, "/landerd/custom": 1,
    }  # fmt: skip
    assert schemas["/tf"] == "foxglove.FrameTransform"
    assert schemas["/horizon"] == "foxglove.PosesInFrame"
    assert schemas["/scene"] == "foxglove.SceneUpdate"
    assert schemas["/log"] == "foxglove.Log"
    assert schemas["/landerd/step"] == "landerd.StepResult"
    assert file_metadata(rec.path)["config"] == '{"rate_hz":10}'

    steps = list(iter_topic(rec.path, "/landerd/step"))
    assert [s["t"] for s in steps] == pytest.approx([100.0 + 0.1 * k for k in range(30)])
    first = steps[0]
    expected, _ = make_step(100.0, 0)
    assert first["estimate"][:11] == pytest.approx(expected.estimate[:11].tolist())
    assert first["estimate"][11] is None  # NaN -> null
    assert np.array(first["solution"]["x_pred"]) == pytest.approx(expected.solution.x_pred)
    assert first["solution"]["status"] == "ok" and first["phase"] == "approach"
    assert first["events"][0]["data"] == {"reason": "platform seen"}
    assert first["actions"] == ["set_mode_guided"]
    assert first["observed"]["telemetry"]["landed"] == 2
    assert first["observed"]["obstacles"] == [{"position": [1.0, 0.5], "radius": 0.25}]


def test_every_message_validates_against_its_schema(tmp_path: Path) -> None:
    with Recorder(_cfg(tmp_path)) as rec:
        for k in range(3):
            result, obs = make_step(5.0 + k, k)
            rec.record_step(result, obs)
            rec.record_pose("platform", obs.platform)
    with open(rec.path, "rb") as f:
        for schema, channel, message in make_reader(f).iter_messages():
            assert schema.encoding == "jsonschema" and channel.message_encoding == "json"
            jsonschema.validate(json.loads(message.data), json.loads(schema.data))


def test_foxglove_messages_carry_the_right_geometry(tmp_path: Path) -> None:
    with Recorder(_cfg(tmp_path), clock_offset=1.7e9) as rec:
        result, obs = make_step(42.25, 3)
        rec.record_step(result, obs)
    by_topic = {m.topic: m for m in iter_messages(rec.path)}
    tf = by_topic["/tf"].data
    assert (tf["parent_frame_id"], tf["child_frame_id"]) == ("world", "drone")
    assert tf["timestamp"] == {"sec": 1700000042, "nsec": 250000000}
    assert by_topic["/tf"].log_time == 1700000042250000000
    q = tf["rotation"]
    w, x, y, z = q["w"], q["x"], q["y"], q["z"]
    r_q = np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )
    np.testing.assert_allclose(r_q, rotation_matrix(*result.estimate[6:9]), atol=1e-12)
    horizon = by_topic["/horizon"].data["poses"]
    assert len(horizon) == N + 1
    assert [p["position"]["x"] for p in horizon] == pytest.approx(
        result.solution.x_pred[:, 0].tolist()
    )
    scene = by_topic["/scene"].data["entities"]
    deck, pole = scene
    assert deck["id"] == "platform"
    assert deck["cubes"][0]["pose"]["position"]["z"] == pytest.approx(
        0.3 - 0.025
    )  # top at deck height
    assert pole["cylinders"][0]["size"]["x"] == pytest.approx(0.5)


def test_a_full_queue_drops_and_counts_without_waiting(tmp_path: Path) -> None:
    # The writer opens a FIFO nobody reads: it blocks in open(), so nothing leaves the queue.
    fifo = tmp_path / "stuck.mcap"
    os.mkfifo(fifo)
    rec = Recorder(_cfg(tmp_path, queue_size=16), path=fifo)
    result, obs = make_step(1.0)
    accepted = [rec.record_step(result, obs) for _ in range(40)]
    assert accepted == [True] * 16 + [False] * 24
    assert rec.stats()["dropped_queue_full"] == 24
    # Unblock: a reader appears; a pipe cannot be seeked, so the file fails, and says so.
    drained = threading.Thread(target=lambda: Path(fifo).read_bytes(), daemon=True)
    drained.start()
    rec.close()
    stats = rec.stats()
    assert stats["error"] is not None and "stuck.mcap" in stats["error"]
    assert stats["written"] == 0 and stats["dropped_write_failed"] == 16


def test_disk_full_is_reported_once_and_everything_after_counted(tmp_path: Path) -> None:
    rec = Recorder(_cfg(tmp_path), path="/dev/full")  # every write: ENOSPC
    result, obs = make_step(1.0)
    assert all(rec.record_step(result, obs) for _ in range(20))  # the control side never notices
    rec.close()
    stats = rec.stats()
    assert "No space left on device" in stats["error"]
    assert stats["dropped_write_failed"] == 20 and stats["written"] == 0


CHILD = textwrap.dedent(
    """
    import sys, time, resource, signal
    from landerd.config import RecorderConfig
    from landerd.io.logs import configure_logging
    from landerd.io.recorder import Recorder
    sys.path.insert(0, {tests!r})
    from test_recorder import make_step

    configure_logging(json_lines=True)
    limit = {fsize}
    if limit:
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)  # a write past the limit fails (EFBIG)
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))
    rec = Recorder(RecorderConfig(log_dir="unused", flush_interval=0.25), path={path!r})
    k = 0
    start = time.monotonic()
    while time.monotonic() - start < {duration}:
        t = time.monotonic()
        result, obs = make_step(t, k)
        rec.record_step(result, obs)
        sys.stderr.write(f"tick {{k}} {{t!r}}\\n")
        sys.stderr.flush()
        k += 1
        time.sleep(0.02)
    sys.stderr.write(f"done {{rec.stats()}}\\n")
    sys.stderr.flush()
    rec.close()
    """
)


def _child(path: Path, duration: float, fsize: int = 0) -> subprocess.Popen:
    script = CHILD.format(
        tests=str(Path(__file__).parent), path=str(path), duration=duration, fsize=fsize
    )
    return subprocess.Popen(
        [sys.executable, "-c", script], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
    )


def test_sigkill_leaves_a_file_readable_up_to_the_last_chunk_and_recover_completes_it(
    tmp_path: Path,
) -> None:
    path = tmp_path / "killed.mcap"
    proc = _child(path, duration=60.0)
    ticks: list[tuple[int, float]] = []
    assert proc.stderr is not None
    while len(ticks) < 150:  # about 3 s of flight
        line = proc.stderr.readline()
        assert line, f"child died: {proc.stderr.read()}"
        if line.startswith("tick "):
            _, k, t = line.split()
            ticks.append((int(k), float(t)))
    proc.send_signal(signal.SIGKILL)
    killed_at = time.monotonic()
    proc.wait(10)

    # mcap's own stream reader reads the torn file record by record until the tear.
    steps = []
    with open(path, "rb") as f:
        reader = StreamReader(f)
        with pytest.raises(Exception):  # noqa: B017 (the tear: EndOfFile or a cut record)
            for record in reader.records:
                if type(record).__name__ == "Message":
                    steps.append(record)
    read = list(iter_topic(path, "/landerd/step"))
    assert read, "nothing flushed before the kill"
    # Every step queued more than one flush interval (+ slack for a loaded machine) before the
    # kill is in the file, in order, with its content.
    # (flush interval 0.25 s; 1.75 s of slack for a writer thread starved on a busy machine)
    must_have = [k for k, t in ticks if t < killed_at - 0.25 - 1.75]
    assert must_have, "the child ran too briefly to judge"
    got_t = [s["t"] for s in read]
    assert got_t[: len(must_have)] == pytest.approx([ticks[k][1] for k in must_have])
    assert got_t == sorted(got_t)

    out = tmp_path / "fixed.mcap"
    assert cli_main(["log", "recover", str(path), "-o", str(out)]) == 0
    with open(out, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        assert summary is not None and summary.chunk_indexes
        recovered = [
            json.loads(m.data)["t"] for _, _, m in reader.iter_messages(topics=["/landerd/step"])
        ]
    assert recovered == pytest.approx(got_t)
    assert file_metadata(out)["clock_offset"] == file_metadata(path)["clock_offset"]
    # A second recovery of a complete file is a no-op copy, and says the file was complete.
    again = recover(out, tmp_path / "again.mcap")
    assert again.was_complete and again.messages == summary.statistics.message_count


def test_a_file_size_limit_mid_flight_fails_the_file_not_the_process(tmp_path: Path) -> None:
    path = tmp_path / "limited.mcap"
    proc = _child(path, duration=2.0, fsize=60_000)
    out, err = proc.communicate(timeout=60)
    assert proc.returncode == 0, err
    done = [line for line in err.splitlines() if line.startswith("done ")]
    assert done, err  # the control side kept ticking to the end
    ticks = sum(1 for line in err.splitlines() if line.startswith("tick "))
    assert ticks > 50
    failures = [json.loads(line) for line in out.splitlines() if '"recorder_failed"' in line]
    assert len(failures) == 1 and failures[0]["level"] == "error"  # said once
    stats = eval(done[0][5:])  # the child's stats() dict
    assert stats["dropped_write_failed"] > 0 and stats["error"]
    result = ReadResult()
    kept = list(iter_messages(path, "/landerd/step", result=result))
    assert kept and not result.complete and os.path.getsize(path) <= 60_000


def test_new_flight_starts_a_second_complete_file(tmp_path: Path) -> None:
    rec = Recorder(_cfg(tmp_path))
    result, obs = make_step(1.0)
    rec.record_step(result, obs)
    first = rec.path
    second = rec.new_flight()
    rec.record_step(*make_step(2.0, 1))
    rec.record_step(*make_step(3.0, 2))
    rec.close()
    assert first != second and rec.files == [first, second]
    for path, n in ((first, 1), (second, 2)):
        r = ReadResult()
        assert len(list(iter_messages(path, ft.TOPIC_STEP, result=r))) == n
        assert r.complete


def test_recover_refuses_what_is_not_mcap(tmp_path: Path) -> None:
    junk = tmp_path / "junk.mcap"
    junk.write_bytes(b"hello, not mcap at all")
    assert cli_main(["log", "recover", str(junk)]) == 2
    with pytest.raises(ValueError, match="other than the input"):
        recover(junk, junk)


def _json_out(out: str) -> dict:
    return json.loads(out[out.index('{\n  "file"') :])  # after any log lines


def test_log_info_counts_topics_of_complete_and_torn_files(tmp_path: Path, capsys) -> None:
    with Recorder(_cfg(tmp_path), clock_offset=0.0) as rec:
        for k in range(5):
            rec.record_step(*make_step(10.0 + k, k))
    assert cli_main(["log", "info", str(rec.path), "--json"]) == 0
    info = _json_out(capsys.readouterr().out)
    assert info["complete"] and info["topics"]["/landerd/step"] == 5 and info["duration_s"] == 4.0
    torn = tmp_path / "torn.mcap"
    data = rec.path.read_bytes()
    torn.write_bytes(data[: len(data) // 2])
    assert cli_main(["log", "info", str(torn), "--json"]) == 0
    info = _json_out(capsys.readouterr().out)
    assert not info["complete"] and info["stopped_by"]
    assert cli_main(["log", "info", "/etc/hostname"]) == 2
