"""Faults through the API: each one injected, the message checked, the final results compared with
an uninterrupted run's (issue 14). The command line's side is in test_faults_cli.py."""

from __future__ import annotations

import errno
import json
import logging
import os
import signal
import socket
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

import mtjax
from mtjax.core.errors import (
    ConfigError,
    DirectoryInUse,
    Interrupted,
    ResourceError,
    StorageError,
)
from mtjax.engine import checkpoint, footprint, io
from mtjax.engine.checkpoint import Checkpoint
from mtjax.engine.interrupt import stop_between_chunks
from mtjax.engine.lock import LOCK_NAME, DirectoryLock
from mtjax.engine.metrics import COUNTERS
from mtjax.engine.rollout import RANDOM_STREAM
from mtjax.engine.stream import stream_grid

BASE = mtjax.drift_run(n_episodes=20)
AXES = {"rho": [0.4, 1.0], "omega": [0.8]}
KW = dict(seeds=2, teachers=mtjax.drift_specialists(), teacher_episodes=30, block=2, chunk=5)


@pytest.fixture(scope="module")
def want() -> dict[str, np.ndarray]:
    """The uninterrupted grid's metrics."""
    return mtjax.run_grid(BASE, AXES, **KW).metrics


def assert_same(result, want) -> None:
    for name, value in want.items():
        np.testing.assert_array_equal(result.metrics[name], value, err_msg=name)


class Stop(Exception):
    pass


def stop_after(n: int):
    """An ``on_chunk`` that interrupts the grid after ``n`` chunks (each already saved)."""
    seen = []

    def on_chunk(progress) -> None:
        seen.append(progress)
        if len(seen) == n:
            raise Stop

    return on_chunk


def resumed_from(ckpt: Path) -> tuple[object, list[int]]:
    """Runs the grid again from ``ckpt``: its result and the episodes block 0 reached per chunk."""
    calls = []
    result = mtjax.run_grid(BASE, AXES, checkpoint=ckpt, on_chunk=calls.append, **KW)
    return result, [p.next_episode for p in calls if p.block == 0]


# --- 1. memory and disk, before anything compiles ---------------------------------------------


@pytest.mark.parametrize("api", ["run_grid", "stream_grid"])
def test_a_grid_too_large_for_memory_is_refused_before_it_starts(api, tmp_path):
    call = {"run_grid": mtjax.run_grid, "stream_grid": stream_grid}[api]
    extra = {"out": tmp_path / "out"} if api == "stream_grid" else {}
    with pytest.raises(ResourceError) as err:
        call(BASE, AXES, **{**KW, "seeds": 10**10, **extra})
    text = str(err.value)
    assert "2 configurations × 10000000000 seeds × 20 episodes" in text
    assert "of memory" in text and "this machine has" in text
    assert footprint.human(footprint.available_memory()) in text
    for way in ("runs.block", "stream_grid", "runs.shards"):
        assert way in text
    assert not (tmp_path / "out").exists()  # refused before anything was written


def test_a_stream_too_large_for_the_disk_is_refused(tmp_path, monkeypatch):
    monkeypatch.setattr(footprint, "available_disk", lambda path: 1000)
    with pytest.raises(ResourceError, match=r"of disk in .*more than the 1000 B free there"):
        stream_grid(BASE, AXES, out=tmp_path, **KW)


def test_a_block_too_large_for_the_accelerators_is_refused(monkeypatch):
    monkeypatch.setattr(footprint, "available_device_memory", lambda: 2**20)
    with pytest.raises(ResourceError, match=r"of accelerator memory per block .*1.0 MiB"):
        mtjax.run_grid(BASE, AXES, **{**KW, "seeds": 10**4, "block": 10**4})


def test_the_estimate_counts_episodes_and_blocks():
    size = footprint.GridSize(25, 50, 1000, 100, 5, block=250, chunk=100)
    held = footprint.grid_needs(size, holds_all=True, checkpoint=True, files=False)
    streamed = footprint.grid_needs(size, holds_all=False, checkpoint=True, files=True)
    record = 9 + 4 * len(COUNTERS) + 8 * 5  # return, success, length, counters; per teacher
    assert held.memory["episode records"] == 2 * 1250 * 1000 * record
    assert streamed.memory["episode records"] == 2 * 250 * 1000 * record
    assert streamed.disk["episode files"] == 1250 * 1000 * record
    assert held.disk["checkpoints"] == 5 * streamed.disk["checkpoints"]


