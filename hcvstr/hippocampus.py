"""Hippocampus: place-cell map, count transition model, experience store and theta sweeps.

- **Place cells.** One per free cell, with a Gaussian field of width ``place_field_sigma`` (cells);
  :meth:`Hippocampus.activity` reads a position, or a sweep's theta sequence, out as population
  activity, and :meth:`Hippocampus.decode` reads it back.
- **Transition model** (Huang et al. 2024, §3.2.3): P(s'|s,a) = N(s,a,s') / Σ N(s,a,·). Moves are
  local, so s' is indexed by its displacement slot (3×3 neighbourhood, :data:`~hcvstr.worlds.
  STAY_SLOT` for a collision): memory is O(states × actions). With each outcome the model keeps
  the last reward and whether it ended the episode.
- **Experience store** for Dyna replay: every experienced (s, a) is appended once, so a replay draws
  an experienced pair uniformly in O(1).
- **Forward sweep** (Algorithm 1): depth 1 evaluates every choosable action a_i at s_t,
  ``Q_i = V(s_t, a_i)``; each further depth j extends every branch by its greedy non-reversing
  action a* at its predicted state, ``Q_i += γ^(j−1)·V(s_i^(j−1), a*)``, and moves it on to the
  predicted successor. A branch *ends* when its predicted step ends the episode (the goal) or
  leads where the model knows nothing (an untried pair, a silenced place cell); an ended branch
  keeps adding, at every further depth, the discounted value of its last step
  (``sweep_branch_end = "absorbing"``), so that a branch through the goal is compared fairly with
  branches that keep adding positive values along detours and loops. The sweep goes deeper while
  some branch still moves and the ventral striatum's certainty is below threshold.

A lesion silences a fraction of the place cells (``alive_cell``): transitions from or into a
silenced cell are never encoded, so sweeps and replays through those states are lost; with every
cell silenced there is no model at all.
"""

from __future__ import annotations

# basic
import dataclasses
from typing import Any, NamedTuple

# framework
import numpy as np
from numba import njit

# hcvstr
from ._numba_cache import ensure_fresh
from .dorsal_striatum import (  # noqa: F401  (expected_max_next: the model's expectation)
    expected_max_next,
    initial_values,
    max_q,
    row_greedy_ties,
    row_pick_tied,
    td_update,
)
from .params import AgentParams, Settings
from .portable_math import exp
from .ventral_striatum import (
    CERT_ENTROPY,
    CERT_MARGIN,
    certainty,
    certainty_bound,
    sweep_should_stop,
)
from .worlds import REVERSE, GridWorld

__all__ = [
    "Hippocampus",
    "Model",
    "SUCCESSOR_MOST_PROBABLE",
    "SUCCESSOR_SAMPLE",
    "sweep_settings",
    "encode",
    "forget",
    "predict",
    "sample_slot",
    "expected_max_next",
    "replay",
    "replay_full",
    "replay_plus",
    "replay_prioritised",
    "model_target",
    "nearness",
    "prioritise",
    "pq_push",
    "pq_pop",
    "store_untried",
    "terminal_belief",
    "volatility_update",
    "sweep",
]

SUCCESSOR_MOST_PROBABLE, SUCCESSOR_SAMPLE = 0, 1


class Model(NamedTuple):
    """The hippocampus's learned state, as compiled code reads it (see :class:`Hippocampus`)."""

    counts: np.ndarray       #: (n_states, 8, 9) int32, N(s, a, k)
    total: np.ndarray        #: (n_states, 8) int32, N(s, a)
    best_slot: np.ndarray    #: (n_states, 8) int64, most probable slot, -1 if untried
    multi: np.ndarray        #: (n_states, 8) bool, more than one outcome seen
    reward: np.ndarray       #: (n_states, 8, 9) float64, last reward of each outcome
    done: np.ndarray         #: (n_states, 8, 9) bool, whether that outcome ended the episode
    r_hat: np.ndarray        #: (n_states, 8) float64, expected one-step reward
    exp_pair: np.ndarray     #: (n_states * 8,) int64, the experience store (s * 8 + a)
    n_exp: np.ndarray        #: (1,) int64, entries used in the store
    alive_cell: np.ndarray   #: (n_cells,) bool, place cells not silenced
    last_seen: np.ndarray    #: (n_states, 8) float64, the clock when (s, a) was last sampled
    vol: np.ndarray          #: (3,) float64, the clock, m̄_T, terminal outcomes met (volatility)
    pred_next: np.ndarray    #: (n_states, 8) int64, s' of the one outcome (-1 ends, -2 several)
    pred_reward: np.ndarray  #: (n_states, 8) float64, the reward of the most probable outcome
    pq_pair: np.ndarray      #: (n_states * 8,) int64, the replay queue's heap of pairs s * 8 + a
    pq_key: np.ndarray       #: (n_states * 8,) float64, their keys (priority × nearness)
    pq_raw: np.ndarray       #: (n_states * 8,) float64, their priorities |target − Q|
    pq_pos: np.ndarray       #: (n_states * 8,) int64, each pair's place in the heap (-1: none)
    pq_n: np.ndarray         #: (1,) int64, entries in the heap
    near: np.ndarray         #: (n_states,) float64, nearness γ^d to the rat (scratch)
    bfs: np.ndarray          #: (n_states,) int64, the breadth-first search's queue (scratch)


# ----------------------------------------------------------------------------------------------
# Compiled model functions
# ----------------------------------------------------------------------------------------------

@njit(cache=True, inline="always")
def encode(s, a, k, r, done, cell, new_cell, counts, total, best_slot, multi, reward, done_m,
           r_hat, exp_pair, n_exp, alive_cell):
    """Encode one real transition (s, a) → slot k with reward r into the model.

    The lesion gate first: a transition from or into a silenced place cell (``cell``,
    ``new_cell`` the place cells of s and s'; ``alive_cell`` False) is never encoded (Algorithm 2,
    lines 18–19, under a hippocampal lesion). Otherwise counts N(s,a,k), the most probable slot,
    the last reward and terminal flag of that outcome, the model's expected reward
    r̂(s,a) = Σ_k P(k|s,a)·R(s,a,k), and appends (s, a) to the experience store the first time
    it is seen. The arrays are the fields of :class:`Model`. Returns whether it was encoded.
    """
    if not (alive_cell[cell] and alive_cell[new_cell]):
        return False
    if total[s, a] == 0:
        i = n_exp[0]
        exp_pair[i] = s * 8 + a
        n_exp[0] = i + 1
    counts[s, a, k] += 1
    total[s, a] += 1
    if counts[s, a, k] == 1 and total[s, a] > 1:
        multi[s, a] = True
    reward[s, a, k] = r
    done_m[s, a, k] = done
    b = best_slot[s, a]
    if b < 0 or counts[s, a, k] > counts[s, a, b]:
        best_slot[s, a] = k
    if counts[s, a, k] == total[s, a]:  # a single outcome so far
        r_hat[s, a] = r
    else:
        acc = 0.0
        for j in range(counts.shape[2]):
            if counts[s, a, j] > 0:
                acc += counts[s, a, j] * reward[s, a, j]
        r_hat[s, a] = acc / total[s, a]
    return True


