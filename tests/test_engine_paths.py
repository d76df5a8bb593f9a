"""The fast engine computes exactly what the readable reference rollout computes.

The reference (:mod:`mtjax.engine.reference`) plays every episode as a ``lax.scan`` over
``max_steps`` masked steps, its random numbers drawn up front by ``draw_noise``, over the public
kernels and the run's rules. The engine (one flat step loop per run, batched loops of groups of
runs, tables, fences, a carried Q row, prepared teacher rows) must give bit-identical metrics
and Q-tables for every built-in rule and option, for user rules, and whatever the grouping,
stretch or chunk length.
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import mtjax
from mtjax.core.qlearning import greedy
from mtjax.core.types import replace
from mtjax.engine.execute import experiment_keys, run_block
from mtjax.engine.grid import product, run_keys, stack
from mtjax.engine.reference import reference_run
from mtjax.engine.training import train_per_run, train_shared

SP, AP = mtjax.selection_params, mtjax.advice_params
RHO_OMEGA = {"rho": [0.3, 1.0], "omega": [0.2, 0.9]}


def _eps_mean(params, x, u):
    """A user rule: ε-greedy over the mean credited reward, with an ε of its own."""
    mean = x.scores.total / jnp.maximum(x.scores.count, 1.0)
    rnd = jnp.floor(u[1] * mean.shape[0]).astype(jnp.int32)
    return jnp.where(u[2] < params.extra["explore"], rnd, greedy(mean, u[0], True))


def _confident(params, x, u, random_ties):
    """A user advice rule: advise the best action only where the teacher's Q-gap is large."""
    gap = jnp.max(x.teacher) - jnp.min(x.teacher)
    action = greedy(x.teacher, u[0], random_ties)
    return mtjax.Advised(action, gap >= params.extra["gap"], jnp.bool_(False))


EPS_MEAN = mtjax.Selection(_eps_mean, uniforms=3, name="eps_mean")
CONFIDENT = mtjax.Advice(prepare=lambda row: row, advise=_confident, uniforms=1, name="gap")
STUDENT_REWARD = mtjax.Credit(lambda x: (x.r_student, x.advised), "student_reward")

CASES = {
    "drift": (mtjax.drift_run(n_episodes=12), RHO_OMEGA, "drift"),
    "bias": (mtjax.bias_run(n_episodes=12), RHO_OMEGA, "bias"),
    "baseline": (mtjax.drift_run(n_episodes=12, advice=AP(rho=0.0)), {}, None),
    "sigma": (mtjax.drift_run(n_episodes=8), {"sigma": [0.0, 1.5]}, "drift"),
    "sigma_per_episode": (
        mtjax.drift_run(n_episodes=8, advice=AP(sigma=1.0, sigma_per_episode=True)),
        {"sigma": [1.0, 2.5]},
        "drift",
    ),
    "credit_selected_random_ties": (
        mtjax.bias_run(
            n_episodes=8, selection=SP("cumulative", random_ties=True, credit_selected=True)
        ),
        {"rho": [0.5]},
        "bias",
    ),
    "lowest_ties_bootstrap_timeout": (
        mtjax.drift_run(
            n_episodes=8,
            max_steps=30,
            agent=mtjax.agent_params(random_ties=False, bootstrap_timeout=True),
        ),
        {"rho": [0.5]},
        "drift",
    ),
    "softmax_lowest_ties": (
        mtjax.bias_run(
            n_episodes=8, selection=SP("softmax"), agent=mtjax.agent_params(random_ties=False)
        ),
        {"temperature": [0.5, 2.0]},
        "bias",
    ),
    "user_rules": (
        mtjax.bias_run(
            n_episodes=8,
            selection=SP(EPS_MEAN, credit=STUDENT_REWARD, extra={"explore": 0.2}),
            advice=AP(rule=CONFIDENT, extra={"gap": 1.0}),
        ),
        {"explore": [0.0, 0.5], "gap": [0.5, 5.0]},
        "bias",
    ),
}
for _rule, _ties in (("mean", True), ("ucb", False), ("risk", True)):  # cumulative: above
    CASES[f"{_rule}_random_ties_{_ties}"] = (
        mtjax.bias_run(n_episodes=8, selection=SP(_rule, random_ties=_ties)),
        {"rho": [0.7]},
        "bias",
    )
