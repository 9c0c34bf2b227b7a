"""The rat: hippocampus, ventral and dorsal striatum wired into one agent, and its episode loop.

Ten presets share one :class:`~hcvstr.params.AgentParams` (the paper's "same parameter settings"):

======================  ===========  =====================  =========  ========================
preset                  TD rule      action selection       certainty  Dyna replay
======================  ===========  =====================  =========  ========================
``sarsa``               SARSA        ε-greedy on Q(s_t, ·)  recorded   none
``q-learning``          Q-learning   ε-greedy on Q(s_t, ·)  recorded   none
``dyna-q``              Q-learning   ε-greedy on Q(s_t, ·)  recorded   ``n_plan`` per step
``dyna-q-plus``         Q-learning   ε-greedy on Q(s_t, ·)  recorded   ``n_plan`` per step, with
                                                                       Dyna-Q+'s bonus κ·√τ
``vte-dyna-q``          model-based  sweep, stop when       gates the  ``n_plan`` × steps after
                                     certain, else ε-greedy sweep      each episode
``vte-dyna-q-printed``  model-based  as ``vte-dyna-q``      gates the  as ``vte-dyna-q``
                                                            sweep
``vte-no-certainty``    model-based  sweep to Max_depth,    recorded   as ``vte-dyna-q``
                                     then ε-greedy
``no-sweep``            model-based  ε-greedy on Q(s_t, ·)  recorded   as ``vte-dyna-q``
``gated-no-sweep``      model-based  on Q(s_t, ·): as       gates the  as ``vte-dyna-q``
                                     ``certain_choice``     choice
                                     once certain, else
                                     ε-greedy
``gated-dyna-q``        Q-learning   as ``gated-no-sweep``  gates the  as ``dyna-q``
                                                            choice
======================  ===========  =====================  =========  ========================

A preset may carry its own defaults for parameters it reads (:attr:`Preset.defaults`, applied
where the user gave no value: :func:`~hcvstr.params.effective_params`): ``dyna-q``,
``dyna-q-plus`` and ``gated-dyna-q`` are Sutton & Barto's (2018, §8.2–8.3) by default (a
last-outcome model, one-step sampled replay at α, no volatility: :data:`TEXTBOOK_DYNA`), and
``vte-dyna-q-printed`` is ``vte-dyna-q`` with every parameter at its literal reading
(:meth:`~hcvstr.params.AgentParams.paper_literal`).

The two gated presets are ablations: the ventral-striatal gate without a sweep. Their certainty
is that of their own Q(s_t, ·) (depth 0), their threshold ``sweep_cert_thr``, and once certain
they choose as ``certain_choice`` says, exactly as a sweeping rat does after a certain sweep (at
``certain_choice = "epsilon-greedy"`` a certain choice is the uncertain one, and each equals its
ungated preset). ``vte-no-certainty`` is the converse, the sweep without the gate.

**Lesions are one mechanism** (:meth:`Rat._wire`): a lesion silences an area's output at the
single point where the areas are combined into the compiled loop's inputs.

- ``hippocampus = f``: a random fraction f of the place cells is silenced; the model never encodes
  a transition from or into a silenced cell, so sweeps and replays through those states are lost,
  and the value update there falls back to the model-free sample backup. f = 1 leaves no model:
  no sweep beyond depth 1 and no replay.
- ``ventral_striatum``: no certainty signal (NaN): sweeps always run to ``max_depth``; with
  ``vstr_lesion = "evaluation"`` (default) the sweep's predictions are not evaluated either and
  the rat chooses ε-greedy on its habit values Q(s_t, ·); with ``"stop-rule"`` (the earlier
  reading) it chooses ε-greedy on the branch sums, i.e. it is ``vte-no-certainty``.
- ``dorsal_striatum``: no habit values: Q is never learned or replayed, and decisions (and sweeps)
  are scored on the rewards the hippocampal model predicts, r̂(s, a), as in Stoianov et al. 2018.

A lesion may also begin later (``Rat(..., lesion_active=False)``, then :meth:`Rat.activate_lesion`:
a post-training lesion). Until then the rat is intact; from then on the areas are silenced as
above, and what they held is lost with them: the hippocampal model forgets every transition
from or into a silenced place cell (:meth:`~hcvstr.hippocampus.Hippocampus.silence`), a
ventral-striatum lesion removes the certainty signal, a dorsal-striatum lesion the habit values
(decisions read r̂ from then on). What the rat learned elsewhere stays: an intact dorsal
striatum keeps its Q values, an intact hippocampus its model.
"""

from __future__ import annotations

# basic
import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import NamedTuple

# framework
import numpy as np
from numba import njit

# hcvstr
from ._pipeline import Propagating
from .dorsal_striatum import (
    RULE_EXPECTED,
    RULE_Q,
    RULE_SARSA,
    choose,
    complete_sarsa,
    epsilon_at,
    initial_values,
    learn,
    learn_model_based,
    uses_model_backup,
)
from .hippocampus import (
    SUCCESSOR_MOST_PROBABLE,
    SUCCESSOR_SAMPLE,
    Hippocampus,
    encode,
    forget,
    predict,
    prioritise,
    replay,
    replay_full,
    replay_plus,
    replay_prioritised,
    store_untried,
    sweep,
    sweep_scratch,
    volatility_update,
)
from .params import (
    AgentParams,
    ConfigError,
    RewardParams,
    Settings,
    UnreadParameterWarning,
    did_you_mean,
    effective_params,
    from_mapping,
)
from .readers import unread, unread_message
from .ventral_striatum import (
    CERT_ENTROPY,
    CERT_MARGIN,
    certain_rule,
    certainty,
    commits,
    deliberates,
    effective_beta,
    outcome_update,
    scale_update,
)
from .worlds import (
    ACTION_SLOT,
    DX,
    DY,
    STAY_SLOT,
    GridWorld,
    Maze,
    choosable_now,
    resolve_move,
    step_reward,
    world_step,
)

__all__ = ["Preset", "PRESETS", "Lesion", "Episode", "History", "Rat", "Values", "Settings",
           "Recorder", "run_episode", "run_block", "run_episode_habit", "run_block_habit",
           "specialises"]


@dataclass(frozen=True)
class Preset:
    """Which mechanisms an algorithm uses, and its own defaults for parameters it reads.

    ``defaults`` maps :class:`AgentParams` field names to the values this preset runs with
    when the user did not give that field; the one rule (:func:`~hcvstr.params.effective_params`):
    the user's value, else the preset's default, else the ``AgentParams`` default. Only
    parameters the preset reads may have one (``tests/test_presets.py``).
    """

    name: str
    rule: int
    sweeps: bool
    certainty_gates: bool
    plans: bool
    cadence: str
    description: str
    exploration_bonus: bool = False   #: Dyna-Q+ planning (``kappa``, untried actions planned)
    #: the preset's own defaults (read-only mapping; not part of the hash)
    defaults: Mapping[str, object] = field(default_factory=dict, hash=False)

    def __post_init__(self):
        checked = from_mapping(AgentParams, self.defaults, source=f"preset {self.name}",
                               prefix="defaults.")
        object.__setattr__(self, "defaults", MappingProxyType(
            {k: getattr(checked, k) for k in self.defaults}))

    def params(self, given: AgentParams | Mapping | None = None, *,
               source: str = "parameters") -> AgentParams:
        """The parameters this preset runs with, given the user's (``effective_params``)."""
        return effective_params(given, self.defaults, source=source)