@njit(cache=True)
def forget(s, a, k, counts, total, best_slot, multi, reward, r_hat, memory):
    """Bound the model's memory of (s, a) to M outcomes (``model_memory``), after :func:`encode`.

    Called after an outcome (slot ``k``) was encoded, when M > 0. If N(s, a) now exceeds M, one
    count of the most frequent outcome *other* than the one just met is forgotten (ties: the
    lowest slot; if no other outcome is held, of ``k`` itself), so N(s, a) stays M: the counts
    hold about the last M outcomes, an outcome not met again fades out of the model, and a
    changed world (a corridor now blocked) is believed after about M/2 new outcomes. M = 1 is
    the last-outcome model of tabular Dyna-Q (Sutton & Barto 2018, §8.2). The most probable slot
    (which keeps its slot on a tie), ``multi`` (more than one outcome still held) and r̂(s, a)
    are recomputed from the counts. Not inlined: with M = 0 the loop pays one flag test.
    """
    if total[s, a] <= memory:
        return
    j = k
    most = 0
    for i in range(counts.shape[2]):
        if i != k and counts[s, a, i] > most:
            most = counts[s, a, i]
            j = i
    counts[s, a, j] -= 1
    total[s, a] -= 1
    b = best_slot[s, a]
    held = 0
    acc = 0.0
    for i in range(counts.shape[2]):
        c = counts[s, a, i]
        if c > 0:
            held += 1
            acc += c * reward[s, a, i]
            if c > counts[s, a, b]:
                b = i
    best_slot[s, a] = b
    multi[s, a] = held > 1
    r_hat[s, a] = acc / total[s, a] if held > 1 else reward[s, a, b]   # as encode() does


@njit(cache=True, inline="always")
def predict(s, a, succ, best_slot, multi, reward, done_m, pred_next, pred_reward):
    """Refresh the compact copy of (s, a)'s most probable outcome, after it was encoded.

    ``pred_reward[s, a]`` is the last reward of the most probable outcome; ``pred_next[s, a]``
    its state s', −1 when it ends the episode, −2 when several outcomes have been seen (then
    the replay reads the counts). What :func:`replay` reads for a pair with one outcome, in two
    (n_states, 8) arrays instead of the (n_states, 8, 9) model: the same numbers, closer
    together in memory. Called after :func:`encode` (and :func:`forget`) encoded (s, a).
    """
    b = best_slot[s, a]
    pred_reward[s, a] = reward[s, a, b]
    if multi[s, a]:
        pred_next[s, a] = -2
    elif done_m[s, a, b]:
        pred_next[s, a] = -1
    else:
        pred_next[s, a] = succ[s, b]


@njit(cache=True, inline="always")
def volatility_update(s, a, r, done, last_seen, vol, rate):
    """Note that (s, a) was sampled now; track the running mean reward of terminal outcomes.

    ``vol[0]`` is the rat's clock (real steps), ``vol[1]`` the running mean m̄_T of the rewards
    met on ending a trial (rate η; it starts at the first such reward), ``vol[2]`` how many
    terminal outcomes were met. Called once per encoded real step, before the clock ticks
    (the caller advances ``vol[0]`` after every real step).
    """
    last_seen[s, a] = vol[0]
    if done:
        if vol[2] == 0.0:
            vol[1] = r
        else:
            vol[1] += rate * (r - vol[1])
        vol[2] += 1.0


@njit(cache=True, inline="always")
def terminal_belief(s, a, k, reward, last_seen, vol, tau):
    """The model's belief about the reward of a terminal outcome (s, a) → k.

    Without volatility (``tau <= 0``) it is the last reward observed there. With volatility it
    regresses toward the running mean terminal reward m̄_T as the time Δt since (s, a) was last
    sampled grows: r + (m̄_T − r)·(1 − exp(−Δt/τ)). A site known to be empty slowly becomes
    worth checking again, and a site known to pay slowly becomes less sure.
    """
    return belief(reward[s, a, k], s, a, last_seen, vol, tau)


@njit(cache=True, inline="always")
def belief(r, s, a, last_seen, vol, tau):
    """:func:`terminal_belief` of a terminal outcome of (s, a) whose last reward was ``r``."""
    if tau <= 0.0 or vol[2] == 0.0:
        return r
    w = 1.0 - exp(-(vol[0] - last_seen[s, a]) / tau)
    return r + w * (vol[1] - r)


@njit(cache=True, inline="always")
def sample_slot(s, a, counts, total, best_slot, u):
    """Outcome slot k of (s, a) drawn with probability N(s,a,k)/N(s,a) using the uniform u.

    Returns -1 if (s, a) is unknown. ``u`` is drawn by the caller (and only needed when (s, a)
    has had more than one outcome: see ``Hippocampus.multi``).
    """
    n = total[s, a]
    if n == 0:
        return -1
    b = best_slot[s, a]
    if counts[s, a, b] == n:
        return b
    x = u * n
    acc = 0.0
    last = -1
    for k in range(counts.shape[2]):
        c = counts[s, a, k]
        if c > 0:
            last = k
            acc += c
            if x < acc:
                return k
    return last


@njit(cache=True, inline="always")
def replay(n, Q, succ, counts, total, best_slot, multi, reward, done_m, pred_next, pred_reward,
           exp_pair, n_exp, last_seen, vol, tau, alpha, gamma, rng):
    """Dyna planning: n Q-learning updates on uniformly drawn experienced (s, a) via the model.

    Algorithm 2, lines 22–26: a random experienced state, a random action taken there, the
    model's outcome s' (drawn from the counts) and its reward; then the Q-learning update on that
    simulated transition, for every preset. A terminal outcome's reward is the model's belief
    (:func:`terminal_belief`; the last reward seen there when ``tau`` is 0). ``alpha`` is the
    replay learning rate α_r. The arrays are the fields of :class:`Model`; a pair with one
    outcome is read from its compact copy (``pred_next``, ``pred_reward``: :func:`predict`).
    """
    m = n_exp[0]
    if m == 0:
        return
    for _ in range(n):
        p = exp_pair[int(rng.random() * m)]
        s = p >> 3
        a = p & 7
        nxt = pred_next[s, a]                      # re-live (s, a) in the model
        if nxt >= 0:
            target = pred_reward[s, a] + gamma * max_q(Q, nxt)
        elif nxt == -1:
            target = belief(pred_reward[s, a], s, a, last_seen, vol, tau)
        else:                                      # several outcomes: one drawn from the counts
            k = sample_slot(s, a, counts, total, best_slot, rng.random())
            if done_m[s, a, k]:
                target = terminal_belief(s, a, k, reward, last_seen, vol, tau)
            else:
                target = reward[s, a, k] + gamma * max_q(Q, succ[s, k])
        td_update(Q, s, a, target, alpha)


