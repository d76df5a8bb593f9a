"""The study's figures and ``report.md``: summary tables, key statistics and figures, linked.

The report is a sequence of sections, each a function ``(ReportInputs) -> str`` in
:data:`SECTIONS`; :func:`build_report` joins them and ends with the audit's sections when it is
given them (:func:`start_audit`, for ``report.audit`` in the config, set by ``exp=paper``). The
figures (:func:`start_figures`) and the audit are worked out in the command line's workers
(:mod:`mtjax.cli.workers`) while the rest is written.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from concurrent.futures import Executor
from functools import partial
from pathlib import Path
from typing import NamedTuple

import numpy as np
import pandas as pd

from mtjax.analysis.info import reference
from mtjax.analysis.tables import (
    DEFAULT_KEYS,
    SHARE_PREFIX,
    config_labels,
    curve_columns,
    learning_curve,
    matches,
    pick_best_medium_worst,
    teacher_columns,
)
from mtjax.audit.context import bias_profiles_context
from mtjax.cli.config import ExperimentSpec
from mtjax.cli.workers import Task
from mtjax.engine.io import write_with

LEGEND_PARAMETERS = ("r_goal", "r_step")  # teacher rewards named in the selection figure


class ReportInputs(NamedTuple):
    name: str  # the study
    outdir: Path
    specs: tuple[ExperimentSpec, ...]
    runs: pd.DataFrame
    summary: pd.DataFrame
    stats: dict
    meta: dict
    figures: tuple[Path, ...]  # written PNGs, under outdir / "figures"


def _grid(spec: ExperimentSpec, axis: str) -> int:
    return len(spec.axes.get(axis, ()))


def _figures():
    """:mod:`mtjax.analysis.figures`, imported where a figure is drawn: matplotlib is loaded
    by the workers (:mod:`mtjax.cli.workers`), not by the command's own process."""
    from mtjax.analysis import figures

    return figures


def _selection(p, c, s, r, *, name, profiles, teachers):
    return _figures().selection_distribution(r, p, name, profiles, teachers)


def _heatmap(p, c, s, r, *, name):
    return _figures().heatmap(s, p, name)


def _trajectories(p, c, s, r, *, name, tau, baseline):
    best = pick_best_medium_worst(s, name)
    return _figures().trajectories(c, p, best, tau, experiment=name, baseline=baseline or "")


def _curve_configs(stem: str, name: str, summary: pd.DataFrame) -> list[dict] | None:
    """The configurations of experiment ``name`` whose learning curves figure ``stem`` draws
    (None: all of them)."""
    if stem == "trajectories":
        return list(pick_best_medium_worst(summary, name).values())
    return None


def _baseline_curve(p, c, s, r, *, name, tau):
    return _figures().baseline_curve(c, p, tau, 20, name)


def _sigma(p, c, s, r, *, name):
    return _figures().sigma_sweep(s, p, name)


def _figure_plan(spec: ExperimentSpec, baseline: str | None) -> list[tuple[str, Callable]]:
    """``(file stem, draw(path, curves, summary, runs))`` of each figure the experiment has data
    for; ``curves`` is its learning curve (with its baseline's) or None where none is needed.
    Each ``draw`` is a module-level function with its keywords bound, so it pickles (a worker
    process may draw it, :mod:`mtjax.cli.workers`)."""
    info, plan = spec.info, []
    name, tau = info.name, info.drift_interval
    rewards = info.selection_rewards
    profiles = {k: rewards[k] for k in LEGEND_PARAMETERS} if rewards else None
    if len(info.teachers) >= 2:
        plan.append(
            ("selection", partial(_selection, name=name, profiles=profiles, teachers=info.teachers))
        )
    if _grid(spec, "rho") >= 2 and _grid(spec, "omega") >= 2:
        plan.append(("heatmap", partial(_heatmap, name=name)))
        if info.drifts:
            plan.append(
                ("trajectories", partial(_trajectories, name=name, tau=tau, baseline=baseline))
            )
    if info.is_baseline and info.drifts:
        plan.append(("baseline_curve", partial(_baseline_curve, name=name, tau=tau)))
    if (
        _grid(spec, "sigma") >= 2 and spec.base.selection.rule.name == "goal"
    ):  # σ blurs goal rule only
        plan.append(("sigma", partial(_sigma, name=name)))
    return plan


def _needs_curves(stem: str) -> bool:
    return stem in ("trajectories", "baseline_curve")


def _rows_of(
    frames: Sequence[pd.DataFrame], wanted: dict[str, list[dict] | None]
) -> pd.DataFrame | None:
    """The :func:`curve_columns` of the rows of each experiment of ``wanted`` in the
    configurations it lists (None: all its rows), as one frame (None without rows). A frame
    whose rows are all wanted is not filtered (a column selection copies nothing)."""
    parts = []
    for frame in frames:
        mask = np.zeros(len(frame), bool)
        for name, configs in wanted.items():
            rows = (frame["experiment"] == name).to_numpy()
            if configs is not None and rows.any():
                picked = [matches(frame, c).to_numpy() for c in configs]
                rows = rows & np.logical_or.reduce(picked)
            mask = mask | rows
        if mask.all():
            parts.append(frame[curve_columns(frame)])
        elif mask.any():
            parts.append(frame.loc[mask, curve_columns(frame)])
    return pd.concat(parts, ignore_index=True) if parts else None