CASES["mistake_under_a_budget"] = (
    mtjax.bias_run(n_episodes=8, advice=AP(strategy="mistake", threshold=0.5)),
    {"budget": [40.0, float("inf")], "rho": [0.8]},
    "bias",
)
CASES["ask_important_under_a_budget"] = (
    mtjax.drift_run(n_episodes=8, advice=AP(strategy="ask_important", threshold=0.5)),
    {"budget": [60.0], "ask_threshold": [0.5, 2.0]},
    "drift",
)
CASES["goal_score_rule_under_drift"] = (
    mtjax.drift_run(n_episodes=8, selection=SP("cumulative")),
    {"rho": [0.7]},
    "drift",
)


@functools.cache
def case(name: str, per_run: bool = False):
    base, axes, kind = CASES[name]
    params, seed_index = stack(base, product(axes, base), 3)
    runs_root, teachers_root = experiment_keys(3)
    keys = run_keys(runs_root, params, seed_index)
    teachers = None
    if kind is not None:
        profiles = mtjax.drift_specialists() if kind == "drift" else mtjax.bias_profiles()
        if per_run:
            teachers = train_per_run(keys, profiles, params, 40)
        else:
            teachers = train_shared(teachers_root, profiles, base, 60)
    t_axis = 0 if per_run else None
    reference = jax.jit(jax.vmap(reference_run, in_axes=(0, 0, t_axis)))
    return keys, params, teachers, jax.device_get(reference(keys, params, teachers))


def assert_same(got, want):
    got_leaves = jax.tree_util.tree_leaves_with_path(got)
    want_leaves = jax.tree.leaves(want)
    assert len(got_leaves) == len(want_leaves) > 0
    for (path, a), b in zip(got_leaves, want_leaves, strict=True):
        where = jax.tree_util.keystr(path)
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b), err_msg=where)


@pytest.mark.parametrize("name", sorted(CASES))
def test_batched_engine_equals_the_reference_scan(name):
    keys, params, teachers, want = case(name)
    assert_same(run_block(keys, params, teachers), want)


def test_per_run_teachers_equal_the_reference_scan():
    keys, params, teachers, want = case("bias", per_run=True)
    assert_same(run_block(keys, params, teachers, per_run_teachers=True), want)


@pytest.mark.parametrize("name", ["bias", "user_rules"])
def test_one_run_alone_equals_the_reference_scan(name):
    keys, params, teachers, want = case(name)
    run = jax.jit(mtjax.run)
    p0 = jax.tree.map(lambda x: x[0], params)
    got = run(keys[0], p0, teachers)
    assert_same(got, jax.tree.map(lambda x: x[0], want))