@njit(cache=True, inline="always")
def model_target(s, a, Q, succ, counts, total, reward, done_m, pred_next, pred_reward, last_seen,
                 vol, tau, gamma):
    """The model's expected backup of a tried (s, a): Σ_k P(k|s,a)·[r_k + γ·max Q(s'_k, ·)].

    A terminal outcome contributes its reward belief (:func:`terminal_belief`) and no γ term;
    a pair with one outcome is read from its compact copy (:func:`predict`). The target of
    :func:`replay_full`, and the one a prioritised replay's priority is measured against.
    """
    nxt = pred_next[s, a]
    if nxt >= 0:
        return pred_reward[s, a] + gamma * max_q(Q, nxt)
    if nxt == -1:
        return belief(pred_reward[s, a], s, a, last_seen, vol, tau)
    acc = 0.0
    for k in range(counts.shape[2]):
        c = counts[s, a, k]
        if c > 0:
            if done_m[s, a, k]:
                acc += c * terminal_belief(s, a, k, reward, last_seen, vol, tau)
            else:
                acc += c * (reward[s, a, k] + gamma * max_q(Q, succ[s, k]))
    return acc / total[s, a]


@njit(cache=True, inline="always")
def replay_full(n, Q, succ, counts, total, best_slot, multi, reward, done_m, pred_next,
                pred_reward, exp_pair, n_exp, last_seen, vol, tau, alpha, gamma, rng):
    """Dyna planning with full model backups (``replay_backup = "full"``).

    As :func:`replay`, but a replayed (s, a) with several outcomes seen is backed up by the
    model's expectation Σ_k P(k|s,a)·[r_k + γ·max Q(s'_k)] (terminal outcomes: r_k, the
    model's belief) instead of one outcome drawn from the counts; with one outcome seen the two
    are the same update.
    """
    m = n_exp[0]
    if m == 0:
        return
    for _ in range(n):
        p = exp_pair[int(rng.random() * m)]
        s = p >> 3
        a = p & 7
        target = model_target(s, a, Q, succ, counts, total, reward, done_m, pred_next,
                              pred_reward, last_seen, vol, tau, gamma)
        td_update(Q, s, a, target, alpha)


@njit(cache=True)
def store_untried(s, a, first, total, r_hat, exp_pair, n_exp):
    """Dyna-Q+: keep every choosable action of a visited state in the experience store.

    Called right after :func:`encode` encoded (s, a) (only for the ``dyna-q-plus`` preset), with
    ``first`` whether that was the first try of (s, a), i.e. whether ``total[s, a]`` was 0
    before :func:`encode` (the caller reads it before: after :func:`encode` and
    :func:`forget` the count alone cannot tell, since with ``model_memory`` 1 every encoded
    pair is left at a count of 1). On the first action ever encoded from s, the store receives
    every other choosable action of s as well (choosable: ``r_hat`` > −∞), so that the untried
    ones are planned too (Sutton & Barto 2018, §8.3, footnote); on the first try of an action
    already stored that way, the duplicate :func:`encode` has just appended at the end of the
    store is taken back. The store then holds each (s, a) of every visited state exactly once,
    tried or not, and a replay draws them uniformly; ``total[s, a] == 0`` tells the untried
    ones. Once a pair is tried its count stays positive (:func:`forget` keeps at least
    ``model_memory`` ≥ 1 outcomes; :meth:`Hippocampus.silence` keeps the untried pairs of a
    state that stays visited), so a state is visited when any of its counts is positive.
    """
    if not first:
        return                       # not a first try: encode appended nothing
    for b in range(8):
        if b != a and total[s, b] > 0:
            n_exp[0] -= 1            # s was visited before: (s, a) is already stored
            return
    i = n_exp[0]
    for b in range(8):
        if b != a and r_hat[s, b] > -np.inf:
            exp_pair[i] = s * 8 + b
            i += 1
    n_exp[0] = i


@njit(cache=True)
def replay_plus(n, Q, succ, counts, total, best_slot, multi, reward, done_m, exp_pair, n_exp,
                last_seen, vol, tau, alpha, gamma, kappa, full, rng):
    """Dyna-Q+ planning (Sutton 1990; Sutton & Barto 2018, §8.3): Dyna replay with a bonus.

    As :func:`replay` (``full`` False) or :func:`replay_full` (``full`` True), over the store
    :func:`store_untried` keeps: every choosable (s, a) of a visited state, drawn uniformly.
    The modelled reward of a replayed (s, a) gains κ·√τ, τ = ``vol[0] − last_seen[s, a] − 1``
    the real steps taken since (s, a) was last tried (0 right after trying it; ``vol[0]``
    counts the real steps, ``last_seen`` holds the index of the step that last tried it):

    - tried: ``target = r + κ√τ + γ·max Q(s', ·)`` for the drawn (or, with ``full``, the
      expected) outcome; a terminal outcome's r is :func:`terminal_belief` and adds no γ term;
    - never tried: the action is modelled as leading back to s with reward 0,
      ``target = κ√τ + γ·max Q(s, ·)``, τ counted from the rat's first step (``last_seen`` 0).
      A stored untried pair whose Q is −∞ (never choosable, e.g. if a later layout masks it) is
      skipped, so that the mask survives planning.

    The bonus is added in planning only; real steps learn from the real reward. Not inlined
    (nor is :func:`store_untried`): the other presets' episode loop then carries one untaken
    call, not the body (measured: inlined, textbook Dyna-Q ran about 15 % slower).
    """
    m = n_exp[0]
    if m == 0:
        return
    now = vol[0] - 1.0
    for _ in range(n):
        p = exp_pair[int(rng.random() * m)]
        s = p >> 3
        a = p & 7
        bonus = kappa * np.sqrt(max(now - last_seen[s, a], 0.0))
        if total[s, a] == 0:                         # never tried: back to s, reward 0
            if Q[s, a] == -np.inf:
                continue                             # not an action here (any more): skipped
            target = bonus + gamma * max_q(Q, s)
        elif multi[s, a] and full:
            acc = 0.0
            for k in range(counts.shape[2]):
                c = counts[s, a, k]
                if c > 0:
                    if done_m[s, a, k]:
                        acc += c * terminal_belief(s, a, k, reward, last_seen, vol, tau)
                    else:
                        acc += c * (reward[s, a, k] + gamma * max_q(Q, succ[s, k]))
            target = bonus + acc / total[s, a]
        else:
            k = best_slot[s, a]
            if multi[s, a]:
                k = sample_slot(s, a, counts, total, best_slot, rng.random())
            if done_m[s, a, k]:
                target = bonus + terminal_belief(s, a, k, reward, last_seen, vol, tau)
            else:
                target = bonus + reward[s, a, k] + gamma * max_q(Q, succ[s, k])
        td_update(Q, s, a, target, alpha)


# ----------------------------------------------------------------------------------------------
# Prioritised replay (replay_order = "prioritised")
# ----------------------------------------------------------------------------------------------

@njit(cache=True, inline="always")
def _pq_before(i, j, pq_pair, pq_key):
    """Whether heap entry i comes out before entry j: a larger key, or on a tie the lower pair."""
    return pq_key[i] > pq_key[j] or (pq_key[i] == pq_key[j] and pq_pair[i] < pq_pair[j])