# --- 2. a full disk -----------------------------------------------------------------------------


def no_space(after: int):
    """A ``Path.write_bytes`` that fills the disk after ``after`` writes."""
    write, calls = Path.write_bytes, []

    def write_bytes(self, data):
        calls.append(self)
        if len(calls) > after:
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        return write(self, data)

    return write_bytes


def test_a_full_disk_while_checkpointing_names_the_file_and_resumes(tmp_path, want, monkeypatch):
    ckpt = tmp_path / "ckpt"
    monkeypatch.setattr(Path, "write_bytes", no_space(after=5))  # 2 files per chunk
    with pytest.raises(StorageError) as err:
        mtjax.run_grid(BASE, AXES, checkpoint=ckpt, **KW)
    assert err.value.errno == errno.ENOSPC
    assert str(err.value).startswith(f"cannot write {ckpt / 'b00000_s0000015.npz'}:")
    assert "No space left on device" in str(err.value)
    assert "rerun the same command" in str(err.value)
    assert not list(ckpt.glob(".*.npz"))  # no temporary file left behind
    assert not (ckpt / "b00000_s0000015.npz").exists()
    assert not (ckpt / LOCK_NAME).exists()  # the lock went with the error
    monkeypatch.undo()
    result, reached = resumed_from(ckpt)
    assert reached[0] == 15  # chunks 1 and 2 were kept; chunk 3 is done again
    assert_same(result, want)


def test_a_full_disk_writing_a_results_file_leaves_no_part_of_it(tmp_path, monkeypatch):
    def full(*args, **kwargs):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    monkeypatch.setattr(pd.DataFrame, "to_parquet", full)
    target = tmp_path / "episodes.parquet"
    with pytest.raises(StorageError, match=f"cannot write {target}: No space left on device"):
        io.write_parquet(target, pd.DataFrame({"a": [1]}))
    assert list(tmp_path.iterdir()) == []


# --- 3. checksums --------------------------------------------------------------------------------


@pytest.fixture
def three_chunks(tmp_path) -> Path:
    """A checkpoint of the grid stopped after three chunks of block 0."""
    ckpt = tmp_path / "ckpt"
    with pytest.raises(Stop):
        mtjax.run_grid(BASE, AXES, checkpoint=ckpt, on_chunk=stop_after(3), **KW)
    return ckpt


