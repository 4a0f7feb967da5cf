"""Checkpoint and restart: an interrupted run, resumed, equals the uninterrupted run.

The resumed run puts the stored state (every field, in the run's precision)
back into the same compiled chunk with the same output schedule, so on the
same machine the floating-point operations are the same ones in the same
order: frames must be equal bit for bit, not merely close. Any difference
would mean some state (the previous pressure used as the CG guess, the
adaptive dt, the neighbour capacity, the output clock) was not restored.
"""

import json
import os
import signal
import subprocess
import sys
import threading
import time

import h5py
import numpy as np
import pytest

from isph_jax import checkpoint, simulate
from isph_jax.io import RunWriter, read_run
from isph_jax.scene import load_scene

from .conftest import SHORT_FLUME

DAM = {
    "dp": 0.0146,
    "run.t_end": 0.3,
    "run.output_interval": 0.02,
    "run.checkpoint_interval": 0.0,
    "numerics.chunk_steps": 20,
}


def _cli(*args):
    return [sys.executable, "-m", "isph_jax.cli", *args]


def _sets(overrides):
    return [item for k, v in overrides.items() for item in ("--set", f"{k}={v}")]


def _wait_until(ready, proc, what, timeout=240.0):
    """Poll ``ready()`` while ``proc`` runs; fail if it exits first or ``timeout`` s pass."""
    deadline = time.monotonic() + timeout
    while not ready():
        assert proc.poll() is None, proc.communicate()
        assert time.monotonic() < deadline, f"{what} did not happen"
        time.sleep(0.05)


def _wait_for(path, proc, timeout=240.0):
    _wait_until(path.exists, proc, f"{path} appearing", timeout)


def _wait_for_index(out, frames, proc):
    """Wait until the run's index ``particles.h5`` names at least ``frames`` frames."""
    index = out / "particles.h5"
    _wait_until(lambda: index.exists() and len(read_run(out)) >= frames, proc, f"{index} naming {frames} frames")


def _assert_same_frames(a, b):
    ra, rb = read_run(a), read_run(b)
    assert len(ra) == len(rb)
    np.testing.assert_array_equal(ra.times, rb.times)
    for i in range(len(ra)):
        fa, fb = ra.frame(i), rb.frame(i)
        for key in ("position", "velocity", "pressure", "kind", "free_surface"):
            np.testing.assert_array_equal(fa[key], fb[key], err_msg=f"frame {i} {key}")
    return ra, rb