@njit(cache=True, inline="always")
def _pq_swap(i, j, pq_pair, pq_key, pq_raw, pq_pos):
    pi, pj = pq_pair[i], pq_pair[j]
    pq_pair[i], pq_pair[j] = pj, pi
    pq_key[i], pq_key[j] = pq_key[j], pq_key[i]
    pq_raw[i], pq_raw[j] = pq_raw[j], pq_raw[i]
    pq_pos[pj] = i
    pq_pos[pi] = j


@njit(cache=True)
def _pq_up(i, pq_pair, pq_key, pq_raw, pq_pos):
    while i > 0:
        parent = (i - 1) >> 1
        if not _pq_before(i, parent, pq_pair, pq_key):
            return
        _pq_swap(i, parent, pq_pair, pq_key, pq_raw, pq_pos)
        i = parent


@njit(cache=True)
def _pq_down(i, n, pq_pair, pq_key, pq_raw, pq_pos):
    while True:
        best = i
        left = 2 * i + 1
        if left < n and _pq_before(left, best, pq_pair, pq_key):
            best = left
        if left + 1 < n and _pq_before(left + 1, best, pq_pair, pq_key):
            best = left + 1
        if best == i:
            return
        _pq_swap(i, best, pq_pair, pq_key, pq_raw, pq_pos)
        i = best


@njit(cache=True)
def pq_push(pair, raw, key, pq_pair, pq_key, pq_raw, pq_pos, pq_n):
    """Queue ``pair`` (s * 8 + a) with priority ``raw`` and heap key ``key``.

    A pair already queued keeps one entry: its priority and key become the new ones if the new
    key is larger (Sutton & Barto 2018, §8.4: the higher priority stands), else it is unchanged.
    The heap holds each pair at most once, so n_states × 8 entries always suffice.
    """
    i = pq_pos[pair]
    if i >= 0:
        if key > pq_key[i]:
            pq_key[i] = key
            pq_raw[i] = raw
            _pq_up(i, pq_pair, pq_key, pq_raw, pq_pos)
        return
    i = pq_n[0]
    pq_n[0] = i + 1
    pq_pair[i] = pair
    pq_key[i] = key
    pq_raw[i] = raw
    pq_pos[pair] = i
    _pq_up(i, pq_pair, pq_key, pq_raw, pq_pos)


@njit(cache=True)
def pq_pop(pq_pair, pq_key, pq_raw, pq_pos, pq_n):
    """Remove and return the first pair of the queue (the caller checks it is not empty)."""
    top = pq_pair[0]
    pq_pos[top] = -1
    n = pq_n[0] - 1
    pq_n[0] = n
    if n > 0:
        last = pq_pair[n]
        pq_pair[0] = last
        pq_key[0] = pq_key[n]
        pq_raw[0] = pq_raw[n]
        pq_pos[last] = 0
        _pq_down(0, n, pq_pair, pq_key, pq_raw, pq_pos)
    return top


@njit(cache=True)
def prioritise(s, a, Q, succ, counts, total, reward, done_m, pred_next, pred_reward, last_seen,
               vol, tau, gamma, theta, pq_pair, pq_key, pq_raw, pq_pos, pq_n):
    """Queue a real step's pair (s, a) for prioritised replay if its priority exceeds θ.

    The priority is |target − Q(s, a)|, the model's expected backup (:func:`model_target`)
    against the value after the real update; a collision's self-loop is the pair's outcome
    like any other. Its key is the priority itself until the next replay weighs it by nearness
    (:func:`replay_prioritised`). Called after every encoded real step (``replay_order =
    "prioritised"``), before the step's replay.
    """
    if total[s, a] == 0:
        return
    p = abs(model_target(s, a, Q, succ, counts, total, reward, done_m, pred_next, pred_reward,
                         last_seen, vol, tau, gamma) - Q[s, a])
    if p > theta:
        pq_push(s * 8 + a, p, p, pq_pair, pq_key, pq_raw, pq_pos, pq_n)


@njit(cache=True)
def nearness(ref, gamma, succ, counts, total, done_m, near, bfs):
    """Nearness γ^d of every state to ``ref``: d the fewest steps the model knows from ``ref``.

    A breadth-first search from ``ref`` over the transitions the model has seen (every outcome
    with a count, collisions and trial ends excepted); a state it cannot reach gets 0.
    Deterministic: the search's order is the action and slot order.
    """
    ns = near.shape[0]
    for i in range(ns):
        near[i] = -1.0
    near[ref] = 1.0
    head = 0
    tail = 1
    bfs[0] = ref
    while head < tail:
        s = bfs[head]
        head += 1
        w = near[s] * gamma
        for a in range(8):
            if total[s, a] == 0:
                continue
            for k in range(counts.shape[2]):
                if counts[s, a, k] > 0 and not done_m[s, a, k]:
                    s2 = succ[s, k]
                    if s2 >= 0 and near[s2] < 0.0:
                        near[s2] = w
                        bfs[tail] = s2
                        tail += 1
    for i in range(ns):
        if near[i] < 0.0:
            near[i] = 0.0