#: Sutton & Barto's (2018, §8.2) tabular Dyna-Q: the model keeps the last outcome of each
#: (s, a); each planning step is one Q-learning update at α of one previously observed pair
#: re-lived through the model; the model holds no volatility of terminal rewards.
TEXTBOOK_DYNA = MappingProxyType({"model_memory": 1, "replay_backup": "sample",
                                  "replay_alpha": None, "volatility_tau": 0.0})


PRESETS: dict[str, Preset] = {p.name: p for p in (
    Preset("sarsa", RULE_SARSA, False, False, False, "per-step",
           "SARSA with the decaying ε-greedy (model-free baseline)"),
    Preset("q-learning", RULE_Q, False, False, False, "per-step",
           "Q-learning with the decaying ε-greedy"),
    Preset("dyna-q", RULE_Q, False, False, True, "per-step",
           "textbook Dyna-Q (Sutton & Barto 2018, §8.2): Q-learning plus n_plan one-step "
           "Q-learning replays at α of observed pairs through a last-outcome model after "
           "every step", defaults=TEXTBOOK_DYNA),
    Preset("dyna-q-plus", RULE_Q, False, False, True, "per-step",
           "Dyna-Q+ (Sutton 1990; Sutton & Barto 2018, §8.3): textbook Dyna-Q whose replays add "
           "the exploration bonus kappa·√τ and plan untried actions too",
           exploration_bonus=True, defaults=TEXTBOOK_DYNA),
    Preset("vte-dyna-q", RULE_EXPECTED, True, True, True, "per-episode",
           "Huang et al. 2024: forward sweeps gated by ventral-striatal certainty, improved "
           "ε-greedy, model-based backup, replay after each episode"),
    Preset("vte-dyna-q-printed", RULE_EXPECTED, True, True, True, "per-episode",
           "Huang et al. 2024 as printed: vte-dyna-q with every parameter that has a literal "
           "reading at it (AgentParams.paper_literal())",
           defaults=AgentParams.literal_values()),
    Preset("vte-no-certainty", RULE_EXPECTED, True, False, True, "per-episode",
           "the paper's model without certainty assessment: sweep to max_depth, then ε-greedy"),
    Preset("no-sweep", RULE_EXPECTED, False, False, True, "per-episode",
           "the paper's model with sweep depth 0: ε-greedy on Q(s_t, ·)"),
    Preset("gated-no-sweep", RULE_EXPECTED, False, True, True, "per-episode",
           "no-sweep gated on its own certainty of Q(s_t, ·): once certain it chooses as "
           "certain_choice says (the ventral-striatal gate without a sweep)"),
    Preset("gated-dyna-q", RULE_Q, False, True, True, "per-step",
           "dyna-q gated on its own certainty of Q(s_t, ·): once certain it chooses as "
           "certain_choice says (the ventral-striatal gate without a sweep)",
           defaults=TEXTBOOK_DYNA),
)}


@dataclass(frozen=True)
class Lesion:
    """Which brain areas are silenced.

    Parameters
    ----------
    hippocampus : float, default=0.0
        Fraction f in [0, 1] of place cells silenced (drawn from the rat's generator).
    ventral_striatum : bool, default=False
        Remove the certainty signal.
    dorsal_striatum : bool, default=False
        Remove the habit Q values.
    """

    hippocampus: float = 0.0
    ventral_striatum: bool = False
    dorsal_striatum: bool = False

    @classmethod
    def from_mapping(cls, m: Mapping | None, *, source: str = "lesion") -> Lesion:
        """Build from ``{"hippocampus": 1.0}`` and the like, with clear errors."""
        if m is None:
            return cls()
        if isinstance(m, Lesion):
            return m
        example = "lesion = { hippocampus = 1.0 }"
        if not isinstance(m, Mapping):
            raise ConfigError(f"{source}: expected a table of areas, got {m!r} (e.g. {example})")
        names = ("hippocampus", "ventral_striatum", "dorsal_striatum")
        kw = {}
        for key, v in m.items():
            if key not in names:
                raise ConfigError(f"{source}.{key}: unknown area{did_you_mean(key, names)}; "
                                  f"lesionable: {', '.join(names)} (e.g. {example})")
            if key == "hippocampus":
                ok = (not isinstance(v, bool) and isinstance(v, (int, float))
                      and 0.0 <= float(v) <= 1.0)
                if not ok:
                    raise ConfigError(f"{source}.hippocampus: expected the fraction of place "
                                      f"cells silenced, a number in [0, 1], got {v!r} "
                                      f"(e.g. {example})")
                kw[key] = float(v)
            else:
                if not (isinstance(v, bool) or v in (0, 1)):
                    raise ConfigError(f"{source}.{key}: expected true or false, got {v!r} "
                                      f"(e.g. lesion = {{ {key} = true }})")
                kw[key] = bool(v)
        return cls(**kw)


# ----------------------------------------------------------------------------------------------
# The compiled episode loop
# ----------------------------------------------------------------------------------------------

# Indices into the summary vector the loop returns.
S_STEPS, S_REACHED, S_RETURN, S_COLLISIONS, S_PATH, S_DEPTH_SUM, S_CERT_SUM, S_N_CERT, \
    S_N_EVENTS, S_FIRST_PLACE, S_END_CELL, S_N_DELIB = range(12)
N_SUMMARY = 12
_SQRT2 = np.sqrt(2.0)


class Values(NamedTuple):
    """The decision values: the dorsal striatum's Q, and V, what decisions are scored on.

    ``V`` is ``Q`` itself, or (dorsal striatum lesioned) the hippocampal model's r̂. ``scale``
    is the ventral striatum's running scales of the values (ū, ρ̄), by which it normalises β
    (:func:`~hcvstr.ventral_striatum.effective_beta`); ``outcome`` its outcome memory, read by
    the outcome-confirmed ``certain_choice`` readings
    (:func:`~hcvstr.ventral_striatum.outcome_update`).
    """

    Q: np.ndarray      #: (n_states, 8) habit values, learned and replayed
    V: np.ndarray      #: (n_states, 8) values the decisions and sweeps read
    scale: np.ndarray  #: (2,) ū (running mean |δ|) and ρ̄ (running mean |r|)
    outcome: np.ndarray  #: (3,) m̄_T, trials ended in a place, whether the last trial paid


class Recorder(NamedTuple):
    """Buffers the loop writes: the per-step record and the choice-point events."""

    state: np.ndarray         #: (max_steps,) int64
    action: np.ndarray        #: (max_steps,) int64
    reward: np.ndarray        #: (max_steps,) float64
    depth: np.ndarray         #: (max_steps,) int64
    certainty_first: np.ndarray
    certainty: np.ndarray
    collided: np.ndarray      #: (max_steps,) bool
    branch_states: np.ndarray  #: (max_steps, 8, max_depth) int64
    ev_step: np.ndarray       #: (capacity,) int64; the event buffers
    ev_cell: np.ndarray
    ev_depth: np.ndarray
    ev_certainty_first: np.ndarray
    ev_certainty: np.ndarray
    ev_action: np.ndarray
    ev_vte: np.ndarray


