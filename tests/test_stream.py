"""``stream_grid`` writes the runs of ``run_grid``, block by block, and resumes where it stopped."""

from __future__ import annotations

import threading
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow.parquet as pq
import pytest

import mtjax
from mtjax.core.errors import ConfigError
from mtjax.engine import io, stream
from mtjax.engine.checkpoint import Checkpoint
from mtjax.engine.stream import block_file, stream_grid

BASE = mtjax.bias_run(n_episodes=12)
AXES = {"rho": [0.3, 1.0]}
# 2 configurations x 3 seeds = 6 runs in blocks of 4 and 2: the first block cuts a configuration
KW = dict(seeds=3, teachers=mtjax.bias_profiles(), teacher_episodes=40, block=4, chunk=5)


@pytest.fixture(scope="module")
def want() -> pd.DataFrame:
    result = mtjax.run_grid(BASE, AXES, **{k: v for k, v in KW.items() if k != "block"})
    return result.to_dataframe(experiment="bias")


def read(out) -> pd.DataFrame:
    return pd.read_parquet(out / "episodes").sort_values(["config", "seed", "episode"])


def assert_same_runs(got: pd.DataFrame, want: pd.DataFrame) -> None:
    got = got.drop(columns=["config", "finite"]).reset_index(drop=True)
    pd.testing.assert_frame_equal(got, want, check_dtype=False)


def test_blocks_on_disk_hold_the_runs_of_run_grid(tmp_path, want):
    streamed = stream_grid(BASE, AXES, out=tmp_path, experiment="bias", **KW)
    assert [f.name for f in streamed.files] == ["block_00000.parquet", "block_00001.parquet"]
    assert len(pd.read_parquet(streamed.files[0])) == 4 * 12  # a block holds its runs only
    assert streamed.finite.shape == (2, 3) and streamed.finite.all()
    assert streamed.steps == want["length"].sum()
    got = read(tmp_path)
    assert_same_runs(got, want)
    configs = pd.read_csv(tmp_path / "configs.csv", index_col="config")
    np.testing.assert_allclose(configs.loc[got["config"], "rho"], got["rho"])
    assert not list((tmp_path / "checkpoint").glob("*.npz"))  # written blocks leave no chunks


def test_a_block_written_in_parts_reads_back_as_written_whole(tmp_path, want, monkeypatch):
    whole = stream_grid(BASE, AXES, out=tmp_path / "whole", experiment="bias", **KW)
    monkeypatch.setattr(stream, "PART_RUNS", 3)  # the block of 4 runs: parts of 3 and 1 runs
    parts = stream_grid(BASE, AXES, out=tmp_path / "parts", experiment="bias", **KW)
    assert pq.ParquetFile(whole.files[0]).num_row_groups == 1
    assert pq.ParquetFile(parts.files[0]).num_row_groups == 2
    for a, b in zip(whole.files, parts.files, strict=True):
        pd.testing.assert_frame_equal(pd.read_parquet(b), pd.read_parquet(a))  # dtypes too
    assert_same_runs(read(tmp_path / "parts"), want)


def test_a_block_is_written_behind_only_once_its_last_chunk_is_saved(tmp_path, want, monkeypatch):
    # the block's file is written (and its checkpoint removed) in a thread while the next block
    # runs; a slow last save must finish first, or its files would outlive the removal
    saved, save = [], Checkpoint.save

    def slow_save(self, progress):
        time.sleep(0.2)
        save(self, progress)
        saved.append((progress.block, progress.next_episode))

    monkeypatch.setattr(Checkpoint, "save", slow_save)
    threads = []
    write = io.write_parquet

    def write_from(path, frames):
        threads.append(threading.current_thread().name)
        assert (int(Path(path).stem.split("_")[1]), 12) in saved  # the block's last chunk
        return write(path, frames)

    monkeypatch.setattr(io, "write_parquet", write_from)
    stream_grid(BASE, AXES, out=tmp_path, experiment="bias", **KW)
    assert all(name.startswith("mtjax-block-files") for name in threads) and len(threads) == 2
    assert not list((tmp_path / "checkpoint").glob("b*"))  # every block's chunks removed
    assert_same_runs(read(tmp_path), want)


def test_an_interrupted_stream_resumes_to_the_same_runs(tmp_path, want, monkeypatch):
    write = io.write_parquet

    def fail_on_second_block(path, frame):
        if path.name == "block_00001.parquet":
            raise KeyboardInterrupt
        return write(path, frame)

    monkeypatch.setattr(io, "write_parquet", fail_on_second_block)
    with pytest.raises(KeyboardInterrupt):
        stream_grid(BASE, AXES, out=tmp_path, experiment="bias", **KW)
    assert block_file(tmp_path, 0).exists() and not block_file(tmp_path, 1).exists()
    assert list((tmp_path / "checkpoint").glob("b00001_e*.npz"))  # block 1's chunks were kept
    first = block_file(tmp_path, 0).stat().st_mtime_ns
    monkeypatch.setattr(io, "write_parquet", write)
    resumed = stream_grid(BASE, AXES, out=tmp_path, experiment="bias", **KW)
    assert block_file(tmp_path, 0).stat().st_mtime_ns == first  # finished blocks are not rerun
    assert resumed.steps == read(tmp_path).query("config == 1 and seed >= 1")["length"].sum()
    assert_same_runs(read(tmp_path), want)


def test_a_directory_of_another_grid_is_refused_unless_fresh(tmp_path, want):
    stream_grid(BASE, {"rho": [0.5]}, out=tmp_path, **KW)
    with pytest.raises(ConfigError, match="checkpoint"):
        stream_grid(BASE, AXES, out=tmp_path, experiment="bias", **KW)
    stream_grid(BASE, AXES, out=tmp_path, experiment="bias", fresh=True, **KW)
    assert_same_runs(read(tmp_path), want)
