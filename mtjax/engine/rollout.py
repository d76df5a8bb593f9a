"""One run: a student (or a lone Q-learner) over its episodes, stepped as one flat loop.

A run is played as a loop over steps, not over episodes of ``max_steps`` masked steps: when an
episode ends, the next step starts the next episode. So a run costs the steps it takes (under
``vmap``, the steps its slowest companion takes), not ``n_episodes × max_steps``.

``run_episodes`` advances one run by a fixed number of episodes from any episode index, so a
sweep can run in chunks and resume; the random numbers of episode ``e`` come from
``fold_in(run_key, e)`` alone, so chunking never changes a result. Step ``t`` of an episode uses
row ``t`` of the episode's :func:`draw_noise` block, computed when the step is taken
(:mod:`mtjax.engine.prng`), so the numbers are those of the bulk draw without paying for the
steps an episode never reaches.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from mtjax.core import env as gw
from mtjax.core.advice import Advice, AdviceInputs, AdviceParams, perceived_goal
from mtjax.core.credit import CreditInputs, Scores, book, init_scores, ledger_of, scores_of, spent
from mtjax.core.qlearning import AgentParams, epsilon, epsilon_greedy, pick, q_update_value
from mtjax.core.rows import put_row
from mtjax.core.selection import SelectionParams, select
from mtjax.core.teachers import Teachers
from mtjax.core.types import Array, PRNGKey, pytree_dataclass, replace, static_field
from mtjax.engine import prng
from mtjax.engine.metrics import COUNTERS, StepFacts

# Columns of an episode's (max_steps, N_UNIFORMS) block of uniforms. The advice rule's first
# uniforms are RIGHT and TEACHER_TIE, the selection rule's first is SELECT_TIE; uniforms a rule
# declares beyond those follow the block (see ``uniform_plan``). Columns 2j and 2j + 1 of step t
# are the two words of threefry block STEP_BLOCKS·t + j of the episode's uniform key.
EXPLORE, RANDOM_ACTION, OWN_TIE, CONSULT, RIGHT, TEACHER_TIE, SELECT_TIE = range(7)
N_UNIFORMS = 7
STEP_BLOCKS = (N_UNIFORMS + 1) // 2
# The version of the numbers a run draws, raised with every change to them: a checkpoint keyed
# with another cannot be continued (1: each uniform one block's words xor-ed; 2: both words of
# each block, 2026-12-17).
RANDOM_STREAM = 2
ADVICE_COLUMNS, SELECTION_COLUMNS = (RIGHT, TEACHER_TIE), (SELECT_TIE,)

# Words of a row of an episode table (see ``episode_table``).
K_UNIFORM, K_GOAL, START, GOAL, GOAL_CELL, EPS, NEAREST = 0, 2, 4, 5, 7, 8, 9
TABLE_WORDS = 10


@pytree_dataclass
class RunParams:
    """Everything that defines one run but its key and its teachers."""

    env: gw.EnvParams  # its goal is replaced each episode by the drift schedule
    agent: AgentParams
    advice: AdviceParams
    selection: SelectionParams
    goals: Array  # (n_goals, 2) int32 drift sequence; episode e has goals[(e // τ) % n_goals]
    drift_interval: Array  # () int32 τ
    n_episodes: int = static_field(1000)


class RunState(NamedTuple):
    q: Array  # (n_states, n_actions) float32 the learner's table
    scores: Scores  # (n_teachers,) running credit of each teacher


class EpisodeMetrics(NamedTuple):
    ret: Array  # () float32 sum of the learner's rewards
    success: Array  # () bool the goal was reached
    length: Array  # () int32 steps taken
    advised: Array  # (n_teachers,) int32 advised steps per teacher
    scores: Array  # (n_teachers,) float32 each teacher's C_i when the episode ended
    counts: Array  # (len(COUNTERS),) int32 the steps each of metrics.COUNTERS counted


class EpisodeNoise(NamedTuple):
    start: Array  # () float32 uniform: the start cell
    uniforms: Array  # (max_steps, N_UNIFORMS) float32
    goal_offset: Array  # (max_steps, 2) float32 standard normal perceived-goal offsets
    extra: Array  # (max_steps, n_extra) float32 the rules' uniforms beyond their columns


class Play(NamedTuple):
    """A run in the middle of a stretch of episodes: the carry of the step loop."""

    q: Array  # (n_states, n_actions) float32 the learner's table
    ledger: Array  # (n_teachers, 4 + len(COUNTERS)) float32 per teacher: C_i, n_i, Σ r², advised
    # steps of the run, then each counter's steps of this stretch
    ep: Array  # () int32 row of the episode table being played; ``stop`` when the stretch is done
    stop: Array  # () int32 rows of the table to play, at most its n (a shorter last chunk plays
    # the first rows of its program's table: one program for every chunk of a run)
    pos: Array  # () int32 state index
    row: Array  # (n_actions,) float32 Q[pos], kept up to date so a step need not look it up
    t: Array  # () int32 steps taken in this episode
    ret: Array  # () float32 return so far
    now: Array  # (TABLE_WORDS,) uint32 the episode table's row of this episode
    u: Array  # (len(plan.offset),) float32 this step's uniforms, those uniform_plan draws (in
    # execute.play_lanes' batch of lanes, lane-last: (len(plan.offset), lanes))
    z: tuple[Array, Array]  # () float32 this step's perceived-goal offset (row, col)
    out: Array  # (n, 3) uint32 return (float bits), success and length of finished episodes
    books: Array  # (n, 2 * n_teachers + len(COUNTERS)) float32 :func:`_snapshot` of the ledger
    # when each ended


def init_state(params: RunParams, n_teachers: int) -> RunState:
    """Zero Q-table and zero teacher scores."""
    q = jnp.zeros((params.env.n_states, gw.N_ACTIONS), jnp.float32)
    return RunState(q=q, scores=init_scores(n_teachers))


def episode_goal(episode: Array, params: RunParams) -> Array:
    """(2,) int32 goal of a 0-based episode under drift every τ episodes."""
    phase = (episode // params.drift_interval) % params.goals.shape[0]
    return params.goals[phase]


def draw_noise(key: PRNGKey, params: RunParams, goal_noise: bool) -> EpisodeNoise:
    """All of an episode's random numbers as blocks: what the step loop draws step by step."""
    k_start, k_uniform, k_goal = _episode_keys(key)
    steps = params.env.max_steps
    offset = jnp.zeros((steps, 2), jnp.float32)
    if goal_noise:
        t = jnp.arange(steps, dtype=jnp.int32)
        words = _goal_words(k_goal, t, params.advice.sigma_per_episode)
        offset = prng.to_normal(jnp.stack(words, axis=-1))
    start = prng.uniform(k_start, jnp.uint32(0))
    uniforms = _block_rows(k_uniform, 0, steps, N_UNIFORMS)
    extra = _block_rows(k_uniform, steps * STEP_BLOCKS, steps, uniform_plan(params, True).n_extra)
    return EpisodeNoise(start, uniforms, offset, extra)