@njit(cache=True, inline="always")
def _plan(n, Q, succ, counts, total, best_slot, multi, reward_m, done_m, pred_next, pred_reward,
          exp_pair, n_exp, last_seen, vol, pq_pair, pq_key, pq_raw, pq_pos, pq_n, near, bfs, ref,
          st, dyna_plus, rng):
    """Dyna's ``n`` planning updates of Q from the hippocampal model: the one replay dispatch.

    Dyna-Q+ (``dyna_plus``: ``st.dyna_plus``, or a variant's constant) replays with its bonus
    (:func:`~hcvstr.hippocampus.replay_plus`, sample or full backups), otherwise full backups
    (``st.full_backup``, :func:`~hcvstr.hippocampus.replay_full`) or sample backups
    (:func:`~hcvstr.hippocampus.replay`), each at ``st.replay_alpha`` (the real updates read
    ``st.alpha``). With ``st.prioritised`` (``replay_order = "prioritised"``; never with
    Dyna-Q+) the ``n`` backups are a ceiling of prioritised sweeping
    (:func:`~hcvstr.hippocampus.replay_prioritised`) over the model's queue (``pq_*``), its
    nearness measured from state ``ref``.
    """
    if dyna_plus:
        replay_plus(n, Q, succ, counts, total, best_slot, multi, reward_m, done_m, exp_pair, n_exp,
                    last_seen, vol, st.vol_tau, st.replay_alpha, st.gamma, st.kappa,
                    st.full_backup, rng)
    elif st.prioritised:
        replay_prioritised(n, Q, succ, counts, total, best_slot, multi, reward_m, done_m,
                           pred_next, pred_reward, exp_pair, n_exp, last_seen, vol, st.vol_tau,
                           st.replay_alpha, st.gamma, st.full_backup, st.priority_thr,
                           st.nearness, ref, pq_pair, pq_key, pq_raw, pq_pos, pq_n, near, bfs,
                           rng)
    elif st.full_backup:
        replay_full(n, Q, succ, counts, total, best_slot, multi, reward_m, done_m, pred_next,
                    pred_reward, exp_pair, n_exp, last_seen, vol, st.vol_tau, st.replay_alpha,
                    st.gamma, rng)
    else:
        replay(n, Q, succ, counts, total, best_slot, multi, reward_m, done_m, pred_next,
               pred_reward, exp_pair, n_exp, last_seen, vol, st.vol_tau, st.replay_alpha,
               st.gamma, rng)


