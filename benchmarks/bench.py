"""The benchmark: ``python -m benchmarks [--quick] [--devices 1 2] [--numpy-runs 25]``.

For the drift, bias and whole paper studies it prints compile time, run time, episodes and real
environment steps per second (the sum of episode lengths: steps after an episode ended are not
counted) and peak memory (the peak resident set size of a fresh process that ran only that
study), once per device count; then the plain per-step NumPy loop (``benchmarks/numpy_loop.py``)
on runs of each experiment, one per configuration of its grid (at most ``--numpy-runs``), and
the ratio of the two per run and per real step; then the Numba peer (``benchmarks/numba_loop.py``,
the loop a researcher who cares about speed would write) on the whole drift and bias studies, on
each ``--threads`` count, with mtjax's speed-up over it per study, per real step and per real step
per core, all in this one invocation. Numba is optional (``pip install -e ".[numba]"``); without
it the benchmark says so in one line and goes on.

``--rounds R`` measures every child R times. A round runs each study on each device count, each
followed at once by the Numba peer on as many threads (a fresh process each, its compile cache
cold for its first only): 1 device, 1 thread, 2 devices, 2 threads. The tables show each one's
median run time, and a line per speed-up lists every round's. mtjax against the peer is the
median of the rounds' ratios, each of a pair measured back to back: on a shared machine whose
speed moves by 10–25% within minutes, a ratio of times measured minutes apart is a sample of
that drift, not a figure.

``python -m benchmarks --stream 100000`` instead runs the drift grid with 100,000 runs (4,000
seeds per configuration) through ``mtjax.stream_grid``, block by block to Parquet files, and
prints its wall time, steps per second, disk use and peak memory (bounded by one block). Into
an ``--out`` that holds blocks already (default ``bench_stream``) it resumes, and says how many
blocks it found there.
"""

from __future__ import annotations

import argparse
import itertools
import json
import os
import platform
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from mtjax.engine.pages import small_pages

STUDIES = ("drift", "bias", "paper")
NUMBA_STUDIES = ("drift", "bias")  # the studies the Numba peer implements
ROOT = Path(__file__).resolve().parents[1]  # the checkout: ``python -m benchmarks`` runs here


def _specs(study: str, seeds: int, episodes: int, chunk: int | None = None):
    from hydra import compose, initialize_config_dir

    from mtjax.cli.config import CONF_DIR, build_experiments, register_schema

    overrides = [
        f"+exp={study}",
        f"runs.seeds={seeds}",
        f"runs.episodes={episodes}",
        "runs.checkpoint=false",
        *([f"runs.chunk={chunk}"] if chunk else []),
    ]
    register_schema()
    with initialize_config_dir(str(CONF_DIR), version_base="1.3"):
        cfg = compose("config", overrides=overrides)
    return build_experiments(cfg, tuple(overrides))