@pytest.fixture(scope="module")
def uninterrupted(tmp_path_factory):
    out = tmp_path_factory.mktemp("restart") / "whole"
    simulate.run(load_scene("dam-break", DAM), out=out, keep_frames=False)
    return out


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM])
def test_signal_writes_checkpoint_and_resume_matches(tmp_path, uninterrupted, signum):
    out = tmp_path / "run"
    proc = subprocess.Popen(
        _cli("run", "dam-break", *_sets(DAM), "--out", str(out), "--quiet"),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    _wait_for(out / "frames" / "000003.h5", proc)
    proc.send_signal(signum)
    _, err = proc.communicate(timeout=120)
    # A clean exit with the shell's code for the signal, and a message saying how to go on.
    assert proc.returncode == 128 + signum, err
    assert "--resume" in err
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "interrupted" and summary["interrupted_by"] == signal.Signals(signum).name
    stopped = checkpoint.load(out)
    assert 0 < float(stopped.state.time) < DAM["run.t_end"]
    assert len(read_run(out)) == stopped.frames + 1

    result = simulate.resume(out, keep_frames=False)
    assert result.summary["status"] == "ok" and result.summary["resumes"] == 1
    _assert_same_frames(out, uninterrupted)
    whole = json.loads((uninterrupted / "summary.json").read_text())
    for key in ("steps", "frames", "max_ppe_residual", "mean_ppe_residual", "min_dt", "max_dt"):
        assert result.summary[key] == whole[key], key


def test_sigkill_keeps_last_checkpoint_resumable(tmp_path, uninterrupted):
    """A kill -9 gives no chance to write anything: the run continues from the last periodic checkpoint."""
    out = tmp_path / "run"
    proc = subprocess.Popen(
        _cli("run", "dam-break", *_sets(DAM), "--out", str(out), "--quiet"),
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    # The frame file is renamed into place before the index lists it, so wait on the index:
    # a kill between the two would leave a frame on disk that the index (rightly) does not name.
    _wait_for_index(out, 5, proc)
    proc.kill()
    proc.wait(timeout=60)
    assert not (out / "summary.json").exists()  # it never got to write one
    written = read_run(out)
    assert len(written) >= 5
    for i in range(len(written)):  # what the index names is readable
        assert np.isfinite(written.frame(i)["position"]).all()
    simulate.resume(out, keep_frames=False)
    _assert_same_frames(out, uninterrupted)
    assert not list(out.rglob(".*.tmp"))


def test_extending_a_finished_run_equals_running_longer(tmp_path, uninterrupted):
    short = tmp_path / "short"
    simulate.run(load_scene("dam-break", {**DAM, "run.t_end": 0.16}), out=short, keep_frames=False)
    result = simulate.resume(short, {"run.t_end": DAM["run.t_end"]}, keep_frames=False)
    assert result.summary["t_end"] == DAM["run.t_end"]
    _assert_same_frames(short, uninterrupted)


def test_flume_probes_survive_a_resume(tmp_path, flume_run):
    """The runup and gauge series of a resumed flume run equal the uninterrupted run's."""
    scene = load_scene("steep-solid-coarse", SHORT_FLUME)
    out = tmp_path / "run"
    watcher = threading.Thread(target=_signal_when, args=(out / "frames" / "000004.h5", signal.SIGTERM))
    watcher.start()
    with pytest.raises(simulate.RunInterrupted) as info:
        simulate.run(scene, out=out, keep_frames=False)
    watcher.join()
    assert info.value.signal == signal.SIGTERM
    result = simulate.resume(out)
    _assert_same_frames(out, flume_run)
    # The frames kept in memory include those written before the interruption.
    assert len(result.frames) == len(read_run(flume_run))
    for name in ("runup.csv", "gauges.csv"):
        assert (out / name).read_text() == (flume_run / name).read_text(), name
    stored = json.loads((flume_run / "summary.json").read_text())
    assert result.summary["runup_m"] == stored["runup_m"]


def _signal_when(path, signum, timeout=240.0):
    deadline = time.monotonic() + timeout
    while not path.exists() and time.monotonic() < deadline:
        time.sleep(0.02)
    os.kill(os.getpid(), signum)


def test_resume_refuses_another_scene(tmp_path):
    out = tmp_path / "run"
    scene = load_scene("dam-break", {**DAM, "run.t_end": 0.04})
    simulate.run(scene, out=out, keep_frames=False)
    other = load_scene("dam-break", {**DAM, "run.t_end": 0.04, "numerics.theta": 0.9})
    with pytest.raises(checkpoint.CheckpointError, match=r"numerics\.theta = 0\.9 \(checkpoint: 0\.97\)"):
        simulate.run(other, out=out, resume=True)
    with pytest.raises(checkpoint.CheckpointError, match=r"run\.t_end = 0\.02 s is before the checkpoint's t = 0\.04"):
        simulate.resume(out, {"run.t_end": 0.02})
    with pytest.raises(checkpoint.CheckpointError, match="no checkpoint"):
        simulate.resume(tmp_path / "nothing")


def test_cli_resume_errors(tmp_path):
    proc = subprocess.run(_cli("run", "--resume", str(tmp_path / "none")), capture_output=True, text=True)
    assert proc.returncode == 2 and "no checkpoint" in proc.stderr


_WRITER = """
import sys, numpy as np
from types import SimpleNamespace
from isph_jax.io import RunWriter
writer = RunWriter(sys.argv[1], "scene = 'x'")
n = 400_000
for i in range(10_000):
    f = SimpleNamespace(time=0.1 * i, position=np.full((n, 2), i, float), velocity=np.zeros((n, 2)),
                        pressure=np.full(n, i, float), kind=np.zeros(n, np.int8), free_surface=np.zeros(n, bool))
    writer.write_frame(i, f)
"""


def test_sigkill_during_frame_writes_leaves_frames_readable(tmp_path):
    """Killed while writing large frames back to back: every frame the index names is whole.

    Repeated until a kill is seen to land mid-write (a temporary file left behind), so
    the test cannot pass on kills that only ever fell between two writes.
    """
    for trial in range(8):
        out = tmp_path / f"run{trial}"
        proc = subprocess.Popen([sys.executable, "-c", _WRITER, str(out)], stderr=subprocess.PIPE)
        _wait_for(out / "frames" / "000002.h5", proc, timeout=120)
        time.sleep(0.05 + 0.037 * trial)
        proc.kill()
        proc.wait(timeout=60)
        torn = list(out.rglob(".*.tmp"))
        run = read_run(out)
        assert len(run) >= 3
        for i in range(len(run)):
            frame = run.frame(i)
            assert frame["time"] == pytest.approx(0.1 * i)
            assert np.all(frame["position"] == i) and np.all(frame["pressure"] == i)
        # Reopening for a resume clears what the kill left half-written.
        RunWriter.reopen(out, "scene = 'x'", len(run) - 1)
        assert not list(out.rglob(".*.tmp"))
        with h5py.File(out / "particles.h5", "r") as f:
            assert len(f["frames"]) == len(run)
        if torn:
            return
    pytest.fail("no kill landed during a write in 8 tries")