def _block_rows(key: Array, first: int, steps: int, n: int) -> Array:
    """(steps, n) float32: row ``t`` holds the words of blocks ``first + t·⌈n/2⌉ + j``, in order."""
    per_row = (n + 1) // 2
    x0, x1 = prng.block_bits(key, np.uint32(first) + jnp.arange(steps * per_row, dtype=jnp.uint32))
    words = jnp.stack([x0, x1], axis=-1).reshape(steps, 2 * per_row)[:, :n]
    return prng.to_uniform(words)


def _episode_keys(key: PRNGKey) -> tuple[Array, Array, Array]:
    """Raw words of ``jax.random.split(key, 3)``: the start, uniform and goal-noise keys."""
    raw = prng.words(key)
    return tuple(prng.split_one(raw, i) for i in range(3))


def _goal_words(k_goal: Array, t: Array, per_episode: bool) -> tuple[Array, Array]:
    """The bits of step ``t``'s perceived-goal offset (row, col): both words of block ``t`` of
    the goal-noise key, or of block 0 at every step when the offset is drawn once an episode."""
    row = jnp.zeros_like(t) if per_episode else t
    return prng.block_bits(k_goal, row.astype(jnp.uint32))


def episode_table(
    keys: PRNGKey, episodes: Array, params: RunParams, teachers: Teachers | None = None
) -> Array:
    """What each episode of a stretch needs when it starts, drawn in bulk.

    Args:
      keys: (n,) the episodes' keys.
      episodes: (n,) int32 their 0-based indices (set ε and the drift goal).
      params: the run.
      teachers: the advisers (their goals give each episode's nearest teacher), or None.

    Returns:
      (n, TABLE_WORDS) uint32 rows: the uniform and goal-noise keys (two words each), the start
      cell, the goal (row, col) and its cell, ε (float bits), and the teacher selected when the
      goal is seen exactly by a rule of :func:`per_episode_selection` (else 0).
    """

    def row(key, ep):
        k_start, k_uniform, k_goal = _episode_keys(key)
        env = replace(params.env, goal=episode_goal(ep, params))
        start = gw.reset(prng.uniform(k_start, jnp.uint32(0)), env).pos
        eps = jax.lax.bitcast_convert_type(epsilon(ep, params.agent), jnp.uint32)
        nearest = jnp.int32(0)
        if teachers is not None and per_episode_selection(params):
            seen = perceived_goal(env.goal, params.advice.sigma, jnp.zeros(2, jnp.float32))
            scores = init_scores(teachers.goal.shape[0])
            nearest = select(params.selection, scores, seen, teachers.goal, jnp.zeros(0))
        cells = jnp.stack([start, *env.goal, gw.cell_index(env.goal, env.width)])
        words = [k_uniform, k_goal, cells.astype(jnp.uint32), eps[None]]
        return jnp.concatenate([*words, nearest.astype(jnp.uint32)[None]])

    return jax.vmap(row)(keys, episodes)