def child(study: str, devices: int, seeds: int, episodes: int, chunk: int | None = None) -> dict:
    """Runs one study in this (fresh) process and measures it."""
    from mtjax.engine.devices import use_cpu_cores, whole_loops

    use_cpu_cores(devices)
    whole_loops()
    import jax

    from mtjax.cli.pipeline import run_experiment

    out = {"teacher_s": 0.0, "compile_s": 0.0, "run_s": 0.0, "runs": 0, "episodes": 0, "steps": 0}
    with tempfile.TemporaryDirectory() as tmp:
        for spec in _specs(study, seeds, episodes, chunk):
            frame, times = run_experiment(spec, Path(tmp))
            out["teacher_s"] += times.get("teacher_training_s", 0.0)
            out["compile_s"] += times["compile_s"]
            out["run_s"] += times["compile_run_s"] - times["compile_s"]
            out["runs"] += spec.n_configs * spec.seeds
            out["episodes"] += len(frame)
            out["steps"] += int(frame["length"].sum())
    out["peak_rss_mb"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    out["devices"] = len(jax.devices())
    return out


def measure(study: str, devices: int, seeds: int, episodes: int, chunk: int | None = None) -> dict:
    """:func:`child` in a subprocess, so its peak memory is its own."""
    env = {k: v for k, v in os.environ.items() if k not in ("XLA_FLAGS", "JAX_NUM_CPU_DEVICES")}
    small_pages(env)  # as the command line runs
    cmd = [
        sys.executable,
        "-m",
        "benchmarks",
        "--child",
        study,
        "--devices",
        str(devices),
        "--seeds",
        str(seeds),
        "--episodes",
        str(episodes),
        *(["--chunk", str(chunk)] if chunk else []),
    ]
    done = subprocess.run(cmd, capture_output=True, text=True, env=env, check=True, cwd=ROOT)
    return json.loads(done.stdout.strip().splitlines()[-1])


def numba_child(study: str, threads: list[int], seeds: int, episodes: int) -> dict:
    """The Numba peer's whole ``study`` in this (fresh) process, once at each thread count.

    The grid, seeds per configuration and teacher episodes are the mtjax study's (``_specs``),
    the teachers shared by all runs as there. Compile time is the first call of each kernel (the
    teacher trainer, then the students, on one episode; Numba compiles once whatever the thread
    count); run time is a later call on the whole study. ``measure_numba`` points Numba's cache
    at a new directory, so the compile is cold as in a researcher's first run, or at the
    directory of the study's first process, whose compile is the one reported.
    """
    import numba

    from benchmarks import numba_loop as nl

    spec = _specs(study, seeds, episodes)[0]
    grid = itertools.product(spec.axes["rho"], spec.axes["omega"], spec.axes["sigma"])
    rho, omega, sigma = (np.repeat(axis, spec.seeds) for axis in np.array(list(grid)).T)
    start = time.perf_counter()
    teacher_q = nl.train_teachers(study, 0, 1)
    nl.study(study, teacher_q, rho[:1], omega[:1], sigma[:1], episodes=1)
    out = {"compile_s": time.perf_counter() - start, "runs": len(rho), "by_threads": {}}
    start = time.perf_counter()
    teacher_q = nl.train_teachers(study, 0, spec.teacher_episodes)
    out["teacher_s"] = time.perf_counter() - start
    for n in threads:
        numba.set_num_threads(min(n, numba.config.NUMBA_NUM_THREADS))
        start = time.perf_counter()
        r = nl.study(study, teacher_q, rho, omega, sigma, episodes=episodes)
        run_s = time.perf_counter() - start
        out["by_threads"][numba.get_num_threads()] = {
            "run_s": run_s,
            "episodes": r["length"].size,
            "steps": int(r["length"].sum()),
        }
    out["numba"] = numba.__version__
    return out


def measure_numba(study: str, threads: list[int], seeds: int, episodes: int, cache=None) -> dict:
    """:func:`numba_child` in a subprocess, its Numba cache in ``cache`` (default: a new
    temporary directory, so the compile is cold)."""
    with tempfile.TemporaryDirectory() as fresh:
        env = small_pages({**os.environ, "NUMBA_CACHE_DIR": str(cache or fresh)})
        env.pop("NUMBA_NUM_THREADS", None)
        cmd = [sys.executable, "-m", "benchmarks", "--numba-child", study, "--threads"]
        cmd += [str(n) for n in threads] + ["--seeds", str(seeds), "--episodes", str(episodes)]
        done = subprocess.run(cmd, capture_output=True, text=True, env=env, check=True, cwd=ROOT)
    return json.loads(done.stdout.strip().splitlines()[-1])


def round_plan(devices: list[int], threads: list[int]) -> list[tuple[str, int]]:
    """One round's measurements of a study, in order: each mtjax device count, followed by the
    Numba peer on as many threads where ``threads`` has that count, then the peer's other
    thread counts. A pair measured back to back meets the machine in the same state, which on a
    shared VM moves by a quarter within minutes."""
    plan = []
    for d in dict.fromkeys(devices):
        plan.append(("mtjax", d))
        if d in threads:
            plan.append(("numba", d))
    plan += [("numba", n) for n in dict.fromkeys(threads) if n not in devices]
    return plan


def merge_peer(children: list[dict]) -> dict:
    """The peer's measurements of one study, one :func:`numba_child` per round and thread
    count, as one: compile and teacher times from the first (the cold compile), and each thread
    count's :func:`median_run` of its measurements in the order measured."""
    by_threads: dict[str, list[dict]] = {}
    for child in children:
        for n, t in child["by_threads"].items():
            by_threads.setdefault(str(n), []).append(t)
    return {**children[0], "by_threads": {n: median_run(ts) for n, ts in by_threads.items()}}


def have_numba() -> bool:
    """Whether the optional Numba peer can run here (``pip install -e ".[numba]"``)."""
    try:
        import numba  # noqa: F401
    except ImportError:
        return False
    return True


def _against_one(by_study: dict[str, dict[int, object]]):
    """(study, n, value on 1, value on n) for each larger count of each study that has a 1."""
    for study, by in by_study.items():
        if 1 in by:
            yield from ((study, n, by[1], v) for n, v in sorted(by.items()) if n > 1)


def speedups(what: str, times: dict[str, dict[int, float]]) -> str:
    """One line: each study's run time on 1 device or thread over its time on each larger count
    (``times``: study -> count -> run seconds); studies without a count of 1 are left out."""
    parts = [f"{study} {n}: {one / t:.2f}×" for study, n, one, t in _against_one(times)]
    return f"speed-up of {what} (run time on 1 / on n): " + (", ".join(parts) or "none measured")


def round_speedups(what: str, rounds: dict[str, dict[int, list[float]]]) -> str:
    """One line: each round's speed-up (``rounds``: study -> count -> run seconds per round),
    the median's in :func:`speedups`."""
    parts = [
        f"{study} {n}: " + " ".join(f"{a / b:.2f}×" for a, b in zip(ones, ts, strict=True))
        for study, n, ones, ts in _against_one(rounds)
    ]
    return f"  {what}, each round: " + ("; ".join(parts) or "none measured")


def speedup_lines(what: str, rounds: dict[str, dict[int, list[float]]]) -> str:
    """:func:`speedups` of the median run times, and :func:`round_speedups` below it where there
    was more than one round (``rounds``: study -> count -> run seconds per round)."""
    medians = {s: {n: float(np.median(ts)) for n, ts in by.items()} for s, by in rounds.items()}
    lines = [speedups(what, medians)]
    if any(len(ts) > 1 for by in rounds.values() for ts in by.values()):
        lines.append(round_speedups(what, rounds))
    return "\n".join(lines)


def median_run(measured: list[dict]) -> dict:
    """The first of one study's measurements, its run time the median of all of them (every
    one in ``runs_s``)."""
    runs = [m["run_s"] for m in measured]
    return {**measured[0], "run_s": float(np.median(runs)), "runs_s": runs}


def numba_peer(args, rows: dict, measured: dict[str, dict] | None) -> None:
    """Prints the Numba peer's table and mtjax's speed-up over it (``measured``: study -> its
    :func:`merge_peer`; None where numba is not installed).

    Ratios are the peer's time over mtjax's (> 1: mtjax is faster): per study (run time, compile
    and teachers excluded), per real step, and per real step per core (the time of a step times
    the threads or devices that ran it). Each mtjax device count is set beside each thread
    count, round by round (:func:`round_plan` measures a round's pair back to back): a ratio is
    the median of the rounds' ratios, and a line lists each round's.
    """
    if measured is None:
        print('\nNumba peer: skipped, numba is not installed (pip install -e ".[numba]").')
        return
    if not measured:
        return
    version = next(iter(measured.values()))["numba"]
    print(
        f"\nNumba peer (benchmarks/numba_loop.py, Numba {version}), the whole study in a fresh "
        "process, cold compile cache for its first:"
    )
    print(
        f"{'study':<7} {'thr':>3} {'runs':>6} {'teach s':>8} {'compile s':>9} {'run s':>7} "
        f"{'episodes/s':>11} {'steps/s':>11} {'ns/step/core':>12}"
    )
    for study, m in measured.items():
        for n, t in m["by_threads"].items():
            print(
                f"{study:<7} {n:>3} {m['runs']:>6} {m['teacher_s']:>8.2f} {m['compile_s']:>9.2f} "
                f"{t['run_s']:>7.2f} {t['episodes'] / t['run_s']:>11,.0f} "
                f"{t['steps'] / t['run_s']:>11,.0f} {t['run_s'] * int(n) / t['steps'] * 1e9:>12.1f}"
            )
    threads = {
        s: {int(n): t["runs_s"] for n, t in m["by_threads"].items()} for s, m in measured.items()
    }
    print(speedup_lines("more threads", threads))
    print(
        "\nmtjax against the Numba peer (peer time / mtjax time; > 1: mtjax is faster; the "
        "median of the rounds' pairs):"
    )
    print(
        f"{'study':<7} {'dev':>3} {'thr':>3} {'per study':>9} {'per step':>9} {'per step·core':>13}"
    )
    each = []
    for study, m in measured.items():
        for d in dict.fromkeys(args.devices):
            jx = rows[study, d]
            for n, t in m["by_threads"].items():
                pairs = [nb / j for nb, j in zip(t["runs_s"], jx["runs_s"], strict=True)]
                per_study = float(np.median(pairs))
                steps = jx["steps"] / t["steps"]  # the same runs each round
                per_core = per_study * steps * int(n) / jx["devices"]
                print(
                    f"{study:<7} {jx['devices']:>3} {n:>3} {per_study:>8.2f}× "
                    f"{per_study * steps:>8.2f}× {per_core:>12.2f}×",
                    flush=True,
                )
                if len(pairs) > 1 and int(n) == jx["devices"]:
                    rounds = " ".join(f"{r * steps:.2f}×" for r in pairs)
                    each.append(f"{study} {jx['devices']} against {n}: {rounds}")
    if each:
        print("  per real step, each round: " + "; ".join(each))


def _row(study: str, m: dict) -> str:
    """A line of mtjax's table: one study on one device count."""
    return (
        f"{study:<7} {m['devices']:>3} {m['runs']:>6} {m['teacher_s']:>8.2f} "
        f"{m['compile_s']:>9.2f} {m['run_s']:>7.2f} {m['episodes'] / m['run_s']:>11,.0f}"
        f" {m['steps'] / m['run_s']:>11,.0f} {m['peak_rss_mb']:>8.0f}"
    )


def spread(n: int, runs: int, rng: np.random.Generator) -> np.ndarray:
    """``runs`` indices of ``n`` configurations: whole random permutations, then part of one."""
    order = [rng.permutation(n) for _ in range(-(-runs // n))]
    return np.concatenate(order)[:runs]


def numpy_sample(spec, runs: int, episodes: int, rng: np.random.Generator) -> dict:
    """Times the NumPy loop on ``runs`` runs at configurations of ``spec``'s grid.

    The configurations are drawn without replacement, and with ``runs`` at least the grid's size
    every configuration runs (the rest again in a new draw), so the mean time per run estimates
    the whole grid's: a run's length depends on its configuration (low ρ·ω runs learn slowly).
    """
    from benchmarks import numpy_loop as loop

    experiment = (
        "baseline"
        if spec.teachers is None
        else ("bias" if spec.base.selection.rule.name == "cumulative" else "drift")
    )
    teacher_q = (
        None
        if experiment == "baseline"
        else loop.train_teachers(experiment, np.random.default_rng(0), spec.teacher_episodes)
    )
    configs = (
        [dict(rho=0.0, omega=0.0, sigma=0.0)]
        if not spec.axes
        else [
            dict(rho=r, omega=o, sigma=s)
            for r in spec.axes["rho"]
            for o in spec.axes["omega"]
            for s in spec.axes["sigma"]
        ]
    )
    seconds, steps = 0.0, 0
    for k, i in enumerate(spread(len(configs), runs, rng)):
        start = time.perf_counter()
        out = loop.run_student(
            np.random.default_rng(k),  # a configuration drawn twice runs with another seed
            teacher_q,
            experiment=experiment,
            episodes=episodes,
            **configs[i],
        )
        seconds += time.perf_counter() - start
        steps += int(out["length"].sum())
    return {"s_per_run": seconds / runs, "s_per_step": seconds / steps}


# The widest vector extension first (x86, then Arm): XLA's CPU code for the step loop runs 16
# lanes to a vector with AVX-512 and 8 with AVX2, so figures from the two are not comparable.
VECTOR_FLAGS = (
    ("avx512f", "AVX-512"),
    ("avx2", "AVX2"),
    ("avx", "AVX"),
    ("sse4_2", "SSE4.2"),
    ("sve", "SVE"),
    ("asimd", "NEON"),
)


def cpu_of(cpuinfo: str) -> tuple[str | None, str | None]:
    """The model name and the widest vector extension that a ``/proc/cpuinfo`` text names."""
    fields = [line.split(":", 1) for line in cpuinfo.splitlines() if ":" in line]
    names = [v.strip() for k, v in fields if k.strip() == "model name"]
    flags = next((set(v.split()) for k, v in fields if k.strip() in ("flags", "Features")), set())
    vector = next((name for flag, name in VECTOR_FLAGS if flag in flags), None)
    return (names[0] if names else None), vector


def machine() -> str:
    import jax

    try:
        with open("/proc/cpuinfo") as f:
            name, vector = cpu_of(f.read())
    except OSError:  # not Linux
        name, vector = None, None
    cpu = name or platform.processor() or platform.machine()
    return (
        f"{cpu}{f' ({vector})' if vector else ''}; {os.cpu_count()} cores; "
        f"JAX {jax.__version__} ({jax.default_backend()}); Python {platform.python_version()}"
    )


def stream(runs: int, out: str, block: int, episodes: int) -> dict:
    """The drift study's grid with ``runs`` runs, streamed block by block to ``out``.

    The grid is ``+exp=drift`` with as many seeds per configuration as ``runs`` needs. Returns
    the wall time, the real steps, the block files and the peak RSS, which one block bounds
    whatever ``runs`` is. A second call with the same ``out`` resumes: ``resumed_blocks`` says
    how many blocks were on disk already, and the steps and steps/s count the others only.
    """
    from mtjax.engine.devices import use_cpu_cores, whole_loops

    use_cpu_cores()
    whole_loops()
    import jax

    from mtjax.engine.stream import block_file, stream_grid

    spec = _specs("drift", 1, episodes)[0]
    held = set(block_file(out, 0).parent.glob("block_*.parquet"))  # before this call
    start = time.perf_counter()
    streamed = stream_grid(
        spec.base,
        spec.axes,
        out=out,
        seeds=-(-runs // spec.n_configs),
        seed=spec.seed,
        teachers=spec.teachers,
        teacher_episodes=spec.teacher_episodes,
        block=block,
        chunk=min(episodes, 100),
        progress=None,
    )
    wall = time.perf_counter() - start
    return {
        "runs": int(streamed.finite.size),
        "finite": int(streamed.finite.sum()),
        "blocks": len(streamed.files),
        "resumed_blocks": len(held & set(streamed.files)),
        "disk_mb": sum(f.stat().st_size for f in streamed.files) / 2**20,
        "steps": streamed.steps,
        "wall_s": wall,
        "steps_per_s": streamed.steps / wall,
        "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
        "devices": len(jax.devices()),
    }


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="5 seeds × 200 episodes")
    ap.add_argument("--seeds", type=int, default=50)
    ap.add_argument("--episodes", type=int, default=1000)
    ap.add_argument(
        "--chunk",
        type=int,
        help="mtjax's episodes per compiled call (default: runs.chunk's, 250); each chunk ends "
        "with the devices waiting for each other",
    )
    ap.add_argument("--devices", type=int, nargs="+", default=[1, os.cpu_count() or 1])
    ap.add_argument(
        "--numpy-runs", type=int, default=25, help="NumPy-loop runs per experiment (drift grid: 25)"
    )
    ap.add_argument("--studies", nargs="+", default=list(STUDIES), choices=STUDIES)
    ap.add_argument(
        "--threads",
        type=int,
        nargs="+",
        default=[os.cpu_count() or 1, 1],
        help="thread counts of the Numba peer (drift and bias)",
    )
    ap.add_argument(
        "--rounds",
        type=int,
        default=1,
        help="measure mtjax's children and the Numba peer's runs this many times, alternating; "
        "the tables show medians",
    )
    ap.add_argument("--child", choices=STUDIES, help=argparse.SUPPRESS)
    ap.add_argument("--numba-child", choices=NUMBA_STUDIES, help=argparse.SUPPRESS)
    ap.add_argument(
        "--stream", type=int, metavar="RUNS", help="only stream a drift grid of RUNS runs to disk"
    )
    ap.add_argument("--out", default="bench_stream", help="--stream's output directory")
    ap.add_argument("--block", type=int, default=1250, help="runs per block with --stream")
    args = ap.parse_args(argv)
    if args.rounds < 1:
        ap.error(f"--rounds must be at least 1, got {args.rounds}")
    if args.stream:
        streamed = stream(args.stream, args.out, args.block, args.episodes)
        print(json.dumps(streamed))
        if streamed["resumed_blocks"]:
            print(
                f"note: {args.out} held {streamed['resumed_blocks']} of {streamed['blocks']} "
                "blocks from an earlier call, so the steps and steps/s count the rest only; "
                "to time the whole stream, remove it or pass another --out",
                file=sys.stderr,
            )
        return
    if args.quick:
        args.seeds, args.episodes = 5, 200
    if args.child:
        print(json.dumps(child(args.child, args.devices[0], args.seeds, args.episodes, args.chunk)))
        return
    if args.numba_child:
        peer = numba_child(args.numba_child, args.threads, args.seeds, args.episodes)
        print(json.dumps(peer))
        return
    print(f"machine: {machine()}")
    chunks = f", mtjax in chunks of {args.chunk} episodes" if args.chunk else ""
    rounds = f", medians of {args.rounds} alternating rounds" if args.rounds > 1 else ""
    print(
        f"scale: {args.seeds} seeds per configuration × {args.episodes} episodes{chunks}{rounds}\n"
    )
    rng = np.random.default_rng(0)
    head = (
        f"{'study':<7} {'dev':>3} {'runs':>6} {'teach s':>8} {'compile s':>9} {'run s':>7} "
        f"{'episodes/s':>11} {'steps/s':>11} {'peak MB':>8}"
    )
    print(head)
    peer = have_numba()
    measured, peer_runs = {}, {}
    with tempfile.TemporaryDirectory() as caches:  # the peer's, one a study: cold at its first
        for r in range(args.rounds):
            if args.rounds > 1:
                print(f"round {r + 1}:")
            for study in args.studies:
                threads = args.threads if peer and study in NUMBA_STUDIES else []
                for who, n in round_plan(args.devices, threads):
                    if who == "numba":
                        cache = Path(caches) / study
                        cache.mkdir(exist_ok=True)
                        got = measure_numba(study, [n], args.seeds, args.episodes, cache=cache)
                        peer_runs.setdefault(study, []).append(got)
                        continue
                    m = measure(study, n, args.seeds, args.episodes, args.chunk)
                    measured.setdefault((study, n), []).append(m)
                    print(_row(study, m), flush=True)
    rows = {key: median_run(ms) for key, ms in measured.items()}
    if args.rounds > 1:
        print("medians:")
        for (study, _), m in rows.items():
            print(_row(study, m))
    devices = {
        s: {rows[s, d]["devices"]: rows[s, d]["runs_s"] for d in args.devices} for s in args.studies
    }
    print(speedup_lines("more devices", devices))
    print(
        f"\nNumPy loop, {args.numpy_runs} runs per experiment spread over its grid's "
        "configurations (teacher training excluded):"
    )
    print(
        f"{'study':<7} {'dev':>3} {'numpy s/run':>11} {'mtjax s/run':>11} {'per run':>8} "
        f"{'numpy µs/step':>13} {'mtjax µs/step':>13} {'per step':>8}"
    )
    for study in args.studies:
        specs = _specs(study, args.seeds, args.episodes)
        samples = [(s, numpy_sample(s, args.numpy_runs, args.episodes, rng)) for s in specs]
        n_runs = sum(s.n_configs * s.seeds for s, _ in samples)
        np_run = sum(x["s_per_run"] * s.n_configs * s.seeds for s, x in samples) / n_runs
        np_step = float(np.mean([x["s_per_step"] for _, x in samples]))
        for d in dict.fromkeys(args.devices):
            m = rows[study, d]
            jx_run, jx_step = m["run_s"] / m["runs"], m["run_s"] / m["steps"]
            print(
                f"{study:<7} {m['devices']:>3} {np_run:>11.4f} {jx_run:>11.5f} "
                f"{np_run / jx_run:>7.0f}× {np_step * 1e6:>13.2f} {jx_step * 1e6:>13.3f} "
                f"{np_step / jx_step:>7.0f}×",
                flush=True,
            )
    if any(s in NUMBA_STUDIES for s in args.studies):  # the peer's table, or why there is none
        numba_peer(args, rows, {s: merge_peer(c) for s, c in peer_runs.items()} if peer else None)


if __name__ == "__main__":
    main()