def truncate(path: Path) -> None:
    path.write_bytes(path.read_bytes()[: path.stat().st_size // 2])


def flip(path: Path) -> None:
    data = bytearray(path.read_bytes())
    data[len(data) // 2] ^= 0x10
    path.write_bytes(bytes(data))


@pytest.mark.parametrize(
    ("damage", "name", "reached"),
    [
        (truncate, "b00000_e0000010-0000015.npz", 15),  # the latest chunk: from the state at 10
        (flip, "b00000_s0000015.npz", 15),  # the latest state: from the one before
        (flip, "b00000_e0000000-0000005.npz", 5),  # an early chunk: no sound state before it
    ],
)
def test_a_damaged_checkpoint_file_is_named_and_recomputed(
    three_chunks, damage, name, reached, want, caplog
):
    damage(three_chunks / name)
    with caplog.at_level(logging.WARNING, logger="mtjax.engine.checkpoint"):
        result, chunks = resumed_from(three_chunks)
    assert f"checkpoint file {three_chunks / name} is damaged" in caplog.text
    assert chunks[0] == reached
    assert_same(result, want)


def test_a_checkpoint_file_without_its_commit_record_is_not_read(three_chunks, want):
    (three_chunks / "b00000_e0000010-0000015.sha256").unlink()  # killed before the record
    result, chunks = resumed_from(three_chunks)
    assert chunks[0] == 15
    assert_same(result, want)


@pytest.mark.parametrize(
    ("values", "stored"),
    [
        ([0, 3, 255], np.uint8),
        ([-3, 0, 100], np.int8),
        ([-1, 255], np.int16),
        ([-200, 70000], np.int32),  # needs all 32 bits: kept
    ],
)
def test_integer_leaves_are_saved_narrowed_and_read_in_their_own_dtype(values, stored):
    tree = {"i": np.array(values, np.int32), "f": np.array([0.5, 2.0], np.float32)}
    arrays = checkpoint._arrays(tree)
    assert arrays["a1"].dtype == stored and arrays["a0"].dtype == np.float32
    back = checkpoint._restored(arrays)
    assert set(back) == {"a0", "a1"}
    for got, leaf in zip((back["a0"], back["a1"]), (tree["f"], tree["i"]), strict=True):
        assert got.dtype == leaf.dtype
        np.testing.assert_array_equal(got, leaf)


def test_a_checkpoint_holds_narrowed_integers_and_resumes_in_the_engines_dtypes(three_chunks, want):
    with np.load(three_chunks / "b00000_e0000010-0000015.npz") as npz:
        assert "dtypes" in npz.files  # step counts and advised steps fit a byte
        narrowed = {str(e).split(":")[0] for e in npz["dtypes"]}
        assert all(npz[name].dtype.itemsize == 1 for name in narrowed)
    result, _ = resumed_from(three_chunks)
    assert_same(result, want)
    for name, value in want.items():
        assert result.metrics[name].dtype == value.dtype, name


def test_a_checkpoint_written_before_integers_were_narrowed_resumes(three_chunks, want):
    for record in three_chunks.glob("*.sha256"):
        lines = []
        for line in record.read_text().splitlines():
            name = line.split()[1]
            if not (three_chunks / name).exists():  # an older state, removed as they are
                lines.append(line + "\n")
                continue
            with np.load(three_chunks / name) as npz:
                arrays = checkpoint._restored({k: npz[k] for k in npz.files})
            data = checkpoint.npz_bytes(arrays)  # the old format: every leaf in its own dtype
            (three_chunks / name).write_bytes(data)
            lines.append(f"{checkpoint.sha256(data)}  {name}\n")
        record.write_text("".join(lines))
    result, chunks = resumed_from(three_chunks)
    assert chunks[0] == 20  # resumed where it stopped, nothing recomputed
    assert_same(result, want)


# --- 4. the directory lock -----------------------------------------------------------------------

HOLD = textwrap.dedent(
    """
    import sys, time
    from mtjax.engine.lock import DirectoryLock
    DirectoryLock(sys.argv[1]).acquire()
    print("held", flush=True)
    time.sleep(120)
    """
)


def hold_lock(directory: Path) -> subprocess.Popen:
    """Another process that holds ``directory``'s lock until it is killed."""
    proc = subprocess.Popen(
        [sys.executable, "-c", HOLD, str(directory)], stdout=subprocess.PIPE, text=True
    )
    assert proc.stdout.readline().strip() == "held"
    return proc


def test_a_directory_held_by_a_live_process_is_refused_and_a_dead_ones_taken_over(tmp_path, caplog):
    holder = hold_lock(tmp_path)
    try:
        who = f"pid {holder.pid} on host {socket.gethostname()}"
        with pytest.raises(DirectoryInUse, match=f"in use by another mtjax process, {who}"):
            DirectoryLock(tmp_path).acquire()
        with pytest.raises(DirectoryInUse, match=who):
            stream_grid(BASE, AXES, out=tmp_path, **KW)
        with pytest.raises(DirectoryInUse, match=who):
            Checkpoint(tmp_path, "key")
    finally:
        holder.kill()
        holder.wait()
    assert (tmp_path / LOCK_NAME).exists()  # SIGKILL left the file behind
    with caplog.at_level(logging.WARNING, logger="mtjax.engine.lock"), DirectoryLock(tmp_path):
        assert f"pid {holder.pid}" in caplog.text and "no longer running" in caplog.text
    assert not (tmp_path / LOCK_NAME).exists()


def test_a_checkpoint_of_other_random_streams_is_refused_naming_both(tmp_path):
    """A study checkpointed before an upgrade that changed the numbers cannot be continued with
    the new ones: the refusal names both versions; another grid gets its own message."""
    for name, held in (
        ("versioned", "1:abc"),
        ("unversioned", "abc"),
        ("same", f"{RANDOM_STREAM}:abc"),
    ):
        with Checkpoint(tmp_path / name, held):
            pass
    both = f"drew stream 1 and this mtjax draws stream {RANDOM_STREAM}"
    for name in ("versioned", "unversioned"):
        with pytest.raises(ConfigError, match=both):
            Checkpoint(tmp_path / name, f"{RANDOM_STREAM}:abc")
    with pytest.raises(ConfigError, match="holds another configuration"):
        Checkpoint(tmp_path / "same", f"{RANDOM_STREAM}:def")
    with Checkpoint(tmp_path / "same", f"{RANDOM_STREAM}:abc"):  # its own key still resumes
        pass


def test_without_flock_the_lock_file_decides(tmp_path, monkeypatch):
    import fcntl

    def no_flock(fd, op):
        raise OSError(errno.ENOLCK, "no locks")

    monkeypatch.setattr(fcntl, "flock", no_flock)
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    for pid, refused in ((os.getppid(), True), (dead.pid, False)):
        who = {"host": socket.gethostname(), "pid": pid}
        (tmp_path / LOCK_NAME).write_text(json.dumps(who))
        lock = DirectoryLock(tmp_path)
        if refused:
            with pytest.raises(DirectoryInUse, match=f"pid {pid}"):
                lock.acquire()
        else:
            lock.acquire().release()


# --- 5. fsync ------------------------------------------------------------------------------------


def test_every_atomic_write_syncs_the_file_before_the_rename_and_the_directory_after(
    tmp_path, monkeypatch
):
    events = []
    fsync, replace = os.fsync, os.replace

    def record_fsync(fd):
        events.append(("fsync", os.readlink(f"/proc/self/fd/{fd}")))
        fsync(fd)

    def record_replace(src, dst):
        events.append(("replace", str(src), str(dst)))
        replace(src, dst)

    monkeypatch.setattr(os, "fsync", record_fsync)
    monkeypatch.setattr(os, "replace", record_replace)
    io.write_csv(tmp_path / "runs.csv", pd.DataFrame({"a": [1]}))
    (_, tmp), rename, after = events
    assert rename == ("replace", tmp, str(tmp_path / "runs.csv"))
    assert after == ("fsync", str(tmp_path))

    events.clear()
    with pytest.raises(Stop):
        mtjax.run_grid(BASE, AXES, checkpoint=tmp_path / "ckpt", on_chunk=stop_after(1), **KW)
    renamed = {e[2] for e in events if e[0] == "replace"}
    synced = {e[1] for e in events if e[0] == "fsync"}
    assert {Path(p).name for p in renamed} >= {
        "fingerprint.txt",
        "b00000_e0000000-0000005.npz",
        "b00000_s0000005.npz",
        "b00000_e0000000-0000005.sha256",
    }
    temps = {e[1] for e in events if e[0] == "replace"}
    assert temps <= synced and str(tmp_path / "ckpt") in synced


# --- 6. SIGTERM and Ctrl-C -----------------------------------------------------------------------


def test_a_signal_after_the_last_chunk_stops_nothing_and_says_so(caplog):
    with caplog.at_level(logging.WARNING, "mtjax.engine.interrupt"), stop_between_chunks():
        os.kill(os.getpid(), signal.SIGTERM)  # no chunk left: the work goes on to its end
        done = True
    assert done
    first, *_, last = [r.getMessage() for r in caplog.records]
    assert first.startswith("SIGTERM: stopping after the chunk in flight")
    assert last == "SIGTERM came after the last chunk: nothing was stopped, the work is done"


@pytest.mark.parametrize("signum", [signal.SIGTERM, signal.SIGINT])
def test_a_signal_stops_after_the_chunk_in_flight_and_the_grid_resumes(signum, tmp_path, want):
    ckpt, seen = tmp_path / "ckpt", []

    def signal_once(progress) -> None:
        seen.append(progress.next_episode)
        if len(seen) == 2:
            os.kill(os.getpid(), signum)  # arrives while this chunk is being handed on

    before = signal.getsignal(signum)
    with stop_between_chunks(), pytest.raises(Interrupted) as err:
        mtjax.run_grid(BASE, AXES, checkpoint=ckpt, on_chunk=signal_once, **KW)
    assert err.value.signum == signum and err.value.exit_code == 128 + signum
    assert seen == [5, 10]  # stopped right after the chunk the signal came in
    assert signal.getsignal(signum) is before  # the usual handler is back
    result, reached = resumed_from(ckpt)
    assert reached[0] == 15
    assert_same(result, want)
