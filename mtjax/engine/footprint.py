"""What a grid needs in memory and on disk, estimated from its size before anything compiles.

A grid's episode records grow with configurations × seeds × episodes; a seed count with a few
zeros too many would otherwise stack parameters for billions of runs and die in a traceback
deep inside NumPy or XLA. :func:`check_fits` refuses such a grid with one line: the estimate by
part, what this machine has, and the ways out.

The estimate counts what mtjax itself holds at its peak (every figure is an array size times the
copies that exist at once), not Python's or XLA's overheads, so it errs on the low side: a grid
it refuses cannot fit; one it lets through may still be tight.
"""

from __future__ import annotations

import os
import shutil
from pathlib import Path
from typing import NamedTuple

from mtjax.core.credit import Scores
from mtjax.core.env import N_ACTIONS
from mtjax.core.errors import ResourceError
from mtjax.engine.execute import chunk_size
from mtjax.engine.metrics import COUNTERS

# Bytes per run and episode of the records a run returns: return (float32), success (bool),
# length (int32), an int32 per counter (mtjax.engine.metrics.COUNTERS), then per teacher advised
# steps (int32) and score (float32).
RECORD_BYTES, RECORD_TEACHER_BYTES = 9 + 4 * len(COUNTERS), 8
# Bytes per run and episode of a chunk in flight: its episode table (10 uint32 words), the
# stretch's result buffers (3 words, 4 float32 per teacher) and the records it hands back; the
# records of the chunk before it are held too, while the host takes them.
WORK_BYTES, WORK_TEACHER_BYTES = 52, 16
# Bytes per run of its stacked params, key and placement indices (about 60 scalars).
RUN_BYTES = 256
# Bytes per row of the CLI's episode frame: seven 8-byte key columns (experiment, swept and
# constant axes, seed, episode), return, success, length, advised, the counters; 4 per teacher.
FRAME_BYTES, FRAME_TEACHER_BYTES = 69 + 4 * len(COUNTERS), 4

WAYS_OUT = (
    "ways out: fewer seeds or episodes; runs.block (block= in Python) bounds the runs one "
    "compiled call holds; stream_grid writes each block's episodes to disk instead of holding "
    "them all; runs.shards splits the grid over several jobs"
)


class GridSize(NamedTuple):
    """The numbers a grid's footprint follows from."""

    n_configs: int
    seeds: int
    n_episodes: int
    n_states: int
    n_teachers: int
    per_run_teachers: bool = False
    block: int | None = None  # runs per block (None: all)
    chunk: int | None = None  # episodes per chunk (None: all)

    @property
    def n_runs(self) -> int:
        return self.n_configs * self.seeds

    @property
    def block_runs(self) -> int:
        return min(self.block or self.n_runs, self.n_runs)

    @property
    def chunk_episodes(self) -> int:
        return chunk_size(self.n_episodes, self.chunk)

    @property
    def record(self) -> int:
        """Bytes of one run's records for one episode."""
        return RECORD_BYTES + RECORD_TEACHER_BYTES * self.n_teachers

    @property
    def state(self) -> int:
        """Bytes of one run's carry: its Q-table and a float32 per teacher per score field."""
        return 4 * self.n_states * N_ACTIONS + 4 * len(Scores._fields) * self.n_teachers

    def describe(self) -> str:
        return f"{self.n_configs} configurations × {self.seeds} seeds × {self.n_episodes} episodes"


class Needs(NamedTuple):
    """Bytes by part: in memory at the peak, on disk at the end, on accelerators (GPU) at once."""

    memory: dict[str, int]
    disk: dict[str, int]
    device: dict[str, int]  # what one compiled call of a block holds on its devices


def grid_needs(size: GridSize, *, holds_all: bool, checkpoint: bool, files: bool) -> Needs:
    """What one grid needs.

    Args:
      size: the grid.
      holds_all: every episode stays in memory (``run_grid``) rather than one block's
        (``stream_grid``).
      checkpoint: chunks are saved to disk (all blocks' until the grid ends with ``holds_all``,
        else the unfinished block's).
      files: the episodes are written to disk as results (Parquet: about the records' size).
    """
    runs, block = size.n_runs, size.block_runs
    held = runs if holds_all else block
    teachers = 4 * size.n_teachers * size.n_states * N_ACTIONS
    memory = {
        # a finished block's chunks are joined into one array, and with holds_all the blocks too
        "episode records": 2 * held * size.n_episodes * size.record,
        "Q-tables": (held + 3 * block) * size.state,
        "teachers": teachers * (runs if size.per_run_teachers else 1),
        "the chunk in flight": block
        * size.chunk_episodes
        * (WORK_BYTES + WORK_TEACHER_BYTES * size.n_teachers + 2 * size.record),
        "params and keys": runs * RUN_BYTES,
    }
    disk = {}
    if checkpoint:
        disk["checkpoints"] = held * (size.n_episodes * size.record + 2 * size.state)
    if files:
        disk["episode files"] = runs * size.n_episodes * size.record
    device = {
        "the chunk in flight": memory["the chunk in flight"],
        "Q-tables": 3 * block * size.state,
        "teachers": teachers * (block if size.per_run_teachers else 1),
    }
    return Needs(memory, disk, device)