def per_episode_selection(params: RunParams) -> bool:
    """Whether the rule's choice is fixed within an episode when the goal is seen exactly: it
    reads neither the scores nor uniforms (goal similarity)."""
    rule = params.selection.rule
    return not rule.reads_scores and rule.uniforms == 0


def teacher_lookup(teachers: Teachers | None, rule: Advice):
    """``rule.prepare`` of every teacher row: leaves with leading (n_teachers, n_states) axes."""
    if teachers is None:
        return None
    return jax.vmap(jax.vmap(rule.prepare))(teachers.q)


def play_init(
    state: RunState,
    table: Array,
    params: RunParams,
    teachers: Teachers | None,
    goal_noise: bool,
    stop: Array | None = None,
) -> Play:
    """The loop's carry at the start of the table's first episode; it plays the table's first
    ``stop`` rows (default: all)."""
    n, n_teachers = table.shape[0], state.scores.total.shape[0]
    now, t = table[0], jnp.int32(0)
    u = lane_uniforms(now, t, params, teachers is not None)
    z = _goal_offset_at(now, t, params, goal_noise)
    return Play(
        q=state.q,
        ledger=jnp.pad(ledger_of(state.scores), ((0, 0), (0, len(COUNTERS)))),
        ep=jnp.int32(0),
        stop=jnp.int32(n) if stop is None else jnp.asarray(stop, jnp.int32),
        pos=now[START].astype(jnp.int32),
        row=state.q[now[START].astype(jnp.int32)],
        t=t,
        ret=jnp.float32(0.0),
        now=now,
        u=u,
        z=z,
        out=jnp.zeros((n, 3), jnp.uint32),
        books=jnp.zeros((n, 2 * n_teachers + len(COUNTERS)), jnp.float32),
    )


def _goal_offset_at(now: Array, t: Array, params: RunParams, goal_noise: bool):
    """Step ``t``'s perceived-goal offset (row, col) in the episode of table row ``now``."""
    if not goal_noise:
        return jnp.float32(0), jnp.float32(0)
    words = _goal_words(now[K_GOAL : K_GOAL + 2], t, params.advice.sigma_per_episode)
    return tuple(prng.to_normal(w) for w in words)


