"""Two checkouts side by side: ``python -m benchmarks.compare OTHER [--rounds 3] [--devices 2]``.

Runs the benchmark's child measurement (one study in a fresh process) of this checkout and of
``OTHER`` (e.g. a ``git worktree`` of an older commit) in turns, ``--rounds`` times per study, and
prints each side's median compile and run time and the ratio of run times (this / other). Turns
alternate so that both sides see the same load on a shared machine. ``OTHER`` may be any commit
with a benchmark child: ``python -m benchmarks`` or, before it moved, ``python -m mtjax.bench``.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np

from benchmarks.bench import ROOT, STUDIES


def _module(checkout: Path) -> str:
    return "benchmarks" if (checkout / "benchmarks" / "__main__.py").exists() else "mtjax.bench"


def child(checkout: Path, study: str, devices: int, seeds: int, episodes: int) -> dict:
    """One fresh-process measurement of ``study`` by ``checkout``'s own code."""
    drop = ("XLA_FLAGS", "JAX_NUM_CPU_DEVICES", "PYTHONPATH")
    env = {k: v for k, v in os.environ.items() if k not in drop}
    env["PYTHONPATH"] = str(checkout)
    args = ["--child", study, "--devices", str(devices)]
    args += ["--seeds", str(seeds), "--episodes", str(episodes)]
    cmd = [sys.executable, "-m", _module(checkout), *args]
    done = subprocess.run(cmd, capture_output=True, text=True, env=env, cwd=checkout)
    if done.returncode != 0:
        raise SystemExit(f"{checkout}: the benchmark child failed:\n{done.stderr[-2000:]}")
    return json.loads(done.stdout.strip().splitlines()[-1])


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("other", type=Path, help="the other checkout")
    ap.add_argument("--studies", nargs="+", default=list(STUDIES), choices=STUDIES)
    ap.add_argument("--devices", type=int, default=os.cpu_count() or 1)
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--seeds", type=int, default=50)
    ap.add_argument("--episodes", type=int, default=1000)
    args = ap.parse_args(argv)
    sides = {"this": ROOT, "other": args.other.resolve()}
    print(f"this: {sides['this']}\nother: {sides['other']}")
    print(f"{args.rounds} rounds, {args.devices} devices, {args.seeds} seeds × {args.episodes}")
    print(f"{'study':<7} {'side':<6} {'compile s':>9} {'run s':>7} {'runs':>6}  run s per round")
    for study in args.studies:
        times = {side: [] for side in sides}
        for _ in range(args.rounds):
            for side, checkout in sides.items():
                m = child(checkout, study, args.devices, args.seeds, args.episodes)
                times[side].append(m)
        for side in sides:
            runs = [m["run_s"] for m in times[side]]
            compile_s = np.median([m["compile_s"] for m in times[side]])
            each = " ".join(f"{r:.2f}" for r in runs)
            n = times[side][0]["runs"]
            print(f"{study:<7} {side:<6} {compile_s:>9.2f} {np.median(runs):>7.2f} {n:>6}  {each}")
        ratio = np.median([m["run_s"] for m in times["this"]]) / np.median(
            [m["run_s"] for m in times["other"]]
        )
        print(f"{study:<7} this / other run time: {ratio:.3f}", flush=True)


if __name__ == "__main__":
    main()