@pytest.mark.parametrize(("group", "stretch", "chunk"), [(1, 100, None), (5, 4, 5), (0, 100, 4)])
@pytest.mark.parametrize("name", ["bias", "user_rules"])
def test_grouping_stretches_and_chunks_change_nothing(name, group, stretch, chunk, monkeypatch):
    """Chunks that do not divide the episodes (5 of 12: 5, 5, 2; 5 of 8: 5, 3) call one program:
    the shorter last chunk plays the first episodes of the others' program, and a chunk of up
    to 64 episodes those of a program of 8, 16, 32 or 64 (SHARED_EPISODES)."""
    from mtjax.engine import execute

    keys, params, teachers, want = case(name)
    calls = []
    advance = execute._advance

    def counted(*args, **static):
        calls.append(static["n"])
        return advance(*args, **static)

    monkeypatch.setattr(execute, "_advance", counted)
    got = run_block(keys, params, teachers, group=group, chunk=chunk, stretch=stretch)
    assert_same(got, want)
    size = execute.chunk_size(params.n_episodes, chunk)
    assert set(calls) == {execute._program_episodes(params.n_episodes, chunk)}
    assert len(calls) == -(-params.n_episodes // size)


def test_the_accelerator_grouping_is_one_group_per_device(monkeypatch):
    """On a GPU a device's runs step as one group; on CPU in groups of GROUP (same results: the
    test above runs group=0 on CPU)."""
    from mtjax.engine import execute

    class Fake:
        platform = "gpu"

    assert execute.group_for(None) == execute.GROUP
    monkeypatch.setattr(execute.jax, "local_devices", lambda: [Fake()])
    assert execute.group_for(None) == 0


def test_the_counted_wrong_advice_is_the_wrong_branch():
    """wrong_advice counts advised steps whose accuracy coin came up wrong: ω = 1 gives none,
    ω = 0.2 about 80% of the advised steps."""
    _, _, _, (_, metrics) = case("bias")
    wrong, advised = metrics.counts[..., 0], metrics.advised.sum(-1)
    omega = np.repeat(np.asarray(product(RHO_OMEGA)["omega"]), 3)
    assert (wrong <= advised).all()
    assert wrong[omega == 0.9].sum() < wrong[omega == 0.2].sum()
    share = wrong[omega == 0.2].sum() / advised[omega == 0.2].sum()
    n = int(advised[omega == 0.2].sum())
    half = 5 * np.sqrt(0.8 * 0.2 / n)
    assert abs(share - 0.8) < half


def test_each_chunk_is_dispatched_before_the_host_takes_the_one_before(monkeypatch):
    """The devices never wait for the host: chunk k + 1 is dispatched before on_chunk sees
    chunk k, and the progress handed on is chunk k's (the results are those of one call)."""
    from mtjax.engine import execute

    keys, params, teachers, want = case("bias")
    events = []
    advance = execute._Lanes.advance

    def dispatched(self, state, first, take, n, stretch, ready=False):
        events.append(("dispatch", first))
        return advance(self, state, first, take, n, stretch, ready)

    monkeypatch.setattr(execute._Lanes, "advance", dispatched)
    progress = []

    def on_chunk(p):
        events.append(("taken", p.next_episode))
        progress.append(p)

    got = run_block(keys, params, teachers, chunk=5, on_chunk=on_chunk)
    assert events == [
        ("dispatch", 0), ("dispatch", 5), ("taken", 5), ("dispatch", 10), ("taken", 10),
        ("taken", 12),
    ]  # fmt: skip
    assert_same(got, want)
    state, metrics = want
    for p in progress:  # each chunk's own metrics and state, not the next one's
        start, stop = p.next_episode - p.metrics.ret.shape[1], p.next_episode
        np.testing.assert_array_equal(p.metrics.ret, metrics.ret[:, start:stop])
    first_five = run_block(keys, replace(params, n_episodes=5), teachers)
    np.testing.assert_array_equal(progress[0].state.q, first_five[0].q)
    np.testing.assert_array_equal(progress[-1].state.q, state.q)


def test_after_chunk_follows_on_chunk_and_a_block_without_readers_makes_no_progress(
    monkeypatch,
):
    """``after_chunk`` hears (block, next episode) after ``on_chunk`` for every chunk; with no
    ``on_chunk`` no Progress is made (its copies of the chunk and the state are skipped), and
    the results do not change."""
    from mtjax.engine import execute

    keys, params, teachers, want = case("bias")
    copies = []
    episodes = execute._episodes
    monkeypatch.setattr(execute, "_episodes", lambda *a: copies.append(a[1:]) or episodes(*a))
    events = []
    got = run_block(
        keys,
        params,
        teachers,
        chunk=5,
        block=3,
        on_chunk=lambda p: events.append(("progress", p.block, p.next_episode)),
        after_chunk=lambda b, e: events.append(("after", b, e)),
    )
    assert events == [
        ("progress", 3, 5), ("after", 3, 5), ("progress", 3, 10), ("after", 3, 10),
        ("progress", 3, 12), ("after", 3, 12),
    ]  # fmt: skip
    assert copies == [(0, 5), (5, 10), (10, 12)]
    assert_same(got, want)
    copies.clear()
    ticks = []
    got = run_block(keys, params, teachers, chunk=5, after_chunk=lambda b, e: ticks.append(e))
    assert ticks == [5, 10, 12] and copies == []
    assert_same(got, want)


def test_a_grid_makes_progress_only_for_a_checkpoint_or_on_chunk(monkeypatch, tmp_path):
    """``run_grid`` copies each chunk for a Progress only where a checkpoint saves it or the
    caller's ``on_chunk`` reads it; the progress bar ticks either way, results are the same."""
    from mtjax.engine import execute, study

    made, ticks = [], []
    episodes = execute._episodes
    monkeypatch.setattr(execute, "_episodes", lambda *a: made.append(a[1]) or episodes(*a))
    bar = study.tqdm
    monkeypatch.setattr(study, "tqdm", lambda **kw: _Counting(bar(**kw), ticks))
    base = mtjax.drift_run(n_episodes=12)
    grid = functools.partial(mtjax.run_grid, base, {"rho": [0.5]}, seeds=2, chunk=5)
    plain = grid()
    assert made == [] and ticks == [1, 1, 1]
    seen = []
    read = grid(on_chunk=lambda p: seen.append(p.next_episode))
    assert seen == [5, 10, 12] and made == [0, 5, 10]
    made.clear()
    saved = grid(checkpoint=tmp_path / "ckpt")
    assert made == [0, 5, 10]
    for other in (read, saved):
        for name, values in plain.metrics.items():
            np.testing.assert_array_equal(other.metrics[name], values)


class _Counting:
    """A progress bar that also notes each update's step in ``ticks``."""

    def __init__(self, bar, ticks):
        self.bar, self.ticks = bar, ticks

    def update(self, n=1):
        if n:
            self.ticks.append(n)
        return self.bar.update(n)

    def close(self):
        return self.bar.close()


def test_shared_teachers_ignore_advice_and_selection_and_compile_once():
    """Teachers learn alone: bases that differ only in advice, selection, drift sequence, run
    length or the profiles' names train the same teachers with one compiled program."""
    from mtjax.engine import training

    base, profiles = mtjax.drift_run(), mtjax.drift_specialists()
    key = jax.random.key(5)
    want = jax.jit(training.train_teachers, static_argnames=("episodes",))(key, profiles, base, 20)
    first = train_shared(key, profiles, base, 20)
    compiled = training._train_shared.cache_size()
    other = replace(
        base,
        selection=SP(rule="ucb"),
        advice=AP(strategy="mistake", budget=500.0),
        goals=base.goals[:2],
        n_episodes=base.n_episodes + 7,
    )
    second = train_shared(key, replace(profiles, names=tuple("abcde")), other, 20)
    assert training._train_shared.cache_size() == compiled
    for got in (first, second):
        for a, b in zip(jax.tree.leaves(got), jax.tree.leaves(want), strict=True):
            np.testing.assert_array_equal(a, b)


def test_runs_of_other_lengths_share_the_step_loop_of_their_chunks():
    """The step loop is made for a chunk's episodes, not the run's: grids of 10 and 12 episodes
    in chunks of 5 (the last of 2) call one program and give the first episodes alike."""
    from mtjax.engine import execute

    keys, params, teachers, _ = case("bias")
    ten = run_block(keys, replace(params, n_episodes=10), teachers, chunk=5)
    compiled = execute._advance.cache_size()
    twelve = run_block(keys, replace(params, n_episodes=12), teachers, chunk=5)
    assert execute._advance.cache_size() == compiled
    assert_same(jax.tree.map(lambda x: x[:, :10], twelve[1]), ten[1])


def test_per_run_teachers_ignore_the_run_length():
    """Per-run teachers train for their own episodes: runs of other lengths train the same
    teachers with one compiled program."""
    from mtjax.engine import training

    keys, params, _, _ = case("bias")
    profiles = mtjax.bias_profiles()
    first = train_per_run(keys, profiles, params, 20)
    compiled = training._train_per_run._cache_size()
    longer = replace(params, n_episodes=params.n_episodes + 7)
    second = train_per_run(keys, profiles, longer, 20)
    assert training._train_per_run._cache_size() == compiled
    np.testing.assert_array_equal(first.q, second.q)


def test_random_and_fixed_start_teachers_share_one_training_program():
    """The start rule is a leaf: the bias study's fixed-start teachers train with the drift
    specialists' program, and each set learns what its own rule gives."""
    from mtjax.engine import training

    base, key = mtjax.drift_run(), jax.random.key(3)
    train_shared(key, mtjax.drift_specialists(), base, 20)
    compiled = training._train_shared.cache_size()
    fixed = mtjax.bias_profiles()
    got = train_shared(key, fixed, base, 20)
    assert training._train_shared.cache_size() == compiled
    want = jax.jit(training.train_teachers, static_argnames=("episodes",))(key, fixed, base, 20)
    np.testing.assert_array_equal(got.q, want.q)
    drawn = train_shared(key, replace(fixed, random_start=jnp.asarray(True)), base, 20)
    assert not np.array_equal(got.q, drawn.q)


def test_fence_returns_its_input_over_the_range_it_is_used_on():
    from mtjax.engine.rollout import fence

    x = jnp.asarray([0, 1, 3, 4, 399, -1, -(2**24) + 1, 2**24 - 1], jnp.int32)
    out = jax.jit(lambda x, t: fence(x, jnp.minimum(t, 0) + 1))(x, jnp.int32(5))
    assert out.dtype == jnp.int32
    np.testing.assert_array_equal(out, x)
    hlo = jax.jit(lambda x, one: fence(x, one)).lower(x, jnp.int32(1)).compile().as_text()
    assert "divide" in hlo  # the runtime 1 is not folded away


@pytest.mark.parametrize(("n_runs", "n_devices", "group"), [(12, 1, 5), (12, 2, 5), (7, 3, 2)])
def test_a_chunk_is_recorded_in_run_order_whatever_the_layout(n_runs, n_devices, group):
    """Each run's episodes land in its own row of the block's arrays, at the chunk's episodes,
    however the layout dealt runs to lanes (padding lanes dropped)."""
    from mtjax.engine import execute

    lay = execute.layout(n_runs, n_devices, group)
    lanes, chunk, episodes = len(lay.order), 3, 7
    made = np.arange(lanes * chunk * 2, dtype=np.int32).reshape(lanes, chunk, 2)
    out = execute._record(None, {"m": made}, lay.positions, 2, episodes)
    assert out["m"].shape == (n_runs, episodes, 2)
    np.testing.assert_array_equal(out["m"][:, 2:5], made[lay.positions])
    again = execute._record(out, {"m": made + 1}, lay.positions, 4, episodes)
    np.testing.assert_array_equal(again["m"][:, 4:7], made[lay.positions] + 1)
    np.testing.assert_array_equal(again["m"][:, 2:4], made[lay.positions][:, :2])


def test_small_grids_and_short_chunks_share_a_few_shapes_of_program():
    """Shares of up to 32 runs a device are padded to 8, 16 or 32 lanes and short chunks to
    programs of 8, 16, 32 or 64 episodes, so changing the seeds or the episodes of a small grid
    mostly calls a program already compiled; larger shares and an explicit group are kept."""
    from mtjax.engine import execute

    def lanes(n_devices, group=execute.GROUP):
        return [execute.layout(n, n_devices, group).lanes for n in range(1, 120)]

    assert set(lanes(1)[:32]) == set(lanes(2)[:64]) == {8, 16, 32}
    assert lanes(1)[:8] == [8] * 8 and lanes(2)[:16] == [8] * 16 and lanes(1)[32:35] == [33, 34, 35]
    assert set(lanes(1)[49:]) == {execute.GROUP} and lanes(2, group=200)[-1] == 60  # 119 / 2
    accelerator = execute.layout(1250, 2, 1250)  # one group a device: its whole share
    assert accelerator.lanes == 625 and len(accelerator.order) == 1250
    assert {len(execute.layout(n, 2, execute.GROUP).order) for n in range(2, 17)} == {16}
    assert execute.layout(3, 1, 2).lanes == 2 and execute.layout(60, 1, 50).lanes == 50
    sizes = {execute._program_episodes(n, None) for n in range(1, 65)}
    assert sizes == {8, 16, 32, 64} and execute._program_episodes(1000, 250) == 250


def test_a_chunk_of_the_default_length_is_one_stretch():
    """A group's lanes wait for the slowest at every stretch's end: the default chunk (and a
    whole run of 1,000 episodes) must not be cut into shorter stretches, as STRETCH = 100 cut
    chunks of 250 into five of 50."""
    from omegaconf import OmegaConf

    from mtjax.cli.config import CONF_DIR
    from mtjax.engine import execute

    chunk = OmegaConf.load(CONF_DIR / "runs" / "default.yaml").chunk
    for n in (chunk, 1000):
        assert execute._stretch_size(n, execute.STRETCH) == n
    assert execute._stretch_size(250, 100) == 50  # the largest divisor up to the cap
    assert execute._stretch_size(3000, execute.STRETCH) == 1000


def test_stretches_of_consecutive_lanes_end_where_a_device_starts():
    from mtjax.engine.execute import _consecutive

    assert _consecutive(np.arange(10)) == [(0, 10, 0)]
    assert _consecutive(np.arange(10), [0, 5]) == [(0, 5, 0), (5, 10, 5)]
    assert _consecutive(np.array([4, 5, 0, 1, 2, 7])) == [(0, 2, 4), (2, 5, 0), (5, 6, 7)]