def lane_uniforms(now: Array, t: Array, params: RunParams, with_teachers: bool) -> Array:
    """The uniforms :func:`uniform_plan` draws at step ``t`` of the episode of table row ``now``.

    They are drawn one step ahead and carried (as the goal offsets are): computed where they
    are used, XLA fuses the 20-round hash into every consumer and recomputes it for each element
    of each consumer's output, which cost several times the rest of the step.

    ``now`` is (..., TABLE_WORDS) and ``t`` (...): one run, or a batch of lanes with the lane
    axis last in the result, (len(plan.offset), lanes). Drawn that way outside the ``vmap`` of
    the step (``execute.play_lanes``), the hash runs along the lanes, whole vectors of them;
    under the ``vmap`` it ran along one lane's few uniforms, lane after lane. Each block the plan
    reads is hashed once for both of its words (:func:`mtjax.engine.prng.block_bits`).
    """
    plan = uniform_plan(params, with_teachers)
    blocks = sorted(set(zip(plan.stride, plan.offset, strict=True)))
    lanes = (1,) * jnp.ndim(t)
    stride = jnp.asarray([b[0] for b in blocks], jnp.int32).reshape(-1, *lanes)
    offset = jnp.asarray([b[1] for b in blocks], jnp.int32).reshape(-1, *lanes)
    key = now[None, ..., K_UNIFORM : K_UNIFORM + 2]
    pair = prng.block_bits(key, (t * stride + offset).astype(jnp.uint32))
    cols = zip(plan.stride, plan.offset, plan.word, strict=True)
    return prng.to_uniform(jnp.stack([pair[w][blocks.index((s, o))] for s, o, w in cols]))


class UniformPlan(NamedTuple):
    """The uniforms a program draws per step (static): at step ``t`` the ``k``-th is word
    ``word[k]`` of block ``t * stride[k] + offset[k]`` of the episode's uniform key."""

    stride: tuple[int, ...]
    offset: tuple[int, ...]
    word: tuple[int, ...]
    student: tuple[int, int, int | None]  # explore, random action, greedy tie
    consult: int | None  # the availability coin
    advice: tuple[int, ...]  # the advice rule's uniforms
    selection: tuple[int, ...]  # the selection rule's uniforms
    n_extra: int  # uniforms per step beyond the block's columns