def study_needs(sizes: list[GridSize], *, checkpoint: bool) -> Needs:
    """What the command line's study needs: each grid in turn, every episode kept as a frame
    (joined into one at the end) and written to ``episodes.parquet``."""
    grids = [grid_needs(s, holds_all=True, checkpoint=checkpoint, files=True) for s in sizes]
    rows = sum(s.n_runs * s.n_episodes for s in sizes)
    teachers = max(s.n_teachers for s in sizes)
    frames = 2 * rows * (FRAME_BYTES + FRAME_TEACHER_BYTES * teachers)
    peak = max(grids, key=lambda n: sum(n.memory.values())).memory
    memory = {**peak, "episode frames": frames}
    disk = {k: sum(n.disk.get(k, 0) for n in grids) for k in grids[0].disk}
    device = max(grids, key=lambda n: sum(n.device.values())).device
    return Needs(memory, disk, device)


def available_memory() -> int | None:
    """Physical memory, or the cgroup limit (a Slurm job's ``--mem``) where that is lower."""
    try:
        total = os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    except (ValueError, OSError, AttributeError):
        return None
    for limit in _cgroup_limits():
        total = min(total, limit)
    return total


def _cgroup_limits() -> list[int]:
    paths = [Path("/sys/fs/cgroup/memory/memory.limit_in_bytes")]  # cgroup v1
    try:
        for line in Path("/proc/self/cgroup").read_text().splitlines():
            if line.startswith("0::"):  # cgroup v2: this process's group and its parents
                group = Path("/sys/fs/cgroup" + line[3:].strip())
                paths += [p / "memory.max" for p in (group, *group.parents)]
    except OSError:
        pass
    limits = []
    for path in paths:
        try:
            text = path.read_text().strip()
        except OSError:
            continue
        if text.isdigit():
            limits.append(int(text))
    return limits


def available_device_memory() -> int | None:
    """The memory of the local accelerators together (None on CPU, or if they do not say).

    The run axis is sharded over them, so a block's compiled call spreads over all of them.
    """
    import jax

    devices = jax.local_devices()
    if not devices or devices[0].platform == "cpu":
        return None
    limits = [(d.memory_stats() or {}).get("bytes_limit") for d in devices]
    if not all(limits):
        return None
    return min(limits) * len(limits)


def available_disk(path: str | Path) -> int:
    """Free bytes (for this user) on the file system that holds or will hold ``path``."""
    path = Path(path).absolute()
    while not path.exists():
        path = path.parent
    return shutil.disk_usage(path).free


def used_disk(path: str | Path) -> int:
    """Bytes of the files under ``path`` (what a resume already has on disk)."""
    path = Path(path)
    if not path.exists():
        return 0
    return sum(f.stat().st_size for f in path.rglob("*") if f.is_file())


def human(n: float) -> str:
    """Bytes as ``12.3 GiB``."""
    for unit in ("B", "KiB", "MiB", "GiB", "TiB", "PiB"):
        if n < 1024 or unit == "PiB":
            return f"{n:.0f} {unit}" if unit == "B" else f"{n:.1f} {unit}"
        n /= 1024
    raise AssertionError


def _parts(parts: dict[str, int]) -> str:
    big = sorted(((v, k) for k, v in parts.items() if v), reverse=True)
    return ", ".join(f"{k} {human(v)}" for v, k in big)


def check_fits(
    needs: Needs, *, what: str, key: str, value, disk_at: str | Path | None = None
) -> None:
    """Raises :class:`ResourceError` if ``needs`` exceeds this machine's memory or disk.

    Args:
      needs: the estimate.
      what: the grid or study, as the message names it.
      key, value: the setting the message is about (e.g. ``runs.seeds``).
      disk_at: the directory the disk figures go to (None: nothing is written). What is
        already under it (a resume's checkpoint) counts as available.
    """
    memory, limit = sum(needs.memory.values()), available_memory()
    if limit is not None and memory > limit:
        raise ResourceError(
            key,
            value,
            f"{what} needs about {human(memory)} of memory ({_parts(needs.memory)}), more than "
            f"the {human(limit)} this machine has; {WAYS_OUT}",
        )
    device, limit = sum(needs.device.values()), available_device_memory()
    if limit is not None and device > limit:
        raise ResourceError(
            key,
            value,
            f"{what} needs about {human(device)} of accelerator memory per block "
            f"({_parts(needs.device)}), more than the {human(limit)} the devices have; {WAYS_OUT}",
        )
    disk = sum(needs.disk.values())
    if disk_at is None or not disk:
        return
    free = available_disk(disk_at) + used_disk(disk_at)
    if disk > free:
        raise ResourceError(
            key,
            value,
            f"{what} needs about {human(disk)} of disk in {disk_at} ({_parts(needs.disk)}), "
            f"more than the {human(free)} free there; {WAYS_OUT}",
        )