def _episode_loop(general: bool):
    """Compile-ready variants of the one episode loop: ``(run_episode, run_block)``.

    There is one source of the loop, this function's body; each call makes a variant of it.
    ``general`` is a constant of the variant (a closure variable, which numba treats as a
    compile-time constant): the loop reads its three structural switches as ::

        sweeping = st.sweeping if general else False
        learn_q = st.learn_q if general else True
        dyna_plus = st.dyna_plus if general else False

    so in the variant with ``general`` False (the *habit* variant, :func:`run_episode_habit`)
    they are constants, and numba's dead-branch pruning removes, before typing, every branch on
    them: the forward sweep and its buffers, the record of its branches, the paths of a
    dorsal-striatum lesion, Dyna-Q+'s calls. What is left is the loop of the wirings without a
    sweep, with habit values and without Dyna-Q+ (``sarsa``, ``q-learning``, ``dyna-q``,
    ``no-sweep``, ``gated-no-sweep``, ``gated-dyna-q``, and the sweeping presets at
    ``max_depth = 0``), the same operations in the
    same order, so a run is bit-identical through either variant. The general variant reads the
    switches at run time and serves every wiring. Everything else (the certainty, encoding,
    volatility, the cadence of replay) is a run-time switch in both.

    Each variant is compiled (and cached on disk) only when first called; its functions get
    names of their own (``run_episode_habit``, ``run_block_habit``), so that numba's cache,
    profiles and tracebacks tell them apart. The block calls its variant's episode by its
    module-level name: a compiled function held in a closure variable would enter numba's
    cache key with an identity new in every process, so the cache would never be reused.
    ``docs/architecture.md`` ("One episode loop") gives the design and what the habit variant
    buys (``benchmarks/bench_agents.py``).
    """
    suffix = "" if general else "_habit"

    def episode(maze, movers, rewards, phi, terminal_r, start_cell, context, goal_cell, values,
                model, st, encodes, epsilon, rng, record, rec, ev0, out):
        """Run one episode of one rat (Algorithm 2), mutating the rat's and the world's state.

        The loop per step: Algorithm 1 chooses the action (and SARSA's previous update, which
        waits for it, is applied: :func:`~hcvstr.dorsal_striatum.complete_sarsa`); the decision
        is recorded; the world steps (:func:`~hcvstr.worlds.world_step`: the obstacles move, the
        robot's move is resolved and rewarded); the hippocampus encodes the transition
        (:func:`~hcvstr.hippocampus.encode`, unless a silenced cell is involved); the dorsal
        striatum learns (:func:`~hcvstr.dorsal_striatum.learn`); Dyna replays if per-step
        (:func:`_plan`). After the episode, ``n_plan`` × its steps replays follow if
        per-episode (or only if the goal was reached, ``plan_after_goal``).

        Algorithm 1: the choosable actions now (world), the forward sweep (hippocampus,
        :func:`~hcvstr.hippocampus.sweep`), its certainty (ventral striatum) and the decision
        rule (dorsal striatum, :func:`~hcvstr.dorsal_striatum.choose`). Without a sweep the
        action is ε-greedy on V(s_t, ·) and the certainty is that of V(s_t, ·). Without the
        sweep's evaluation (``st.read_sweep`` False: a ventral-striatum lesion under
        ``vstr_lesion = "evaluation"``) the sweep runs, unread, and the action is ε-greedy on
        V(s_t, ·); with ``st.certain_greedy`` False a certain sweep is followed ε-greedily too
        (``certain_choice = "epsilon-greedy"``). A gated preset without sweeps (``st.gate_q``)
        applies the same rule to the certainty of V(s_t, ·). What a certain rat does is
        :func:`~hcvstr.ventral_striatum.certain_rule`; its outcome-confirmed readings
        (``st.certain_paid``) read whether the last trial paid, and the episode's end updates
        the ventral striatum's outcome memory (:func:`~hcvstr.ventral_striatum.outcome_update`).

        The later mechanisms are each gated on a :class:`~hcvstr.params.Settings` flag, so that
        a preset or reading that does not use one does no work for it: the softmax's β is
        divided by the running TD-error scale when ``st.beta_td``
        (:func:`~hcvstr.ventral_striatum.effective_beta`; the scales follow every real update,
        :func:`~hcvstr.ventral_striatum.scale_update`); with ``st.volatile`` the model's clock
        and mean terminal reward are tracked (:func:`~hcvstr.hippocampus.volatility_update`)
        and terminal beliefs regress toward it; ``st.full_backup`` replays full model backups
        at ``st.replay_alpha``. Dyna-Q+ (``st.dyna_plus``) keeps the untried actions of visited
        states in the experience store (:func:`~hcvstr.hippocampus.store_untried`) and replays
        with its bonus; its clock is the volatility clock.

        Parameters
        ----------
        maze : Maze
        movers : Movers
        rewards : Rewards
        phi, terminal_r : ndarray, shape (n_cells,)
            This episode's goal tables (:meth:`~hcvstr.worlds.GridWorld.goal_arrays`).
        start_cell, context, goal_cell : int
        values : Values
        model : Model
        st : Settings
        encodes : bool
            Whether the hippocampal model encodes the transitions (:attr:`Rat.encodes`: only
            when something reads the model; SARSA and Q-learning never do).
        epsilon : float
            This episode's exploration probability.
        rng : numpy.random.Generator
        record : bool
            Write every step to ``rec``'s per-step buffers.
        rec : Recorder
            Decisions in choice-point cells go to its event buffers from index ``ev0`` on.
        ev0 : int
        out : ndarray, shape (N_SUMMARY,)
            Receives the summary (see ``S_*``).

        Notes
        -----
        The named groups are unpacked once here: in numba's hot loop, passing a tuple of arrays
        to a helper costs reference counting of every array in it at every call (measured:
        twice as slow for SARSA), so the helpers take the arrays they read. Events are written
        here, not in a helper, for the same reason.
        """
        sweeping = st.sweeping if general else False
        learn_q = st.learn_q if general else True
        dyna_plus = st.dyna_plus if general else False
        cell_x, cell_y, cell_of, choosable_cell, succ, n_cells, place_id, choice_cells = maze
        mv_origin, mv_unit, mv_len, mv_size, mv_speed, mv_off, mv_dir, mv_acc, occ = movers
        Q, V, scale, outcome = values
        counts, total, best_slot, multi, reward_m, done_m, r_hat, exp_pair, n_exp, alive_cell, \
            last_seen, vol, pred_next, pred_reward, pq_pair, pq_key, pq_raw, pq_pos, pq_n, near, \
            bfs = model
        rec_state = rec.state
        rec_action = rec.action
        rec_reward = rec.reward
        rec_depth = rec.depth
        rec_cert1 = rec.certainty_first
        rec_cert = rec.certainty
        rec_collided = rec.collided
        rec_branch = rec.branch_states
        ev_step = rec.ev_step
        ev_cell = rec.ev_cell
        ev_depth = rec.ev_depth
        ev_cert1 = rec.ev_certainty_first
        ev_cert = rec.ev_certainty
        ev_action = rec.ev_action
        ev_vte = rec.ev_vte
        max_steps = rewards.max_steps
        rate = st.scale_rate
        paid = outcome[2] > 0.0          # the last trial paid (outcome-confirmed choice)
        ended = False                    # this trial ends in a place, with reward r_end
        r_end = 0.0
        has_movers = mv_len.shape[0] > 0
        valid = np.zeros(8, dtype=np.bool_)
        sums = np.zeros(8)
        if general:          # the sweep's buffers (a closure constant: pruned before SSA)
            branch = np.full((8, rec_branch.shape[2]), -1, dtype=np.int64)
            scratch = sweep_scratch()
        offset = context * n_cells
        cell = start_cell
        s = offset + cell
        ret = 0.0
        collisions = 0
        path = 0.0
        depth_sum = 0.0
        cert_sum = 0.0
        n_cert = 0
        n_ev = 0
        n_delib = 0
        first_place = -1
        reached = False
        steps = 0
        pending = False          # SARSA: the last transition waits for the next action
        ps = 0
        pa = 0
        pr = 0.0
        for t in range(max_steps + 1):
            if t == max_steps and not pending:
                break
            # -- Algorithm 1: choose the action at s -----------------------------------------------
            beta = st.beta
            if st.beta_td:
                beta = effective_beta(st.beta, scale, st.scale_floor, True)
            if has_movers:
                choosable_now(cell, choosable_cell, cell_x, cell_y, occ, valid)
            else:
                for i in range(8):
                    valid[i] = choosable_cell[cell, i]
            if general and sweeping:    # `general` first: pruned before the sweep is inlined
                depth, c1, c = sweep(s, valid, V, succ, counts, total, best_slot, multi, done_m,
                                     r_hat, reward_m, last_seen, vol, st, beta, rng, sums, branch,
                                     scratch)
                if not st.read_sweep:
                    for i in range(8):
                        sums[i] = V[s, i]
                certain = commits(c, st.gate, st.vstr_on, st.sweep_cert_thr)
            else:
                for i in range(8):
                    sums[i] = V[s, i]
                c1 = certainty(sums, valid, beta, st.cert_form) if st.vstr_on else np.nan
                c = c1
                depth = 0
                certain = commits(c, st.gate_q, st.vstr_on, st.sweep_cert_thr)
            commit, eps = certain_rule(certain, c, epsilon, paid, st.certain_greedy,
                                       st.certain_scaled, st.certain_paid)
            a = choose(sums, valid, commit, eps, rng)
            if pending:
                delta = complete_sarsa(Q, ps, pa, pr, s, a, st)
                if st.beta_td:
                    scale_update(scale, delta, pr, rate)
                pending = False
            if t == max_steps:
                break            # cut off: that decision only completed SARSA's last update
            delib = deliberates(c1, depth, st.vstr_on, st.sweep_cert_thr, st.vte_sweep)
            depth_sum += depth
            if not np.isnan(c):
                cert_sum += c
                n_cert += 1
            if delib:
                n_delib += 1
            if choice_cells[cell]:
                i = ev0 + n_ev
                ev_step[i] = t
                ev_cell[i] = cell
                ev_depth[i] = depth
                ev_cert1[i] = c1
                ev_cert[i] = c
                ev_action[i] = a
                ev_vte[i] = delib
                n_ev += 1
            if record:
                rec_state[t] = s
                rec_action[t] = a
                rec_depth[t] = depth
                rec_cert1[t] = c1
                rec_cert[t] = c
                if sweeping:
                    rec_branch[t] = branch
                else:
                    rec_branch[t] = -1
            # -- the world: obstacles move, the move is resolved, the reward given ----------------
            if has_movers:
                new_cell, hit, r, done = world_step(cell, a, cell_x, cell_y, cell_of, mv_origin,
                                                    mv_unit, mv_len, mv_size, mv_speed, mv_off,
                                                    mv_dir, mv_acc, occ, phi, terminal_r,
                                                    rewards)
            else:            # world_step without obstacles to move: its two other parts
                new_cell, hit = resolve_move(cell, a, cell_x, cell_y, cell_of, occ)
                r, done = step_reward(cell, new_cell, hit, phi, terminal_r, rewards)
            s2 = offset + new_cell
            ret += r
            if hit:
                collisions += 1
            elif DX[a] != 0 and DY[a] != 0:
                path += _SQRT2
            else:
                path += 1.0
            if first_place < 0 and not hit and place_id[new_cell] >= 0 \
                    and new_cell != start_cell:
                first_place = place_id[new_cell]      # entered: not bumped in, not the start
            if record:
                rec_reward[t] = r
                rec_collided[t] = hit
            steps = t + 1
            rpe = 0.0
            if not learn_q and st.beta_td:
                rpe = r - r_hat[s, a]  # the model's reward prediction error, before encoding
            # -- hippocampus: encode the transition (the lesion gate is inside) ------------------
            seed = False             # prioritised replay: queue this step's pair
            if encodes:
                k = STAY_SLOT if hit else ACTION_SLOT[a]
                first = dyna_plus and total[s, a] == 0   # read before encode() and forget()
                encoded = encode(s, a, k, r, done, cell, new_cell, counts, total, best_slot,
                                 multi, reward_m, done_m, r_hat, exp_pair, n_exp, alive_cell)
                if st.model_memory > 0 and encoded:
                    forget(s, a, k, counts, total, best_slot, multi, reward_m, r_hat,
                           st.model_memory)
                if encoded:
                    predict(s, a, succ, best_slot, multi, reward_m, done_m, pred_next,
                            pred_reward)
                if dyna_plus and encoded:
                    store_untried(s, a, first, total, r_hat, exp_pair, n_exp)
                seed = st.prioritised and encoded
                if st.volatile:
                    if encoded:
                        volatility_update(s, a, r, done, last_seen, vol, rate)
                    vol[0] += 1.0          # the model's clock: real steps
            # -- dorsal striatum: learn ------------------------------------------------------------
            if learn_q:
                if uses_model_backup(s, a, multi, st):
                    delta = learn_model_based(Q, s, a, r, succ, counts, total, best_slot, multi,
                                              done_m, st)
                    if st.beta_td:
                        scale_update(scale, delta, r, rate)
                else:
                    defer, delta = learn(Q, s, a, r, done, s2, st)
                    if defer:
                        pending = True
                        ps = s
                        pa = a
                        pr = r
                    elif st.beta_td:
                        scale_update(scale, delta, r, rate)
                if seed:
                    prioritise(s, a, Q, succ, counts, total, reward_m, done_m, pred_next,
                               pred_reward, last_seen, vol, st.vol_tau, st.gamma,
                               st.priority_thr, pq_pair, pq_key, pq_raw, pq_pos, pq_n)
                if st.plan_per_step:
                    _plan(st.n_plan, Q, succ, counts, total, best_slot, multi, reward_m, done_m,
                          pred_next, pred_reward, exp_pair, n_exp, last_seen, vol, pq_pair,
                          pq_key, pq_raw, pq_pos, pq_n, near, bfs,
                          offset + start_cell if done else s2, st, dyna_plus, rng)
            elif st.beta_td:           # no habit values: the scale follows the model's errors
                scale_update(scale, rpe if rpe == rpe else r, r, rate)
            cell = new_cell
            s = s2
            if done:
                reached = new_cell == goal_cell
                ended = True
                r_end = r
                break
        if st.certain_paid:
            outcome_update(outcome, ended, r_end, rate)
        if learn_q and (st.plan_per_episode or (st.plan_after_goal and reached)):
            _plan(st.n_plan * steps, Q, succ, counts, total, best_slot, multi, reward_m, done_m,
                  pred_next, pred_reward, exp_pair, n_exp, last_seen, vol, pq_pair, pq_key, pq_raw,
                  pq_pos, pq_n, near, bfs, offset + start_cell, st, dyna_plus, rng)
        out[S_STEPS] = steps
        out[S_REACHED] = 1.0 if reached else 0.0
        out[S_RETURN] = ret
        out[S_COLLISIONS] = collisions
        out[S_PATH] = path
        out[S_DEPTH_SUM] = depth_sum
        out[S_CERT_SUM] = cert_sum
        out[S_N_CERT] = n_cert
        out[S_N_EVENTS] = n_ev
        out[S_FIRST_PLACE] = first_place
        out[S_END_CELL] = cell
        out[S_N_DELIB] = n_delib

    def block(maze, movers, rewards, phi_tab, term_tab, table, start_cells, contexts,
                  goal_cells, values, model, st, encodes, epsilons, rng, record, rec, summaries):
        """Run consecutive episodes in one compiled call (see :func:`run_episode`).

        Episode e starts at ``start_cells[e]`` in context ``contexts[e]`` with the rewards of
        goal table row ``table[e]`` (of ``phi_tab`` and ``term_tab``) and exploration
        ``epsilons[e]``; only the first episode is recorded (when ``record``). Events are
        appended to the event buffers; the block stops early when they could overflow. Returns
        ``(episodes run, events written)``; ``summaries[e]`` receives each episode's summary
        vector.
        """
        # int64 from the start: with a literal 0, numba's type inference first types the call
        # below with Literal[int](0) and compiles the whole episode for that signature too
        # (about 45 % of the model's first compilation, for nothing)
        n_ev = np.int64(0)
        cap = rec.ev_step.shape[0]
        for e in range(start_cells.shape[0]):
            if n_ev + rewards.max_steps > cap:
                return e, n_ev
            g = table[e]
            if general:      # the module's variants (globals, not closure variables: see above)
                run_episode(maze, movers, rewards, phi_tab[g], term_tab[g], start_cells[e],
                            contexts[e], goal_cells[e], values, model, st, encodes, epsilons[e],
                            rng, record and e == 0, rec, n_ev, summaries[e])
            else:
                run_episode_habit(maze, movers, rewards, phi_tab[g], term_tab[g],
                                  start_cells[e], contexts[e], goal_cells[e], values, model, st,
                                  encodes, epsilons[e], rng, record and e == 0, rec, n_ev,
                                  summaries[e])
            n_ev += np.int64(summaries[e, S_N_EVENTS])
        return start_cells.shape[0], n_ev

    compiled = []
    for fn, name in ((episode, "run_episode"), (block, "run_block")):
        fn.__name__ = fn.__qualname__ = name + suffix
        compiled.append(njit(cache=True, pipeline_class=Propagating)(fn))
    return tuple(compiled)