def _curves_wanted(
    plans: dict[str, list], baselines: dict[str, str | None], summary: pd.DataFrame
) -> dict[str, list[dict] | None]:
    """Experiment -> the configurations whose learning curves some figure draws (None: all):
    the trajectories figure draws three of a grid's, so only their rows are reduced."""
    wanted: dict[str, list[dict] | None] = {}

    def want(name: str, configs: list[dict] | None) -> None:
        known = wanted.get(name, [])
        wanted[name] = None if configs is None or known is None else [*known, *configs]

    for name, plan in plans.items():
        for stem, _ in plan:
            if _needs_curves(stem):
                want(name, _curve_configs(stem, name, summary))
                if baselines[name] is not None:
                    want(baselines[name], None)
    return wanted


Draw = Callable[..., object]  # draw(path, *data): writes one figure to path


def _write(path: Path, draw: Draw, data: tuple) -> Path:
    return write_with(path, lambda tmp: draw(tmp, *data))


class Drawing:
    """Figures being drawn: :meth:`draw` each of ``paths``, then :meth:`wait` for the files.

    Args:
      paths: every figure to be drawn, in the order :meth:`wait` returns them.
      workers: draw in them (:func:`mtjax.cli.workers.analysis_workers`), each figure from
        when :meth:`draw` is called; None: draw in this process, at :meth:`wait`.
    """

    def __init__(self, paths: list[Path], workers: Executor | None = None):
        self.paths = list(paths)
        self._workers = workers
        self._tasks: list[Task[Path]] = []

    def draw(self, path: Path, draw: Draw, data: tuple) -> None:
        """Writes ``path`` with ``draw(path, *data)`` (atomically, through
        :func:`mtjax.engine.io.write_with`); with workers, ``draw`` and ``data`` must pickle."""
        self._tasks.append(Task(self._workers, _write, path, draw, data))

    def wait(self) -> list[Path]:
        """:attr:`paths`, once every figure is written; raises what drawing one raised."""
        for task in self._tasks:
            task.result()
        return list(self.paths)


def start_figures(
    outdir: Path,
    specs: tuple[ExperimentSpec, ...],
    episodes: Sequence[pd.DataFrame],
    runs: pd.DataFrame,
    summary: pd.DataFrame,
    workers: Executor | None = None,
) -> Drawing:
    """Starts drawing ``outdir/figures/<figure>_<experiment>.png`` for every figure whose data
    exists: in ``workers`` (:func:`mtjax.cli.workers.analysis_workers`) while the caller goes
    on, or in this process when the caller waits (``workers=None``). The figures that need no
    learning curve go first, so the workers draw them while the curve is computed here.

    Returns:
      The :class:`Drawing`: its ``paths`` in experiment order at once, and
      ``wait()`` for the files.
    """
    infos = [s.info for s in specs]
    baselines = {i.name: getattr(reference(i, infos), "name", None) for i in infos}
    plans = {s.name: _figure_plan(s, baselines[s.name]) for s in specs}
    jobs = [
        (outdir / "figures" / f"{stem}_{name}.png", stem, draw)
        for name, plan in plans.items()
        for stem, draw in plan
    ]
    drawing = Drawing([path for path, _, _ in jobs], workers)
    for path, stem, draw in jobs:
        if not _needs_curves(stem):
            drawing.draw(path, draw, (None, summary, runs))
    rows = _rows_of(episodes, _curves_wanted(plans, baselines, summary))
    curves = learning_curve(rows) if rows is not None else None
    for path, stem, draw in jobs:
        if _needs_curves(stem):
            drawing.draw(path, draw, (curves, summary, runs))
    return drawing


def _cell(value: object) -> str:
    if isinstance(value, float):
        return "" if math.isnan(value) else f"{value:.3g}" if abs(value) < 1e-3 else f"{value:.3f}"
    return str(value).replace("|", "\\|")


def markdown_table(frame: pd.DataFrame) -> str:
    """A GitHub-flavoured markdown table of ``frame`` (floats to 3 decimals, NaN empty)."""
    head = "| " + " | ".join(map(str, frame.columns)) + " |"
    rule = "|" + "|".join("---" for _ in frame.columns) + "|"
    body = ["| " + " | ".join(_cell(v) for v in row) + " |" for row in frame.itertuples(False)]
    return "\n".join([head, rule, *body])