@njit(cache=True)
def replay_prioritised(n, Q, succ, counts, total, best_slot, multi, reward, done_m, pred_next,
                       pred_reward, exp_pair, n_exp, last_seen, vol, tau, alpha, gamma, full,
                       theta, use_near, ref, pq_pair, pq_key, pq_raw, pq_pos, pq_n, near, bfs,
                       rng):
    """Prioritised sweeping (Moore & Atkeson 1993; Peng & Williams 1993; Sutton & Barto 2018, §8.4).

    Up to ``n`` backups (``n_plan`` is a ceiling: the replay stops sooner when the queue is
    empty or its first key is at most θ), each of the queued pair with the largest key:

    1. pop (s, a); back it up as :func:`replay_full` (``full``) or :func:`replay` does, at α_r;
    2. for every predecessor (s̄, ā) the model has seen lead to s (an outcome slot k with
       N(s̄, ā, k) > 0 and s̄ → s through k; found through the slot of the opposite displacement,
       so no list of predecessors is kept), priority P = |target(s̄, ā) − Q(s̄, ā)| with the
       model's expected target (:func:`model_target`); queue it if P > θ.

    The key of a queued pair is P, or with ``use_near`` (``replay_nearness = "discounted"``)
    P·γ^d(s̄), d the fewest steps the model knows from ``ref`` (the rat's state; at a trial's
    end its start) to s̄ (:func:`nearness`; 0 where it knows no way): a Mattar & Daw (2018)
    flavour of need, not their gain × need. The nearness is measured once per call and every
    queued key re-weighed with it.

    News that no step brings: with volatile beliefs (``tau`` > 0) the reward belief of a
    terminal outcome drifts with the time since it was sampled (:func:`terminal_belief`), so
    before its backups each call re-measures the priority of every stored pair (``exp_pair``)
    with a terminal outcome and queues those above θ; an arm known to be empty thus becomes
    worth a backup again as uniform replay would find it. Ties of keys go to the lower pair
    index s * 8 + a; the
    generator is read only to draw one outcome of a pair with several (sample backups), as in
    :func:`replay`. The queue lives in the model's arrays (``pq_*``) and persists across calls.
    """
    if use_near:
        nearness(ref, gamma, succ, counts, total, done_m, near, bfs)
        m = pq_n[0]
        for i in range(m):
            pq_key[i] = pq_raw[i] * near[pq_pair[i] >> 3]
        for i in range((m >> 1) - 1, -1, -1):
            _pq_down(i, m, pq_pair, pq_key, pq_raw, pq_pos)
    if tau > 0.0 and vol[2] > 0.0:                     # terminal beliefs drift: re-measure
        for i in range(n_exp[0]):
            p = exp_pair[i]
            s = p >> 3
            a = p & 7
            nxt = pred_next[s, a]
            if total[s, a] == 0 or nxt >= 0:
                continue
            if nxt == -2:
                ends = False
                for k in range(counts.shape[2]):
                    if counts[s, a, k] > 0 and done_m[s, a, k]:
                        ends = True
                if not ends:
                    continue
            pb = abs(model_target(s, a, Q, succ, counts, total, reward, done_m, pred_next,
                                  pred_reward, last_seen, vol, tau, gamma) - Q[s, a])
            if pb > theta:
                key = pb * near[s] if use_near else pb
                pq_push(p, pb, key, pq_pair, pq_key, pq_raw, pq_pos, pq_n)
    for _ in range(n):
        if pq_n[0] == 0 or pq_key[0] <= theta:
            return
        p = pq_pop(pq_pair, pq_key, pq_raw, pq_pos, pq_n)
        s = p >> 3
        a = p & 7
        if total[s, a] == 0:
            continue                                   # forgotten since queued (a lesion)
        if full or not multi[s, a]:
            target = model_target(s, a, Q, succ, counts, total, reward, done_m, pred_next,
                                  pred_reward, last_seen, vol, tau, gamma)
        else:                                          # one outcome drawn from the counts
            k = sample_slot(s, a, counts, total, best_slot, rng.random())
            if done_m[s, a, k]:
                target = terminal_belief(s, a, k, reward, last_seen, vol, tau)
            else:
                target = reward[s, a, k] + gamma * max_q(Q, succ[s, k])
        td_update(Q, s, a, target, alpha)
        for k in range(9):
            sb = succ[s, 8 - k]                        # the state s is reached from through k
            if sb < 0 or succ[sb, k] != s:
                continue
            for ab in range(8):
                if counts[sb, ab, k] == 0 or done_m[sb, ab, k]:
                    continue
                pb = abs(model_target(sb, ab, Q, succ, counts, total, reward, done_m,
                                      pred_next, pred_reward, last_seen, vol, tau, gamma)
                         - Q[sb, ab])
                if pb > theta:
                    key = pb * near[sb] if use_near else pb
                    pq_push(sb * 8 + ab, pb, key, pq_pair, pq_key, pq_raw, pq_pos, pq_n)


class SweepScratch(NamedTuple):
    """The working arrays of :func:`sweep` (one set per rat and episode)."""

    cur: np.ndarray     #: int64 (8,)
    prev: np.ndarray    #: int64 (8,)
    held: np.ndarray    #: float (8,)
    acc: np.ndarray     #: float (8,)


@njit(cache=True)
def sweep_scratch():
    """A fresh :class:`SweepScratch`."""
    return SweepScratch(np.empty(8, dtype=np.int64), np.empty(8, dtype=np.int64),
                        np.empty(8), np.empty(8))


@njit(cache=True, inline="always")
def sweep(s, valid_now, V, succ, counts, total, best_slot, multi, done_m, r_hat, reward,
          last_seen, vol, st, beta, rng, sums, branch, scratch):
    """Algorithm 1's forward sweep from state ``s``.

    Parameters
    ----------
    s : int
        The current state s_t.
    valid_now : ndarray of bool, shape (8,)
        Actions choosable now (the branches).
    V : ndarray, shape (n_states, 8)
        The values the sweep accumulates: the dorsal striatum's Q, or the model's predicted
        rewards when the dorsal striatum is lesioned. Never-choosable actions hold −∞, which is
        the static action mask beyond depth 1.
    succ : ndarray of int64, shape (n_states, 9)
        State reached through each displacement slot (:attr:`GridWorld.succ`).
    counts, total, best_slot, multi, done_m, r_hat, reward, last_seen, vol
        The hippocampal model (fields of :class:`Model`; the last three are read only with
        ``terminal_model``).
    st : Settings
        The sweep reads ``mode``, ``absorbing``, ``lookahead``, ``max_depth``, ``depth_gamma``,
        ``sweep_cert_thr``, ``gate``, ``vstr_on``, ``cert_form``, ``terminal_model`` and
        ``vol_tau``, described below.
    mode : int
        How a branch predicts its successor (:data:`SUCCESSOR_MOST_PROBABLE` or sample).
    absorbing : bool
        True: a branch that ends (its predicted step ends the episode, or leads where the model
        knows nothing) keeps adding, at every further depth, the discounted value of that last
        step, so that it is compared fairly with branches still moving; False: it stops adding
        (the pitfall in which long detours out-sum the goal when values are positive).
        Ignored with ``lookahead``.
    lookahead : bool
        False (Algorithm 1): a branch accumulates the values V of its steps. True
        (``sweep_value = "lookahead"``): a branch's value is the n-step return the model
        predicts, Σ_j γ_j·r̂(s^(j−1), a_j) over its steps so far plus γ_d·V at its last step; an
        ended branch keeps its value.
    max_depth : int
        Max_depth (>= 1).
    depth_gamma : float
        γ of the depth discount γ_j = γ^(j−1).
    beta, sweep_cert_thr : float
        Softmax inverse temperature (the effective one,
        :func:`~hcvstr.ventral_striatum.effective_beta`; an argument, not ``st.beta``) and
        SweepCertThr.
    gate : bool
        Whether certainty may stop the sweep early (False: always to ``max_depth``).
    vstr_on : bool
        Whether the ventral striatum computes certainty at all (False: certainty is NaN).
    cert_form : int
        The ventral striatum's certainty form (:data:`~hcvstr.ventral_striatum.CERT_MARGIN` or
        ``CERT_ENTROPY``).
    terminal_model : bool
        False (the literal reading): a step the model predicts to end the episode is valued
        like any other, by V. True (``sweep_terminal = "model"``): by the model's belief about
        its reward (:func:`terminal_belief`, time constant ``vol_tau``), which knows after one
        visit that a site is empty.
    rng : numpy.random.Generator
        Breaks ties between equally valued actions.
    sums : ndarray of float, shape (8,)
        Output: branch sums Q_i.
    branch : ndarray of int64, shape (8, max_depth)
        Output: state of branch i after depth j+1 (-1 once the branch has stopped), i.e. the
        theta sequence of each branch.
    scratch : SweepScratch
        Working arrays, allocated once by the caller (:func:`sweep_scratch`), so that a sweep
        allocates nothing.

    Returns
    -------
    depth : int
        Depths evaluated (1 … max_depth; fewer when certain, or when no branch still moves).
    cert_first : float
        Certainty after depth 1 (NaN without ventral striatum).
    cert : float
        Certainty when the sweep stopped (NaN without ventral striatum).
    """
    mode = st.mode
    absorbing = st.absorbing
    lookahead = st.lookahead
    max_depth = st.max_depth
    depth_gamma = st.depth_gamma
    cert_form = st.cert_form
    terminal_model = st.terminal_model
    tau = st.vol_tau
    sweep_cert_thr = st.sweep_cert_thr
    gate = st.gate
    vstr_on = st.vstr_on
    cur = scratch.cur                # state each branch is at (-1: stopped)
    prev = scratch.prev              # the branch's last action (its reverse is not taken)
    held = scratch.held              # value an ended branch keeps adding (NaN: not ended)
    acc = scratch.acc                # lookahead: discounted predicted rewards along the branch
    for i in range(8):
        held[i] = np.nan
        acc[i] = 0.0
    for j in range(branch.shape[1]):
        for i in range(8):
            branch[i, j] = -1
    moving = False
    for i in range(8):
        sums[i] = 0.0
        cur[i] = -1
        if not valid_now[i]:
            continue
        k = best_slot[s, i]
        if mode == SUCCESSOR_SAMPLE and multi[s, i]:
            k = sample_slot(s, i, counts, total, best_slot, rng.random())
        v = V[s, i]
        if terminal_model and k >= 0 and done_m[s, i, k]:
            v = terminal_belief(s, i, k, reward, last_seen, vol, tau)
        sums[i] = v
        acc[i] = r_hat[s, i]
        prev[i] = i
        if k >= 0:
            branch[i, 0] = succ[s, k]
        if k >= 0 and not done_m[s, i, k]:
            cur[i] = succ[s, k]
            moving = True
        elif absorbing and not lookahead:
            held[i] = v
    cert = certainty(sums, valid_now, beta, cert_form) if vstr_on else np.nan
    cert_first = cert
    depth = 1
    discount = 1.0
    stale = False
    while depth < max_depth and moving:
        if gate and vstr_on and sweep_should_stop(cert, sweep_cert_thr):
            break
        depth += 1
        discount *= depth_gamma
        moving = False
        for i in range(8):
            if not np.isnan(held[i]):
                sums[i] += discount * held[i]          # an ended branch keeps its value
                if branch[i, depth - 2] >= 0:              # stays in the goal
                    branch[i, depth - 1] = branch[i, depth - 2]
                continue
            x = cur[i]
            if x < 0:
                continue
            rev = REVERSE[prev[i]]
            a, n_ties, best = row_greedy_ties(V, x, rev)
            if n_ties > 1:
                a = row_pick_tied(V, x, rev, best, int(rng.random() * n_ties))
            cur[i] = -1
            if a < 0:
                continue
            k = best_slot[x, a]
            if mode == SUCCESSOR_SAMPLE and multi[x, a]:
                k = sample_slot(x, a, counts, total, best_slot, rng.random())
            v = V[x, a]
            if terminal_model and k >= 0 and done_m[x, a, k]:
                v = terminal_belief(x, a, k, reward, last_seen, vol, tau)
            if lookahead:
                sums[i] = acc[i] + discount * v
                acc[i] += discount * r_hat[x, a]
            else:
                sums[i] += discount * v
            prev[i] = a
            if k >= 0:
                branch[i, depth - 1] = succ[x, k]
            if k >= 0 and not done_m[x, a, k]:
                cur[i] = succ[x, k]
                moving = True
            elif absorbing and not lookahead:
                held[i] = v                            # ends: the goal, or a state unknown
        if vstr_on:
            # the exact certainty is needed only where it may reach the threshold, and at the end
            # (the cheap bound holds for the margin form only)
            stale = not gate or (cert_form == CERT_MARGIN
                                 and certainty_bound(sums, valid_now, beta)
                                 < sweep_cert_thr - 1e-12)
            if not stale:
                cert = certainty(sums, valid_now, beta, cert_form)
    if stale:
        cert = certainty(sums, valid_now, beta, cert_form)
    return depth, cert_first, cert