#: The general variant of the loop: every wiring (:func:`_episode_loop`).
run_episode, run_block = _episode_loop(general=True)
#: The habit variant: no sweep, habit values learned, no Dyna-Q+ (:func:`specialises`).
run_episode_habit, run_block_habit = _episode_loop(general=False)


def specialises(st: Settings) -> bool:
    """Whether the habit variant of the loop (:func:`run_block_habit`) runs this wiring.

    It fixes ``st.sweeping`` and ``st.dyna_plus`` to False and ``st.learn_q`` to True at compile
    time, so it may run exactly the wirings whose settings say so.
    """
    return not st.sweeping and st.learn_q and not st.dyna_plus


# ----------------------------------------------------------------------------------------------
# Results
# ----------------------------------------------------------------------------------------------

@dataclass
class Episode:
    """What one episode produced.

    Attributes
    ----------
    steps, collisions : int
        Real steps taken; collisions among them.
    path_length : float
        Euclidean length of the path (1 per orthogonal move, √2 per diagonal, 0 per collision).
    reached_goal : bool
        Whether the episode ended in the rewarded place.
    total_reward : float
        The return (undiscounted sum of rewards).
    sweep_depth_mean, certainty_mean : float
        Mean sweep depth and mean final certainty over the episode's decisions (NaN certainty
        without a ventral striatum).
    deliberation_fraction : float
        Fraction of decisions whose certainty after depth 1 was below ``sweep_cert_thr``.
    choice : str or None
        The first named place entered, if any.
    end_cell : int
        The cell where the episode ended.
    events : dict of str to ndarray
        One entry per decision in a choice-point cell: ``step``, ``cell``, ``x``, ``y``,
        ``depth``, ``certainty_first``, ``certainty``, ``action``, ``vte``.
    trace : dict of str to ndarray or None
        Per-step record (``state``, ``cell``, ``x``, ``y``, ``action``, ``reward``,
        ``collided``, ``depth``, ``certainty_first``, ``certainty``, ``deliberated``,
        ``branch_states`` (steps, 8, max_depth)) when requested.
    """

    steps: int
    reached_goal: bool
    total_reward: float
    collisions: int
    path_length: float
    sweep_depth_mean: float
    certainty_mean: float
    deliberation_fraction: float
    end_cell: int
    choice: str | None
    events: dict[str, np.ndarray]
    trace: dict[str, np.ndarray] | None = None


SUMMARY_FIELDS = ("steps", "reached_goal", "total_reward", "collisions", "path_length",
                  "sweep_depth_mean", "certainty_mean", "deliberation_fraction")
EVENT_FIELDS = ("episode", "step", "cell", "x", "y", "depth", "certainty_first", "certainty",
                "action", "vte")