def _experiments(inputs: ReportInputs) -> str:
    rows = []
    for s in inputs.specs:
        times = inputs.meta["experiments"][s.name]
        rows.append(
            {
                "experiment": s.name,
                "selection": s.base.selection.rule.name
                if s.teachers is not None
                else "(no teachers)",
                "teachers": s.teachers.n_teachers if s.teachers is not None else 0,
                "configurations": s.n_configs,
                "seeds": s.seeds,
                "episodes": s.base.n_episodes,
                "drift every": s.constants["drift_interval"] or "no drift",
                "compile + run (s)": f"{times['compile_run_s']:.1f}",
            }
        )
    lines = [f"# Study `{inputs.name}`", "", f"Outputs in `{inputs.outdir}`.", ""]
    return "\n".join([*lines, markdown_table(pd.DataFrame(rows))])


def _summary_of(inputs: ReportInputs, name: str) -> pd.DataFrame:
    rows = inputs.summary[inputs.summary["experiment"] == name]
    shares = [c for c in teacher_columns(rows, SHARE_PREFIX) if rows[c].notna().any()]
    cols = ["n_runs", "mean_return", "std_return", "success_rate", "std_success", "mean_length"]
    cols += ["advised_share", *shares, "recovery_episodes"]
    table = rows[[c for c in cols if c in rows and rows[c].notna().any()]]
    return pd.concat([config_labels(rows).rename("configuration"), table], axis=1)


def _p(p: float | None) -> str:
    if p is None:
        return "p undefined"
    return "p < 0.001" if p < 0.001 else f"p = {p:.3f}"


def _stats_lines(stats: dict | None) -> list[str]:
    if not stats:
        return []
    lines = []
    if stats.get("anova"):
        terms = ", ".join(
            f"{k}: F={v['F']:.2f}, {_p(v['p'])}, η²={v['eta_sq']:.3f}"
            for k, v in stats["anova"].items()
            if k != "residual" and v.get("F") is not None
        )
        lines.append(f"- Two-way ANOVA of per-run mean return: {terms}")
    if stats.get("tukey"):
        n_sig = sum(p["reject"] for p in stats["tukey"])
        lines.append(f"- Tukey HSD: {n_sig} of {len(stats['tukey'])} pairs differ (α = 0.05)")
    if stats.get("cohens_d") and stats["cohens_d"].get("d") is not None:
        d = stats["cohens_d"]
        lines.append(f"- Best ({d['config']['label']}) vs baseline: d={d['d']:.2f}, {_p(d['p'])}")
    if stats.get("selection"):
        sel = stats["selection"]
        shares = ", ".join(f"{k} {100 * v:.1f}%" for k, v in sel["shares"].items())
        g = sel["gof"]
        lines.append(f"- Selection shares: {shares}; χ²={g['chi2']:.1f}, V={g['cramers_v']:.3f}")
    for param, r in (stats.get("pearson") or {}).items():
        if r.get("r") is not None:
            lines.append(f"- Pearson r({param}, share) = {r['r']:.3f} ({_p(r['p'])})")
    return lines


def _results(inputs: ReportInputs) -> str:
    parts = []
    for s in inputs.specs:
        pics = [p for p in inputs.figures if p.stem.endswith(f"_{s.name}")]
        links = [f"![{p.stem}](figures/{p.name})" for p in pics]
        stats = _stats_lines(inputs.stats.get(s.name))
        table = markdown_table(_summary_of(inputs, s.name))
        parts.append("\n".join([f"## {s.name}", "", table, "", *stats, "", *links]).rstrip())
    return "\n\n".join(parts)


def _timings(inputs: ReportInputs) -> str:
    wall = pd.DataFrame([{k: f"{v:.1f}" for k, v in inputs.meta["wall_s"].items()}])
    return "## Wall times (s)\n\n" + markdown_table(wall)


def _files(inputs: ReportInputs) -> str:
    names = ["episodes.parquet", "runs.csv", "summary.csv", "stats.json", "config.yaml"]
    keys = ", ".join(k for k in DEFAULT_KEYS)
    items = [f"- [{n}]({n})" for n in [*names, "meta.json"]]
    return "\n".join(["## Files", "", f"Rows are keyed by {keys} and seed.", "", *items])


SECTIONS: tuple[Callable[[ReportInputs], str], ...] = (_experiments, _results, _timings, _files)


def start_audit(outdir: Path, runs: pd.DataFrame, workers: Executor | None = None) -> Task[str]:
    """Starts :func:`mtjax.audit.report.audit_markdown` of the study's runs: in a worker while
    the caller goes on, or in this process at ``result()`` (``workers=None``). Its inputs from
    the presets are computed here: workers never touch JAX."""
    return Task(workers, "mtjax.audit.report:audit_markdown", outdir, runs, bias_profiles_context())


def build_report(inputs: ReportInputs, audit: str = "") -> str:
    """The markdown of ``report.md``: every section of :data:`SECTIONS`, then ``audit`` (the
    audit's sections, :func:`start_audit`)."""
    sections = [section(inputs) for section in SECTIONS]
    return "\n\n".join(s for s in [*sections, audit] if s) + "\n"