# ----------------------------------------------------------------------------------------------
# The hippocampus object
# ----------------------------------------------------------------------------------------------

class Hippocampus:
    """Place-cell map, learned transition model and experience store of one rat.

    Parameters
    ----------
    world : GridWorld
        The maze whose free cells are the place cells.
    place_field_sigma : float, default=1.0
        Width of each place cell's Gaussian field (cells), read only by the readout
        :meth:`activity` (the rat's decisions never read place-cell activity: no run depends
        on it, so it is not an :class:`~hcvstr.params.AgentParams` parameter).
    silenced : ndarray of bool, shape (n_cells,), optional
        Place cells silenced by a lesion.
    model_memory : int, default=0
        M, the counts' memory (``AgentParams.model_memory``; 0: unbounded counts, see
        :func:`forget`).

    Attributes
    ----------
    counts : ndarray of int32, shape (n_states, 8, 9)
        N(s, a, k): times action a in state s led to displacement slot k.
    total : ndarray of int32, shape (n_states, 8)
        N(s, a) = Σ_k N(s, a, k).
    best_slot : ndarray of int64, shape (n_states, 8)
        Most probable slot of (s, a); -1 if never tried.
    multi : ndarray of bool, shape (n_states, 8)
        Whether (s, a) has been seen with more than one outcome (never in a static maze). Derived
        from ``counts`` but small enough to stay in cache: the replay and the sweep read it
        instead of the counts (11 % faster Dyna-Q).
    reward : ndarray of float64, shape (n_states, 8, 9)
        Last reward observed for each outcome.
    done : ndarray of bool, shape (n_states, 8, 9)
        Whether that outcome ended the episode.
    r_hat : ndarray of float64, shape (n_states, 8)
        The model's expected one-step reward Σ_k P(k|s,a)·R(s,a,k) (0 until tried; −∞ for
        never-choosable actions).
    exp_pair : ndarray of int64, shape (n_states * 8,)
        The experience store: the first ``n_experienced`` entries are the experienced pairs,
        encoded ``s * 8 + a`` (with Dyna-Q+ also the untried actions of visited states).
    alive_cell : ndarray of bool, shape (n_cells,)
        Place cells that are not silenced.
    last_seen : ndarray of float64, shape (n_states, 8)
        The rat's clock (real steps) when (s, a) was last sampled (volatility).
    vol : ndarray of float64, shape (3,)
        The clock, the running mean reward of terminal outcomes m̄_T, and how many terminal
        outcomes were met (see :func:`volatility_update`).
    pred_next, pred_reward : ndarray, shape (n_states, 8)
        A compact copy of each pair's most probable outcome, which the replay reads
        (:func:`predict`): its state (−1: it ends the episode; −2: several outcomes seen) and
        its last reward. Derived from the arrays above (measured: Dyna-Q 1.6× faster than reading
        the full model, the sweep presets 1.1–1.35×).
    pq_pair, pq_key, pq_raw, pq_pos, pq_n : ndarray
        Prioritised replay's queue (``replay_order = "prioritised"``): a binary max-heap of at
        most one entry per (s, a), its first ``pq_n[0]`` entries the pairs ``s * 8 + a``, their
        keys and priorities; ``pq_pos`` each pair's place in the heap (-1: not queued). Empty
        and unused under uniform replay (:func:`replay_prioritised`): one element each unless
        ``replay_queue``.
    near, bfs : ndarray, shape (n_states,)
        Scratch of the nearness γ^d to the rat (``replay_nearness = "discounted"``,
        :func:`nearness`); one element each unless ``replay_queue``.

    The keyword ``replay_queue`` (default False) allocates the queue and the nearness scratch
    at full size, for a rat whose ``replay_order`` is ``"prioritised"``: 272 bytes a state that
    every other rat would carry unused (a fifth of the model's memory).
    """

    def __init__(self, world: GridWorld, *, place_field_sigma: float = 1.0,
                 silenced: np.ndarray | None = None, model_memory: int = 0,
                 replay_queue: bool = False):
        ensure_fresh()        # before any compiled model function runs: no stale cached code
        self.world = world
        self.place_field_sigma = float(place_field_sigma)
        self.model_memory = int(model_memory)
        ns = world.n_states
        self.counts = np.zeros((ns, 8, 9), dtype=np.int32)
        self.total = np.zeros((ns, 8), dtype=np.int32)
        self.best_slot = np.full((ns, 8), -1, dtype=np.int64)
        self.multi = np.zeros((ns, 8), dtype=np.bool_)
        self.reward = np.zeros((ns, 8, 9), dtype=np.float64)
        self.done = np.zeros((ns, 8, 9), dtype=np.bool_)
        self.r_hat = initial_values(world.choosable)
        self.exp_pair = np.zeros(ns * 8, dtype=np.int64)
        self.n_exp = np.zeros(1, dtype=np.int64)
        self.alive_cell = np.ones(world.n_cells, dtype=np.bool_)
        self.last_seen = np.zeros((ns, 8), dtype=np.float64)
        self.vol = np.zeros(3, dtype=np.float64)
        self.pred_next = np.full((ns, 8), -1, dtype=np.int64)
        self.pred_reward = np.zeros((ns, 8), dtype=np.float64)
        nq, nn = (ns * 8, ns) if replay_queue else (1, 1)   # only prioritised replay reads them
        self.pq_pair = np.zeros(nq, dtype=np.int64)
        self.pq_key = np.zeros(nq, dtype=np.float64)
        self.pq_raw = np.zeros(nq, dtype=np.float64)
        self.pq_pos = np.full(nq, -1, dtype=np.int64)
        self.pq_n = np.zeros(1, dtype=np.int64)
        self.near = np.zeros(nn, dtype=np.float64)
        self.bfs = np.zeros(nn, dtype=np.int64)
        if silenced is not None:
            self.alive_cell[np.asarray(silenced, dtype=bool)] = False

    def silence(self, cells: np.ndarray, *, keep_untried: bool = False) -> None:
        """Silence place cells now (a lesion that begins after training), forgetting what they held.

        From now on no transition from or into a silenced cell is encoded (as for a lesion from
        the start), and the model forgets every outcome it had learned from or into one: its
        counts, last reward and terminal flag; (s, a) pairs left without outcome become untried
        (``best_slot`` -1, r̂ 0, out of the experience store, whose other entries keep their
        order). So the model is what a rat lesioned from the start would have encoded of the
        same experience. The most probable outcome of a pair that keeps several is recomputed
        from its counts (ties: the lowest slot).

        Parameters
        ----------
        cells : ndarray of bool, shape (n_cells,)
            The place cells to silence (cells already silent stay so).
        keep_untried : bool, default=False
            The store also holds the untried actions of every visited state (Dyna-Q+,
            :func:`store_untried`): a state that keeps an outcome keeps all its entries, tried
            or not, and a state left without any outcome leaves the store entirely, as for a
            rat lesioned from the start.
        """
        w = self.world
        cells = np.asarray(cells, dtype=bool)
        self.alive_cell[cells] = False
        alive_state = np.tile(self.alive_cell, w.n_contexts)
        nxt_alive = np.where(w.succ >= 0, alive_state[np.maximum(w.succ, 0)], False)  # (ns, 9)
        lost = (self.counts > 0) & ~(alive_state[:, None, None] & nxt_alive[:, None, :])
        for s, a in zip(*np.nonzero(lost.any(axis=2)), strict=True):   # as encode() would have
            self.counts[s, a, lost[s, a]] = 0
            self.reward[s, a, lost[s, a]] = 0.0
            self.done[s, a, lost[s, a]] = False
            kept = np.flatnonzero(self.counts[s, a] > 0)
            self.total[s, a] = int(self.counts[s, a].sum())
            self.multi[s, a] = kept.size > 1
            if kept.size == 0:
                self.best_slot[s, a] = -1
                self.r_hat[s, a] = 0.0
                continue
            self.best_slot[s, a] = int(kept[np.argmax(self.counts[s, a, kept])])
            if kept.size == 1:
                self.r_hat[s, a] = self.reward[s, a, kept[0]]
            else:
                acc = 0.0
                for k in kept:
                    acc += self.counts[s, a, k] * self.reward[s, a, k]
                self.r_hat[s, a] = acc / self.total[s, a]
            predict(s, a, w.succ, self.best_slot, self.multi, self.reward, self.done,
                    self.pred_next, self.pred_reward)
        pairs = self.exp_pair[:self.n_exp[0]]
        kept = (self.total > 0).reshape(-1)[pairs]
        if keep_untried:
            kept |= (self.total > 0).any(axis=1)[pairs >> 3]
        keep = pairs[kept]
        self.exp_pair[:] = 0
        self.exp_pair[:keep.size] = keep
        self.n_exp[0] = keep.size

    @property
    def model(self) -> Model:
        """The learned state as one :class:`Model` (the arrays themselves, not copies)."""
        return Model(self.counts, self.total, self.best_slot, self.multi, self.reward, self.done,
                     self.r_hat, self.exp_pair, self.n_exp, self.alive_cell, self.last_seen,
                     self.vol, self.pred_next, self.pred_reward, self.pq_pair, self.pq_key,
                     self.pq_raw, self.pq_pos, self.pq_n, self.near, self.bfs)

    @property
    def n_experienced(self) -> int:
        """Number of distinct (s, a) pairs in the store (with Dyna-Q+, untried ones too).

        The experienced pairs; with Dyna-Q+ also the untried actions of every visited state
        (:func:`store_untried`).
        """
        return int(self.n_exp[0])

    # -- the model -------------------------------------------------------------------------------
    def observe(self, s: int, a: int, s_next: int, r: float, done: bool) -> None:
        """Encode one transition (a Python-level entry point; the episode loop is compiled)."""
        w = self.world
        k = int(np.nonzero(w.succ[s] == s_next)[0][0])
        encoded = encode(s, a, k, float(r), bool(done), s % w.n_cells, s_next % w.n_cells,
                         self.counts, self.total, self.best_slot, self.multi, self.reward,
                         self.done, self.r_hat, self.exp_pair, self.n_exp, self.alive_cell)
        if encoded and self.model_memory > 0:
            forget(s, a, k, self.counts, self.total, self.best_slot, self.multi, self.reward,
                   self.r_hat, self.model_memory)
        if encoded:
            predict(s, a, w.succ, self.best_slot, self.multi, self.reward, self.done,
                    self.pred_next, self.pred_reward)

    def transition_probabilities(self, s: int, a: int) -> dict[int, float]:
        """P(s'|s,a) from the counts, as ``{s': p}`` (empty if (s, a) was never tried)."""
        n = self.total[s, a]
        if n == 0:
            return {}
        return {int(self.world.succ[s, k]): float(self.counts[s, a, k] / n)
                for k in range(9) if self.counts[s, a, k] > 0}

    def predicted_table(self) -> np.ndarray:
        """Most probable successor of every (s, a), shape (n_states, 8); -1 where untried."""
        k = self.best_slot
        rows = np.arange(self.world.n_states)[:, None]
        return np.where(k >= 0, self.world.succ[rows, np.maximum(k, 0)], -1)

    def model_accuracy(self) -> float:
        """Fraction of the experienced choosable (s, a) whose predicted successor is the true one.

        Compares :meth:`predicted_table` with :meth:`GridWorld.transition_table` (static world).
        """
        true_next, _ = self.world.transition_table()
        pred = self.predicted_table()
        tried = (pred >= 0) & (true_next >= 0)
        return float(np.mean(pred[tried] == true_next[tried])) if tried.any() else float("nan")

    # -- place cells -----------------------------------------------------------------------------
    def activity(self, cells) -> np.ndarray:
        """Population activity of the place cells for each position in ``cells``.

        Parameters
        ----------
        cells : int or sequence of int
            Cell indices (e.g. a theta sequence); -1 entries give an all-zero row.

        Returns
        -------
        ndarray, shape (len(cells), n_cells)
            exp(−|x_i − x|² / (2σ_pf²)) for each place cell i; silenced cells are 0.
        """
        w = self.world
        cells = np.atleast_1d(np.asarray(cells, dtype=np.int64))
        ok = cells >= 0
        cx = np.where(ok, w.cell_x[np.maximum(cells, 0)], 0)[:, None]
        cy = np.where(ok, w.cell_y[np.maximum(cells, 0)], 0)[:, None]
        d2 = (w.cell_x[None, :] - cx) ** 2 + (w.cell_y[None, :] - cy) ** 2
        act = np.exp(-d2 / (2.0 * self.place_field_sigma ** 2))
        act *= self.alive_cell[None, :]
        act[~ok] = 0.0
        return act

    def decode(self, activity: np.ndarray) -> np.ndarray:
        """Decode positions from population activity (activity-weighted mean of the fields).

        Returns ``(x, y)`` per row, shape (n, 2); NaN where the activity is all zero.
        """
        act = np.atleast_2d(np.asarray(activity, dtype=float))
        tot = act.sum(axis=1, keepdims=True)
        with np.errstate(invalid="ignore", divide="ignore"):
            xy = np.stack([act @ self.world.cell_x, act @ self.world.cell_y], axis=1) / tot
        return xy

    # -- the sweep (Python entry point) ------------------------------------------------------------
    def sweep(self, s: int, V: np.ndarray, params: AgentParams | None = None, *,
              beta: float | None = None, gate: bool = True, vstr_on: bool = True,
              valid_now: np.ndarray | None = None, rng: np.random.Generator | None = None,
              **changes: Any):
        """Run one forward sweep from state ``s`` as a rat with ``params`` would (:func:`sweep`).

        Parameters
        ----------
        s : int
            The state the sweep starts from.
        V : ndarray, shape (n_states, 8)
            The values the sweep reads (a rat's Q).
        params : AgentParams, optional
            The rat's parameters (default ``AgentParams()``, the rat's defaults): the sweep reads
            ``max_depth``, ``sweep_gamma`` (or ``gamma``), ``sweep_cert_thr``,
            ``sweep_successor``, ``sweep_branch_end``, ``sweep_value``, ``certainty_form``,
            ``sweep_terminal`` and ``volatility_tau`` (:func:`sweep_settings`).
        beta : float, optional
            The inverse temperature as the sweep uses it (a rat passes its effective β,
            :func:`~hcvstr.ventral_striatum.effective_beta`); default ``params.beta``.
        gate : bool, default=True
            Whether certainty may stop the sweep (``vte-dyna-q``; False: ``vte-no-certainty``).
        vstr_on : bool, default=True
            Whether the ventral striatum computes certainty (False: a lesion).
        valid_now : ndarray of bool, shape (8,), optional
            The actions choosable now (default: those of the static maze).
        rng : numpy.random.Generator, optional
            Breaks ties (and draws successors with ``sweep_successor = "sample"``).
        **changes
            :class:`~hcvstr.params.AgentParams` fields that override ``params``'s, e.g.
            ``max_depth=3, sweep_value="q-sum"``.

        Returns
        -------
        dict
            ``sums`` (8,), ``branch`` (8, max_depth) states, ``depth``, ``cert_first``, ``cert``.
        """
        p = AgentParams() if params is None else params
        if changes:
            p = dataclasses.replace(p, **changes)
        beta = p.beta if beta is None else float(beta)
        rng = np.random.default_rng(0) if rng is None else rng
        w = self.world
        if valid_now is None:
            valid_now = w.choosable[s].copy()
        st = sweep_settings(p, beta=beta, gate=gate, vstr_on=vstr_on)
        sums = np.zeros(8)
        branch = np.full((8, st.max_depth), -1, dtype=np.int64)
        depth, c1, c = sweep(s, np.asarray(valid_now, dtype=np.bool_), V, w.succ, self.counts,
                             self.total, self.best_slot, self.multi, self.done, self.r_hat,
                             self.reward, self.last_seen, self.vol, st, float(beta), rng, sums,
                             branch, sweep_scratch())
        return dict(sums=sums, branch=branch, depth=int(depth), cert_first=float(c1),
                    cert=float(c))