@dataclass
class History:
    """What a run of episodes produced, as columns.

    Attributes
    ----------
    episodes : dict of str to ndarray
        One array of length n_episodes per :data:`SUMMARY_FIELDS` name, plus ``end_cell``.
    choices : list of str or None
        First named place entered in each episode.
    events : dict of str to ndarray
        Choice-point decisions, one row each (:data:`EVENT_FIELDS`; ``episode`` indexes
        ``episodes``).
    traces : dict of int to dict
        Per-step traces of the recorded episodes (see :class:`Episode`).
    """

    episodes: dict[str, np.ndarray]
    choices: list[str | None]
    events: dict[str, np.ndarray]
    traces: dict[int, dict[str, np.ndarray]] = field(default_factory=dict)

    def episode_events(self, k: int) -> dict[str, np.ndarray]:
        """The events of episode k."""
        sel = self.events["episode"] == k
        return {name: v[sel] for name, v in self.events.items()}


# ----------------------------------------------------------------------------------------------
# The rat
# ----------------------------------------------------------------------------------------------

class Rat:
    """One simulated rat: hippocampus + ventral striatum + dorsal striatum in a world.

    Parameters
    ----------
    world : GridWorld
        The maze. Its moving obstacles keep their clock across the rat's episodes.
    algorithm : str, default="vte-dyna-q"
        One of :data:`PRESETS`.
    params : AgentParams or mapping, optional
        Model parameters. A field not given (not a key of the mapping, not a keyword of the
        ``AgentParams(...)``) takes the preset's own default if it has one
        (:attr:`Preset.defaults`), else the documented default of
        :class:`~hcvstr.params.AgentParams` (:func:`~hcvstr.params.effective_params`).
        :attr:`params` holds the values the rat runs with.
    lesion : Lesion or mapping, optional
        Areas to silence.
    rng : numpy.random.Generator
        The rat's only source of randomness (lesion placement, exploration, ties, replay).
    lesion_active : bool, default=True
        Whether the lesion acts from the first episode. False: the silenced place cells are drawn
        now (the same draw), and the lesion begins at :meth:`activate_lesion`.
    warn_unread : bool, default=True
        Warn (:class:`~hcvstr.params.UnreadParameterWarning`) for every parameter set in
        ``params`` (a key of a mapping, or a field of an ``AgentParams`` that differs from its
        default) that ``algorithm`` never reads (:mod:`hcvstr.readers`). A protocol's subjects
        are built with False: :mod:`hcvstr.protocol` has checked the keys as written.

    Attributes
    ----------
    Q : ndarray, shape (n_states, 8)
        The dorsal striatum's habit values (−∞ for never-choosable actions).
    hippocampus : Hippocampus
        The place-cell map and learned model.

    Examples
    --------
    >>> import numpy as np
    >>> from hcvstr import GridWorld, Rat
    >>> world = GridWorld("#######\\n#A...B#\\n###C###\\n###.###\\n###S###\\n#######")
    >>> rat = Rat(world, "vte-dyna-q", rng=np.random.default_rng(1))
    >>> hist = rat.train(30, goal="A")
    >>> bool(hist.episodes["reached_goal"][-5:].all())
    True
    """

    def __init__(self, world: GridWorld, algorithm: str = "vte-dyna-q",
                 params: AgentParams | Mapping | None = None,
                 lesion: Lesion | Mapping | None = None, *,
                 rng: np.random.Generator, lesion_active: bool = True, warn_unread: bool = True):
        if algorithm not in PRESETS:
            raise ConfigError(f"algorithm: unknown {algorithm!r}{did_you_mean(algorithm, PRESETS)};"
                              f" expected one of {', '.join(PRESETS)}")
        if not isinstance(rng, np.random.Generator):
            raise TypeError("rng must be a numpy.random.Generator, e.g. np.random.default_rng(0)")
        given = params
        params = PRESETS[algorithm].params(given)   # given < preset default < AgentParams'
        if warn_unread and given is not None:
            for name in unread(PRESETS[algorithm], given):
                warnings.warn(UnreadParameterWarning(unread_message(
                    name, getattr(params, name), algorithm, PRESETS, params)), stacklevel=2)
        self.world = world
        self.preset = PRESETS[algorithm]
        self.params: AgentParams = params
        self.lesion = Lesion.from_mapping(lesion)
        self.rng = rng
        n_silenced = int(round(self.lesion.hippocampus * world.n_cells))
        silenced = np.zeros(world.n_cells, dtype=bool)
        if n_silenced > 0:
            silenced[rng.permutation(world.n_cells)[:n_silenced]] = True
        self._silenced = silenced
        self.lesion_active = bool(lesion_active)
        self.hippocampus = Hippocampus(world, silenced=silenced if self.lesion_active else None,
                                       model_memory=params.model_memory,
                                       replay_queue=params.replay_order == "prioritised")
        self.Q = initial_values(world.choosable)
        self.scale = np.zeros(2)          # the ventral striatum's running scales ū, ρ̄
        self.outcome = np.zeros(3)        # ... and its outcome memory: m̄_T, trial ends, paid
        self._wire()
        self._allocate(world.rewards.max_steps)
        self._goal_cache: dict = {}
        #: Run a wiring without a sweep through the loop's habit variant (``run_block_habit``);
        #: False: every wiring through the general variant (the same results, bit for bit; for
        #: tests and ``benchmarks/bench_agents.py``, which measure what the variant buys).
        self.specialise = True

    def _allocate(self, steps: int) -> None:
        """The per-step record and the event buffers, for episodes of up to ``steps`` steps."""
        d = max(1, self.params.max_depth)
        cap = max(4 * steps, 1 << 16)      # event buffer; a block stops before it could overflow
        self._recorder = Recorder(
            state=np.zeros(steps, np.int64), action=np.zeros(steps, np.int64),
            reward=np.zeros(steps), depth=np.zeros(steps, np.int64),
            certainty_first=np.zeros(steps), certainty=np.zeros(steps),
            collided=np.zeros(steps, np.bool_), branch_states=np.full((steps, 8, d), -1, np.int64),
            ev_step=np.zeros(cap, np.int64), ev_cell=np.zeros(cap, np.int64),
            ev_depth=np.zeros(cap, np.int64), ev_certainty_first=np.zeros(cap),
            ev_certainty=np.zeros(cap), ev_action=np.zeros(cap, np.int64),
            ev_vte=np.zeros(cap, np.bool_))
        rec = self._recorder
        self._rec = {k: getattr(rec, k) for k in rec._fields if not k.startswith("ev_")}
        self._ev = {k[3:]: getattr(rec, k) for k in rec._fields if k.startswith("ev_")}

    @property
    def silenced_areas(self) -> tuple[str, ...]:
        """The areas silenced now: none before :meth:`activate_lesion` of a later lesion."""
        if not self.lesion_active:
            return ()
        les = self.lesion
        return tuple(area for area, on in (("hippocampus", les.hippocampus > 0),
                                           ("ventral_striatum", les.ventral_striatum),
                                           ("dorsal_striatum", les.dorsal_striatum)) if on)

    def activate_lesion(self) -> None:
        """Begin the lesion of a rat made with ``lesion_active=False`` (a post-training lesion).

        The place cells drawn at construction fall silent and the model forgets every
        transition from or into them (:meth:`~hcvstr.hippocampus.Hippocampus.silence`); the
        ventral and dorsal striatum, when lesioned, stop contributing (:meth:`_wire`). The
        habit values Q and the rest of the model stay. A no-op when the lesion already acts.
        """
        if self.lesion_active:
            return
        self.lesion_active = True
        if self._silenced.any():
            self.hippocampus.silence(self._silenced, keep_untried=self.dyna_plus)
        self._wire()

    def _wire(self) -> None:
        """Combine the areas' outputs into the loop's inputs; the one place lesions act.

        - decision values ``V``: the dorsal striatum's Q, or (dorsal striatum lesioned) the
          hippocampal model's predicted rewards r̂;
        - ``learn_q``: whether habit values are learned and replayed at all;
        - ``vstr_on``: whether a certainty signal exists (else NaN, sweeps run to max_depth);
        - ``gate``: whether certainty gates the choice (a sweep's stop rule and commit), and
          ``gate_q``: for a gated preset without sweeps, on the certainty of V(s_t, ·) (never
          for a sweeping preset at ``max_depth = 0``, which stays ε-greedy on V(s_t, ·));
        - ``read_sweep``: whether decisions read the sweep (a ventral-striatum lesion under
          ``vstr_lesion = "evaluation"`` removes its evaluation: decisions fall back to V(s_t, ·));
        - ``alive_cell`` (in the hippocampus): which states the model may encode.
        """
        p, pre = self.params, self.preset
        les = self.lesion if self.lesion_active else Lesion()
        self.V = self.hippocampus.r_hat if les.dorsal_striatum else self.Q
        self.learn_q = not les.dorsal_striatum
        self.vstr_on = not les.ventral_striatum
        self.sweeping = pre.sweeps and p.max_depth >= 1
        self.gate = pre.certainty_gates and self.vstr_on
        self.gate_q = self.gate and not pre.sweeps
        cadence = pre.cadence if p.plan_cadence == "auto" else p.plan_cadence
        self.plan_per_step = pre.plans and cadence == "per-step" and p.n_plan > 0
        self.plan_per_episode = pre.plans and cadence == "per-episode" and p.n_plan > 0
        self.plan_after_goal = pre.plans and cadence == "after-goal" and p.n_plan > 0
        self.mode = SUCCESSOR_SAMPLE if p.sweep_successor == "sample" else SUCCESSOR_MOST_PROBABLE
        self.read_sweep = self.vstr_on or p.vstr_lesion == "stop-rule"
        # whether anything reads the model's terminal beliefs (sweeps or replays): only then is
        # volatility tracked, so that a model-free rat does no work for it
        self.reads_model = self.sweeping or self.plan_per_step or self.plan_per_episode \
            or self.plan_after_goal
        # Dyna-Q+: only a rat that replays has a bonus to add
        self.dyna_plus = pre.exploration_bonus and (self.plan_per_step or self.plan_per_episode
                                                    or self.plan_after_goal)
        # prioritised replay: a rat that replays without Dyna-Q+'s bonus (which keeps uniform
        # draws over its store of untried actions too)
        self.prioritised = p.replay_order == "prioritised" and not self.dyna_plus and (
            self.plan_per_step or self.plan_per_episode or self.plan_after_goal)
        # the model is encoded only when something reads it: sweeps, replay, the model-based
        # backup, or decisions on r̂ (dorsal striatum lesioned); SARSA and Q-learning never do
        self.encodes = self.reads_model or pre.rule == RULE_EXPECTED or not self.learn_q

    def _settings(self) -> Settings:
        """The compiled loop's :class:`Settings` from the wiring and the parameters."""
        p = self.params
        return Settings(
            rule=int(self.preset.rule), sweeping=bool(self.sweeping), gate=bool(self.gate),
            vstr_on=bool(self.vstr_on), learn_q=bool(self.learn_q), mode=int(self.mode),
            absorbing=p.sweep_branch_end == "absorbing", lookahead=p.sweep_value == "lookahead",
            max_depth=int(max(1, p.max_depth)), alpha=float(p.alpha), gamma=float(p.gamma),
            depth_gamma=float(p.depth_gamma), beta=float(p.beta),
            sweep_cert_thr=float(p.sweep_cert_thr), n_plan=int(p.n_plan),
            plan_per_step=bool(self.plan_per_step), plan_per_episode=bool(self.plan_per_episode),
            plan_after_goal=bool(self.plan_after_goal),
            cert_form=CERT_ENTROPY if p.certainty_form == "entropy" else CERT_MARGIN,
            beta_td=p.beta_scale == "td", scale_rate=float(p.td_scale_rate),
            scale_floor=float(p.td_scale_floor), terminal_model=p.sweep_terminal == "model",
            volatile=(float(p.volatility_tau) > 0.0 and self.reads_model) or self.dyna_plus,
            vol_tau=float(p.volatility_tau),
            full_backup=p.replay_backup == "full",
            replay_alpha=float(p.alpha if p.replay_alpha is None else p.replay_alpha),
            read_sweep=bool(self.read_sweep),
            certain_greedy=p.certain_choice in ("greedy", "greedy-if-paid"),
            certain_paid=p.certain_choice.endswith("-if-paid"),
            certain_scaled=p.certain_choice.startswith("scaled-epsilon"),
            gate_q=bool(self.gate_q),
            vte_sweep=p.vte_measure == "sweep", dyna_plus=bool(self.dyna_plus),
            kappa=float(p.kappa), model_memory=int(p.model_memory),
            prioritised=bool(self.prioritised), nearness=p.replay_nearness == "discounted",
            priority_thr=float(p.priority_threshold))

    # -- episodes ----------------------------------------------------------------------------------
    def run(self, goals: Sequence[str | int], *, epsilons: Sequence[float],
            starts: Sequence[str | int] | None = None, contexts: Sequence[int] | None = None,
            terminals: Sequence[Sequence[str | int]] | None = None,
            record: Sequence[int] = (), maze: Maze | None = None,
            rewards: RewardParams | None = None) -> History:
        """Run a sequence of episodes; the compiled loop runs them in blocks.

        Parameters
        ----------
        goals : sequence of place names or cells
            The rewarded place of each episode.
        epsilons : sequence of float
            Exploration probability of each episode (see :func:`~hcvstr.dorsal_striatum.
            epsilon_at`).
        starts : sequence of place names or cells, optional
            Start of each episode (default ``"S"``).
        contexts : sequence of int, optional
            Cue context of each episode (default 0).
        terminals : sequence of sequences, optional
            Per episode, further places that end it unrewarded (single-choice trials).
        record : sequence of int
            Indices of the episodes to trace step by step.
        maze : Maze, optional
            The walls of these episodes (a phase's, :meth:`GridWorld.maze_for
            <hcvstr.worlds.GridWorld.maze_for>`); default the world's own. The rat's states,
            values and model are the world's either way.
        rewards : RewardParams, optional
            The reward parameters of these episodes (a phase's overrides); default the
            world's.

        Returns
        -------
        History
        """
        w, p = self.world, self.params
        maze = w.maze if maze is None else maze
        rp = w.rewards if rewards is None else rewards
        n = len(goals)
        if len(epsilons) != n:
            raise ValueError(f"epsilons has {len(epsilons)} entries for {n} goals")
        if starts is not None and len(starts) != n:
            raise ValueError(f"starts has {len(starts)} entries for {n} goals")
        goal_cells = np.zeros(n, dtype=np.int64)
        start_cells = np.zeros(n, dtype=np.int64)
        ctx = np.zeros(n, dtype=np.int64)
        table = np.zeros(n, dtype=np.int64)
        keys: dict = {}
        for e in range(n):
            start = starts[e] if starts is not None else "S"
            context = contexts[e] if contexts is not None else 0
            g, c, term = w.check_episode(goals[e], start, context,
                                         terminals[e] if terminals is not None else None,
                                         where=f"episode {e}: ")
            if maze.cell_of[w.cell_y[c], w.cell_x[c]] < 0:
                raise ConfigError(f"episode {e}: start {start!r} is closed in this maze")
            goal_cells[e], start_cells[e], ctx[e] = g, c, context
            key = (g, term) if rp is w.rewards else (g, term, rp)
            if key not in self._goal_cache:
                self._goal_cache[key] = w.goal_arrays(key[0], term, rewards=rp)
            table[e] = keys.setdefault(key, len(keys))
        phi_tab = np.array([self._goal_cache[k][0] for k in keys]).reshape(len(keys), w.n_cells)
        term_tab = np.array([self._goal_cache[k][1] for k in keys]).reshape(len(keys), w.n_cells)
        rewards = w.reward_rule(p.gamma, rewards=rp)
        if rp.max_steps > self._recorder.state.shape[0]:
            self._allocate(rp.max_steps)          # a phase with longer episodes
        movers = w.mover_state()
        values = Values(self.Q, self.V, self.scale, self.outcome)
        model = self.hippocampus.model
        st = self._settings()
        block = run_block_habit if self.specialise and specialises(st) else run_block
        eps = np.asarray(epsilons, dtype=np.float64)
        summaries = np.zeros((n, N_SUMMARY))
        rec, ev = self._rec, self._ev
        recorded = sorted(set(int(k) for k in record))
        chunks, traces = [], {}
        e = 0
        while e < n:
            rec_now = e in recorded
            end = next((k for k in recorded if k > e), n)
            done, n_ev = block(maze, movers, rewards, phi_tab, term_tab, table[e:end],
                               start_cells[e:end], ctx[e:end], goal_cells[e:end], values, model,
                               st, self.encodes, eps[e:end], self.rng, rec_now, self._recorder,
                               summaries[e:end])
            if n_ev:
                chunk = {k: v[:n_ev].copy() for k, v in ev.items()}
                per = summaries[e:e + done, S_N_EVENTS].astype(np.int64)
                chunk["episode"] = np.repeat(np.arange(e, e + done), per)
                chunks.append(chunk)
            if rec_now:
                steps = int(summaries[e, S_STEPS])
                tr = {k: v[:steps].copy() for k, v in rec.items()}
                tr["cell"] = tr["state"] % w.n_cells
                tr["x"] = w.cell_x[tr["cell"]]
                tr["y"] = w.cell_y[tr["cell"]]
                tr["deliberated"] = (not self.vstr_on) | (tr["certainty_first"]
                                                          < p.sweep_cert_thr)
                if p.vte_measure == "sweep":
                    tr["deliberated"] &= tr["depth"] >= 2
                traces[e] = tr
            e += done
        return self._history(summaries, chunks, traces)

    def _history(self, summaries: np.ndarray, chunks: list, traces: dict) -> History:
        """Columns from the loop's summary vectors and event chunks."""
        w = self.world
        steps = summaries[:, S_STEPS]
        n_cert = summaries[:, S_N_CERT]
        with np.errstate(invalid="ignore", divide="ignore"):
            cols = dict(
                steps=steps.astype(np.int64),
                reached_goal=summaries[:, S_REACHED] > 0,
                total_reward=summaries[:, S_RETURN].copy(),
                collisions=summaries[:, S_COLLISIONS].astype(np.int64),
                path_length=summaries[:, S_PATH].copy(),
                sweep_depth_mean=np.where(steps > 0, summaries[:, S_DEPTH_SUM] / steps, np.nan),
                certainty_mean=np.where(n_cert > 0, summaries[:, S_CERT_SUM] / n_cert, np.nan),
                deliberation_fraction=np.where(steps > 0, summaries[:, S_N_DELIB] / steps,
                                               np.nan),
                end_cell=summaries[:, S_END_CELL].astype(np.int64))
        fp = summaries[:, S_FIRST_PLACE].astype(np.int64)
        choices = [w.place_names[i] if i >= 0 else None for i in fp]
        if chunks:
            events = {k: np.concatenate([c[k] for c in chunks]) for k in chunks[0]}
        else:
            events = {k: v[:0].copy() for k, v in self._ev.items()}
            events["episode"] = np.zeros(0, np.int64)
        events["x"] = w.cell_x[events["cell"]]
        events["y"] = w.cell_y[events["cell"]]
        events = {k: events[k] for k in EVENT_FIELDS}
        return History(episodes=cols, choices=choices, events=events, traces=traces)

    def run_episode(self, goal: str | int, *, start: str | int = "S", context: int = 0,
                    terminals: Sequence[str | int] | None = None, epsilon: float | None = None,
                    episode: int = 0, n_episodes: int = 1, record: bool = False) -> Episode:
        """Run one episode.

        Parameters
        ----------
        goal : place name or cell
            The rewarded place.
        start : place name or cell, default="S"
            Where the rat is put down.
        context : int, default=0
            Cue context (part of the state).
        terminals : sequence of place names, optional
            Other places that end the trial unrewarded (single-choice trials).
        epsilon : float, optional
            Exploration probability; by default ε_k of the schedule at ``episode`` of
            ``n_episodes``.
        episode, n_episodes : int
            k and K of the ε schedule.
        record : bool, default=False
            Keep the per-step trace.
        """
        p = self.params
        if epsilon is None:
            epsilon = epsilon_at(episode, n_episodes, p.epsilon_start, p.epsilon_final)
        h = self.run([goal], epsilons=[epsilon], starts=[start], contexts=[context],
                     terminals=[terminals or ()], record=[0] if record else ())
        cols = h.episodes
        return Episode(**{k: v[0].item() for k, v in cols.items()}, choice=h.choices[0],
                       events=h.events, trace=h.traces.get(0))

    def train(self, n_episodes: int, goal: str | int, *, start: str | int = "S",
              context: int = 0, terminals: Sequence[str | int] | None = None,
              record: Sequence[int] | bool = False) -> History:
        """Run ``n_episodes`` episodes towards one goal, ε following its schedule over them.

        ``record`` is True (every episode), False, or the episode indices to trace.
        """
        p = self.params
        eps = [epsilon_at(k, n_episodes, p.epsilon_start, p.epsilon_final)
               for k in range(n_episodes)]
        want = range(n_episodes) if record is True else (record or ())
        return self.run([goal] * n_episodes, epsilons=eps, starts=[start] * n_episodes,
                        contexts=[context] * n_episodes,
                        terminals=[terminals or ()] * n_episodes, record=want)

    def greedy_path(self, goal: str | int, *, start: str | int = "S", context: int = 0,
                    max_steps: int | None = None) -> list[int]:
        """Cells of the greedy path under the decision values, static world, no learning.

        Ties are broken by the lowest action index so the path is reproducible; stops at the
        goal, on a revisited cell, or after ``max_steps``.
        """
        w = self.world
        g = w.cell(goal)
        cell = w.cell(start)
        empty = np.zeros_like(w.occ)
        path = [cell]
        seen = {cell}
        for _ in range(max_steps or w.rewards.max_steps):
            s = w.state(cell, context)
            vals = np.where(w.choosable[s], self.V[s], -np.inf)
            a = int(np.argmax(vals))
            cell, _hit = resolve_move(cell, a, w.cell_x, w.cell_y, w.cell_of, empty)
            cell = int(cell)
            path.append(cell)
            if cell == g or cell in seen:
                break
            seen.add(cell)
        return path