def uniform_plan(params: RunParams, with_teachers: bool) -> UniformPlan:
    """Which uniforms a run reads, by position in the step's vector; the others are never drawn.

    The student's, the availability coin's and each rule's first uniforms have fixed columns
    of the (max_steps, N_UNIFORMS) block, so what one rule declares never moves another's
    stream; a rule's uniforms beyond its columns follow the block, two to a block, ``⌈n_extra / 2⌉``
    blocks per step.
    """
    cols: list[tuple[int, int, int]] = []  # (stride, offset, word), in the step's vector's order
    extras: list[int] = []

    def block(col: int) -> int:
        cols.append((STEP_BLOCKS, col // 2, col % 2))
        return len(cols) - 1

    def rule(n: int, reserved: tuple[int, ...]) -> tuple[int, ...]:
        for k in range(n):
            if k < len(reserved):
                block(reserved[k])
            else:
                extras.append(len(cols))
                cols.append((0, 0, 0))  # set below, once n_extra is known
        return tuple(range(len(cols) - n, len(cols)))

    ties = params.agent.random_ties
    student = (block(EXPLORE), block(RANDOM_ACTION), block(OWN_TIE) if ties else None)
    consult, advice, selection = None, (), ()
    if with_teachers:
        consult = block(CONSULT)
        advice = rule(params.advice.rule.uniforms, ADVICE_COLUMNS)
        selection = rule(params.selection.rule.uniforms, SELECTION_COLUMNS)
    first, per_step = params.env.max_steps * STEP_BLOCKS, (len(extras) + 1) // 2
    for j, k in enumerate(extras):
        cols[k] = (per_step, first + j // 2, j % 2)
    stride, offset, word = zip(*cols, strict=True)
    return UniformPlan(stride, offset, word, student, consult, advice, selection, len(extras))


def _taken(c: Play, positions: tuple[int, ...]) -> Array:
    """(len(positions),) float32 this step's uniforms at ``positions`` of the plan."""
    if not positions:
        return jnp.zeros((0,), jnp.float32)
    return jnp.stack([c.u[k] for k in positions])


def playing(c: Play) -> Array:
    """() bool whether the stretch still has an episode to finish."""
    return c.ep < c.stop


def play_result(c: Play, start: Play) -> tuple[RunState, EpisodeMetrics]:
    """The state and the (n, ...) metrics once every episode of the stretch begun at ``start``
    has ended (rows from ``stop`` on are zeros)."""
    as_float = lambda x: jax.lax.bitcast_convert_type(x, jnp.float32)  # noqa: E731
    books, first, k = c.books, _snapshot(start.ledger), c.ledger.shape[0]
    metrics = EpisodeMetrics(
        ret=as_float(c.out[:, 0]),
        success=c.out[:, 1].astype(jnp.bool_),
        length=c.out[:, 2].astype(jnp.int32),
        advised=jnp.diff(books[:, k : 2 * k], axis=0, prepend=first[None, k : 2 * k]).astype(
            jnp.int32
        ),
        scores=books[:, :k],
        counts=jnp.diff(books[:, 2 * k :], axis=0, prepend=first[None, 2 * k :]).astype(jnp.int32),
    )
    return RunState(q=c.q, scores=scores_of(c.ledger)), metrics


class Decision(NamedTuple):
    """What the learner does at a step: the first phase of :func:`play_step`."""

    q_s: Array  # (n_actions,) float32 the learner's row of the state it acts from
    action: Array  # () int32
    teacher: Array  # () int32 the selected teacher (-1 without teachers)
    consulted: Array  # () bool whether the selected teacher advised
    offered: Array  # () bool advice was offered or asked for while the budget lasted
    wrong: Array  # () bool whether the advice was the rule's deliberately wrong action


class Transition(NamedTuple):
    """What the grid answers: the second phase of :func:`play_step`."""

    pos: Array  # () int32 the state reached
    t: Array  # () int32 steps taken in the episode
    reward: Array  # () float32 the learner's reward
    terminated: Array  # () bool the goal was reached
    truncated: Array  # () bool the step limit ended the episode
    r_teacher: Array  # () float32 the reward under the selected teacher's profile


def _env(c: Play, params: RunParams) -> gw.EnvParams:
    return replace(params.env, goal=c.now[GOAL : GOAL + 2].astype(jnp.int32))


def choose_teacher(c: Play, params: RunParams, teachers) -> Array:
    """() int32 the teacher selected at this step (-1 without teachers)."""
    if teachers is None:
        return jnp.int32(-1)
    goal_seen = perceived_goal(_env(c, params).goal, params.advice.sigma, jnp.stack(c.z))
    u = _taken(c, uniform_plan(params, True).selection)
    return select(params.selection, scores_of(c.ledger), goal_seen, teachers.goal, u)


def decide(c: Play, teacher: Array, params: RunParams, teachers, lookup) -> Decision:
    """The learner's action: its own ε-greedy choice, or the selected teacher's advice."""
    agent, plan = params.agent, uniform_plan(params, teachers is not None)
    eps = jax.lax.bitcast_convert_type(c.now[EPS], jnp.float32)
    q_s = c.row
    explore, random_action, tie = plan.student
    u_tie = c.u[tie] if tie is not None else jnp.float32(0)
    own = epsilon_greedy(q_s, eps, c.u[explore], c.u[random_action], u_tie, agent.random_ties)
    if teachers is None:
        no = jnp.bool_(False)
        return Decision(q_s, own, teacher, no, no, no)
    at = teacher * params.env.n_states + c.pos
    summary = jax.tree.map(lambda x: x.reshape(-1, *x.shape[2:])[at], lookup)
    rule = params.advice.rule
    inputs = AdviceInputs(summary, q_s, own)
    advice = rule.advise(params.advice, inputs, _taken(c, plan.advice), agent.random_ties)
    funded = spent(c.ledger) < params.advice.budget if params.advice.budgeted else True
    consulted = advice.offered & (c.u[plan.consult] < params.advice.rho) & funded
    asked = (advice.offered if advice.asked is None else advice.asked) & funded
    action = jnp.where(consulted, advice.action, own)
    return Decision(q_s, action, teacher, consulted, asked, advice.wrong)


def transition(c: Play, d: Decision, params: RunParams, teachers, one: Array) -> Transition:
    """The grid's step from the learner's state under its decision (outputs :func:`fence`d)."""
    nxt, reward, terminated, truncated = gw.step(gw.EnvState(c.pos, c.t), d.action, _env(c, params))
    flags = terminated.astype(jnp.int32) + 2 * truncated.astype(jnp.int32)
    packed = fence(nxt.pos * 4 + flags, one)  # one fence for the state and how the step ended
    pos, terminated, truncated = packed >> 2, (packed & 1) == 1, (packed & 2) == 2
    r_teacher = jnp.float32(0.0)
    if teachers is not None:
        profile = jax.tree.map(lambda leaf: pick(leaf, d.teacher), teachers.reward)
        r_teacher = gw.transition_reward(terminated, truncated, profile)
    reward = gw.transition_reward(terminated, truncated, _env(c, params).reward)
    return Transition(pos, nxt.t, reward, terminated, truncated, r_teacher)


def advance(
    c: Play,
    d: Decision,
    e: Transition,
    table: Array,
    params: RunParams,
    teachers,
    goal_noise,
    draw_uniforms: bool = True,
) -> Play:
    """Learns from the transition, records a finished episode and starts the next one.

    With ``draw_uniforms`` False the carry's uniforms are left as they are, for the caller to
    draw (:func:`lane_uniforms`)."""
    n = table.shape[0]
    active = playing(c)
    agent = params.agent
    no_bootstrap = e.terminated | (e.truncated & ~agent.bootstrap_timeout)
    ended = e.terminated | e.truncated
    restart = active & ended
    following = jnp.minimum(c.ep + 1, n - 1)  # the table's row of the next episode
    start = table[following, START].astype(jnp.int32)
    pos = jnp.where(restart, start, jnp.where(active, e.pos, c.pos))
    # One lookup serves the bootstrap (Q[s'] when the episode goes on) and the next step's row
    # (Q[s'], or Q[start] of the next episode); only a bootstrapped time-out needs a second.
    row = c.q[pos]
    boot = c.q[e.pos] if agent.bootstrap_timeout else row
    value = q_update_value(d.action, d.q_s, e.reward, boot, no_bootstrap, agent, active)
    q = put_row(c.q, (c.pos, d.action), value)
    stay = pos == c.pos
    row = jnp.where(stay & (jnp.arange(row.shape[0]) == d.action), value, row)
    ledger = c.ledger
    if teachers is not None:
        inputs = CreditInputs(e.r_teacher, e.reward, d.consulted)
        amount, booked = params.selection.credit.amount(inputs)
        facts = StepFacts(advised=d.consulted, offered=d.offered, wrong=d.wrong)
        tallies = (d.consulted, *(counter.count(facts) for counter in COUNTERS))
        ledger = book(
            ledger, d.teacher, amount, active & booked, tuple(active & f for f in tallies)
        )
    ret = c.ret + e.reward
    success = e.pos == c.now[GOAL_CELL].astype(jnp.int32)
    slot = jnp.where(active & ended, c.ep, n)  # out of range: dropped
    out = put_row(c.out, (slot,), _episode_record(ret, success, e.t))
    books = put_row(c.books, (slot,), ledger, of=_snapshot) if teachers is not None else c.books
    keep = lambda new, old: jnp.where(active, new, old)  # noqa: E731
    zero = lambda x: jnp.where(restart, jnp.zeros_like(x), x)  # noqa: E731
    # the next episode's row replaces this one's only where an episode ends: copied there alone
    now = put_row(c.now[None], (jnp.where(restart, 0, 1),), (table, following), of=_row_of)[0]
    t = zero(keep(e.t, c.t))
    u = lane_uniforms(now, t, params, teachers is not None) if draw_uniforms else c.u
    z = _goal_offset_at(now, t, params, goal_noise)
    return Play(
        q=q,
        ledger=ledger,
        ep=c.ep + restart.astype(jnp.int32),
        stop=c.stop,
        pos=pos,
        row=row,
        t=t,
        ret=zero(keep(ret, c.ret)),
        now=now,
        u=u,
        z=z,
        out=out,
        books=books,
    )


def play_step(
    c: Play,
    table: Array,
    params: RunParams,
    teachers: Teachers | None,
    lookup: Array | None,
    goal_noise: bool,
    draw_uniforms: bool = True,
) -> Play:
    """One step of the run; the step after an episode's last one starts the next episode.

    The step is four phases, :func:`choose_teacher`, :func:`decide`, :func:`transition` and
    :func:`advance`; what a phase hands on passes :func:`fence`.

    Args:
      c: the carry.
      table: (n, TABLE_WORDS) the stretch's :func:`episode_table`.
      params: the run.
      teachers: the advisers, or None for Q-learning alone.
      lookup: :func:`teacher_lookup` of ``teachers``.
      goal_noise: static; False skips drawing the perceived-goal offsets, exact where σ = 0.
      draw_uniforms: static; False leaves the next step's uniforms to the caller
        (:func:`lane_uniforms` across a batch of lanes).

    Returns:
      The carry after the step; unchanged once the stretch is done.
    """
    one = jnp.minimum(c.t, 0) + 1  # 1, but not a constant XLA can see through (t >= 0)
    if teachers is not None and per_episode_selection(params) and not goal_noise:
        teacher = c.now[NEAREST].astype(jnp.int32)  # the goal is seen exactly: the table's
    else:
        teacher = fence(choose_teacher(c, params, teachers), one)
    d = decide(c, teacher, params, teachers, lookup)
    d = d._replace(action=fence(d.action, one))
    e = transition(c, d, params, teachers, one)
    return advance(c, d, e, table, params, teachers, goal_noise, draw_uniforms)


def fence(x: Array, one: Array) -> Array:
    """``x`` unchanged (an int32 of magnitude below 2**24, divided as float32 by a runtime 1),
    computed once for all its consumers.

    XLA on CPU fuses an elementwise chain into every consumer and recomputes it there, for each
    element of each consumer's output; a step's decision feeds some twenty consumers, several of
    them per-teacher rows, so the step cost several times its arithmetic. XLA does not duplicate
    a division by a value it cannot see (``optimization_barrier`` does not survive to fusion on
    CPU), so the chain up to here is computed once and its result is materialised. The values
    fenced are small (a teacher, an action, a cell times 4), so float32 holds them exactly;
    a float division is one instruction where x86 has no vector integer division (bias study,
    one device: 16.7-17.2 -> 17.7-18.6 M steps/s against ``lax.div`` on int32).
    """
    return (x.astype(jnp.float32) / one.astype(jnp.float32)).astype(x.dtype)


def _row_of(table_and_row: tuple[Array, Array]) -> Array:
    """Row ``row`` of ``table``: what :func:`advance` copies into the carry when an episode
    ends (through ``put_row``, so that only the lanes whose episode ended copy it: gathering
    every lane's next row at every step was ~6% of the step loop's samples)."""
    table, row = table_and_row
    return jax.lax.dynamic_index_in_dim(table, row, keepdims=False, allow_negative_indices=False)


def _snapshot(ledger: Array) -> Array:
    """(2 * n_teachers + len(COUNTERS),) what an episode's metrics need of the ledger when it
    ends: each teacher's C_i and advised steps so far, and each counter summed over teachers.

    Recording these 12 words rather than the whole 5 x 6 ledger made a step ~4% cheaper."""
    return jnp.concatenate([ledger[:, 0], ledger[:, 3], ledger[:, 4:].sum(axis=0)])


def _episode_record(ret: Array, success: Array, length: Array) -> Array:
    """(3,) uint32 an episode's return (float bits), success and length."""
    bits = jax.lax.bitcast_convert_type(ret, jnp.uint32)
    return jnp.stack([bits, success.astype(jnp.uint32), length.astype(jnp.uint32)])


def goal_noise_needed(params: RunParams, teachers: Teachers | None) -> bool:
    """Whether a run draws perceived-goal offsets: a rule that reads the goal, with teachers."""
    return teachers is not None and params.selection.rule.reads_goal


def play(
    state: RunState,
    table: Array,
    params: RunParams,
    teachers: Teachers | None,
    goal_noise: bool | None = None,
) -> tuple[RunState, EpisodeMetrics]:
    """Plays every episode of ``table`` from ``state``: one run's step loop.

    Args:
      state: the learner's table and the teachers' scores before the first episode.
      table: (n, TABLE_WORDS) :func:`episode_table` of the episodes to play.
      params: the run.
      teachers: the advisers, or None.
      goal_noise: static; default :func:`goal_noise_needed`.

    Returns:
      The state after the last episode and (n, ...) metrics.
    """
    goal_noise = goal_noise_needed(params, teachers) if goal_noise is None else goal_noise
    lookup = teacher_lookup(teachers, params.advice.rule)
    step = lambda c: play_step(c, table, params, teachers, lookup, goal_noise)  # noqa: E731
    start = play_init(state, table, params, teachers, goal_noise)
    return play_result(jax.lax.while_loop(playing, step, start), start)


def episode(
    key: PRNGKey, state: RunState, ep: Array, params: RunParams, teachers: Teachers | None
) -> tuple[RunState, EpisodeMetrics]:
    """Plays and learns from one episode.

    Args:
      key: this episode's key.
      state: the learner's table and the teachers' scores before the episode.
      ep: () int32 0-based episode index (sets ε and the drift goal).
      params: the run.
      teachers: the advisers, or None for Q-learning alone.

    Returns:
      The state after the episode and its metrics.
    """
    table = episode_table(key[None], jnp.asarray(ep, jnp.int32)[None], params, teachers)
    state, metrics = play(state, table, params, teachers)
    return state, jax.tree.map(lambda x: x[0], metrics)


def run_episodes(
    key: PRNGKey,
    state: RunState,
    first: Array,
    params: RunParams,
    teachers: Teachers | None,
    n: int,
) -> tuple[RunState, EpisodeMetrics]:
    """Advances a run by ``n`` (static) episodes starting at episode index ``first``.

    Returns:
      The state after them and their metrics, each with a leading (n,) axis.
    """
    return play(state, stretch_table(key, first, params, n, teachers), params, teachers)


def stretch_table(
    key: PRNGKey, first: Array, params: RunParams, n: int, teachers: Teachers | None = None
) -> Array:
    """:func:`episode_table` of episodes ``first .. first + n - 1`` of the run keyed ``key``."""
    episodes = first + jnp.arange(n, dtype=jnp.int32)
    keys = jax.vmap(lambda ep: jax.random.fold_in(key, ep))(episodes)
    return episode_table(keys, episodes, params, teachers)


def run(
    key: PRNGKey, params: RunParams, teachers: Teachers | None
) -> tuple[RunState, EpisodeMetrics]:
    """A whole run of ``params.n_episodes`` episodes from a zero Q-table.

    Args:
      key: the run's key (see ``mtjax.engine.grid.run_key``).
      params: the run.
      teachers: the advisers, or None for Q-learning alone.

    Returns:
      The final state and per-episode metrics with a leading (n_episodes,) axis.
    """
    n_teachers = 0 if teachers is None else teachers.q.shape[0]
    state = init_state(params, n_teachers)
    return run_episodes(key, state, jnp.int32(0), params, teachers, params.n_episodes)