def sweep_settings(params: AgentParams, *, beta: float, gate: bool, vstr_on: bool) -> Settings:
    """The :class:`~hcvstr.params.Settings` a lone sweep reads, from a rat's parameters.

    The fields the sweep reads are those :meth:`hcvstr.rat.Rat._settings` gives a sweeping rat
    with the same parameters (``tests/test_readers.py`` checks it); the others are neutral.
    """
    p = params
    return Settings(rule=0, sweeping=True, gate=bool(gate), vstr_on=bool(vstr_on), learn_q=True,
                    mode=SUCCESSOR_SAMPLE if p.sweep_successor == "sample"
                    else SUCCESSOR_MOST_PROBABLE,
                    absorbing=p.sweep_branch_end == "absorbing",
                    lookahead=p.sweep_value == "lookahead", max_depth=int(max(1, p.max_depth)),
                    alpha=0.0, gamma=0.0, depth_gamma=float(p.depth_gamma), beta=float(beta),
                    sweep_cert_thr=float(p.sweep_cert_thr), n_plan=0, plan_per_step=False,
                    plan_per_episode=False, plan_after_goal=False,
                    cert_form=CERT_ENTROPY if p.certainty_form == "entropy" else CERT_MARGIN,
                    beta_td=False, scale_rate=0.0, scale_floor=0.0,
                    terminal_model=p.sweep_terminal == "model",
                    volatile=float(p.volatility_tau) > 0.0, vol_tau=float(p.volatility_tau),
                    full_backup=False, replay_alpha=0.0, read_sweep=True, certain_greedy=True,
                    vte_sweep=False)
