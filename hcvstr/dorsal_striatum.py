"""Dorsal striatum: habit action values Q(s, a), their temporal-difference rules, action choice.

The Q table is an array of shape (n_states, 8). Three update rules (Huang et al. 2024, §2.3 and
§3.2.3) share one step, ``Q(s,a) ← Q(s,a) + α·(target − Q(s,a))``:

- Q-learning: ``target = r + γ·max_a' Q(s', a')``;
- SARSA: ``target = r + γ·Q(s', a')`` with a' the action actually chosen next;
- model-based (the paper's): ``target = r + γ·Σ_s' P(s'|s,a)·max_a' Q(s', a')``, the expectation
  taken over the hippocampal model (:func:`expected_max_next`, read from the hippocampus's
  :class:`~hcvstr.hippocampus.Model`).

SARSA's update waits for the next action: :func:`learn` reports it deferred and
:func:`complete_sarsa` applies it once that action is chosen.

Maxima run over *choosable* actions only: an action that is never choosable in a state (a
diagonal that would cut an obstacle's corner) is not an action there, and its entry holds −∞ so
that it can neither inflate a maximum nor be chosen (a 0 there would beat every real move when
moves cost). Terminal next states contribute 0.

Action choice (Algorithm 1, lines 25–32, :func:`choose`): when the ventral striatum reports the
sweep certain, the best branch's first action; otherwise the improved ε-greedy with the linearly
decaying schedule ``ε_k = ε_0 − (ε_0 − ε_f)·k/K``. The greedy action breaks ties at random (from
the rat's generator: with all-zero values an argmax that always takes the first index never
explores its way to the goal).
"""

from __future__ import annotations

# framework
import numpy as np
from numba import njit

__all__ = [
    "RULE_Q",
    "RULE_SARSA",
    "RULE_EXPECTED",
    "choose",
    "complete_sarsa",
    "learn_model_based",
    "uses_model_backup",
    "epsilon_at",
    "expected_max_next",
    "initial_values",
    "max_q",
    "td_update",
    "learn",
    "greedy_ties",
    "pick_tied",
    "row_greedy_ties",
    "row_pick_tied",
    "argmax_random",
    "epsilon_greedy",
]

#: Update rule codes used by the compiled episode loop.
RULE_Q, RULE_SARSA, RULE_EXPECTED = 0, 1, 2


def epsilon_at(k: int, n_episodes: int, epsilon_start: float, epsilon_final: float) -> float:
    """The improved ε-greedy schedule: ε_k = ε_0 − (ε_0 − ε_f)·k/K.

    Parameters
    ----------
    k : int
        Episode index, 0-based.
    n_episodes : int
        K, the number of episodes of the whole run (all phases).
    epsilon_start, epsilon_final : float
        ε_0 and ε_f.

    Examples
    --------
    >>> epsilon_at(0, 100, 0.5, 0.01), epsilon_at(50, 100, 0.5, 0.01)
    (0.5, 0.255)
    """
    if n_episodes <= 0:
        return float(epsilon_start)
    return float(epsilon_start - (epsilon_start - epsilon_final) * k / n_episodes)


def initial_values(choosable: np.ndarray) -> np.ndarray:
    """Zeros, with −∞ where an action is never choosable (same shape as ``choosable``)."""
    return np.where(choosable, 0.0, -np.inf)


@njit(cache=True, inline="always")
def max_q(Q, s):
    """max_a Q[s, a] (never-choosable actions hold −∞, so they never win).

    Rows have the 8 moves' columns; the literal bound lets the compiler unroll the loop.
    """
    m = Q[s, 0]
    for a in range(1, 8):
        if Q[s, a] > m:
            m = Q[s, a]
    return m


@njit(cache=True, inline="always")
def td_update(Q, s, a, target, alpha):
    """Q[s, a] += α·(target − Q[s, a]); returns the TD error."""
    delta = target - Q[s, a]
    Q[s, a] += alpha * delta
    return delta


@njit(cache=True, inline="always")
def expected_max_next(s, a, counts, total, best_slot, multi, done_m, succ, Q):
    """Σ_k P(k|s,a)·max_a' Q(s'_k, a'), terminal outcomes counting 0 (the model-based backup).

    P comes from the hippocampal model's counts (:class:`~hcvstr.hippocampus.Model`).
    """
    if not multi[s, a]:  # a single outcome (always so in a static maze)
        b = best_slot[s, a]
        return 0.0 if done_m[s, a, b] else max_q(Q, succ[s, b])
    n = total[s, a]
    acc = 0.0
    for k in range(counts.shape[2]):
        c = counts[s, a, k]
        if c > 0 and not done_m[s, a, k]:
            acc += c * max_q(Q, succ[s, k])
    return acc / n


@njit(cache=True, inline="always")
def uses_model_backup(s, a, multi, st):
    """Whether the real step (s, a) is learnt by :func:`learn_model_based`, not :func:`learn`.

    So under the model-based rule (``RULE_EXPECTED``) where the hippocampal model has seen more
    than one outcome of (s, a); with a single outcome seen the model-based backup equals the
    sample backup of :func:`learn`, which is used.
    """
    return st.rule == RULE_EXPECTED and multi[s, a]


@njit(cache=True, inline="always")
def learn(Q, s, a, r, done, s2, st):
    """The sample TD update of one real step (s, a, r, s'); returns ``(deferred, δ)``.

    - SARSA (``st.rule``), s' not terminal: deferred, the target needs the next action
      (:func:`complete_sarsa`);
    - otherwise ``r`` at a terminal s', else ``r + γ·max_a' Q(s', a')``.

    Where :func:`uses_model_backup` says so, :func:`learn_model_based` is used instead. ``st`` is
    the :class:`~hcvstr.params.Settings` (``rule``, ``alpha``, ``gamma``). Only ``Q`` is an array
    argument: in numba's hot loop each array passed into a branching inlined helper costs
    reference counting. δ is the TD error of the update (0.0 when deferred); the ventral
    striatum's running scale reads it (:func:`~hcvstr.ventral_striatum.scale_update`).
    """
    defer = st.rule == RULE_SARSA and not done
    delta = 0.0
    if not defer:
        delta = td_update(Q, s, a, r if done else r + st.gamma * max_q(Q, s2), st.alpha)
    return defer, delta


@njit(cache=True, inline="always")
def learn_model_based(Q, s, a, r, succ, counts, total, best_slot, multi, done_m, st):
    """The model-based TD update ``r + γ·Σ_s' P(s'|s,a)·max_a' Q(s', a')`` of one real step.

    ``counts, total, best_slot, multi, done_m`` are the hippocampal model's (fields of
    :class:`~hcvstr.hippocampus.Model`). Returns the TD error δ.
    """
    target = r + st.gamma * expected_max_next(s, a, counts, total, best_slot, multi, done_m,
                                              succ, Q)
    return td_update(Q, s, a, target, st.alpha)


@njit(cache=True, inline="always")
def complete_sarsa(Q, s, a, r, s2, a2, st):
    """SARSA's deferred update of (s, a, r) once the next action a' at s' is chosen; returns δ."""
    return td_update(Q, s, a, r + st.gamma * Q[s2, a2], st.alpha)


@njit(cache=True, inline="always")
def greedy_ties(values, valid):
    """First index of the largest valid entry, how many valid entries tie for it, and its value.

    ``values`` and ``valid`` have one entry per move (8: a literal loop bound, unrolled).

    Returns ``(index, n_ties, best)``; ``(-1, 0, -inf)`` if nothing is valid. Ties are broken by
    :func:`pick_tied` with a uniform draw made by the caller, so the helpers stay free of the
    generator (passing a Generator into helpers in the hot loop costs reference counting).
    """
    best = -np.inf
    arg = -1
    n = 0
    for i in range(8):
        if not valid[i]:
            continue
        v = values[i]
        if arg < 0 or v > best:
            best = v
            arg = i
            n = 1
        elif v == best:
            n += 1
    return arg, n, best


@njit(cache=True, inline="always")
def pick_tied(values, valid, best, j):
    """The j-th (0-based) valid index whose value equals ``best``."""
    for i in range(8):
        if valid[i] and values[i] == best:
            if j == 0:
                return i
            j -= 1
    return -1


@njit(cache=True, inline="always")
def row_greedy_ties(V, s, exclude):
    """:func:`greedy_ties` over row s of V, skipping one action (-1: none) and −∞ entries.

    Rows have the 8 moves' columns (a literal bound: the compiler unrolls the loop).
    """
    best = -np.inf
    arg = -1
    n = 0
    for a in range(8):
        v = V[s, a]
        if a == exclude or v == -np.inf:
            continue
        if arg < 0 or v > best:
            best = v
            arg = a
            n = 1
        elif v == best:
            n += 1
    return arg, n, best


@njit(cache=True, inline="always")
def row_pick_tied(V, s, exclude, best, j):
    """The j-th action of row s (skipping ``exclude``) whose value equals ``best``."""
    for a in range(8):
        if a != exclude and V[s, a] == best:
            if j == 0:
                return a
            j -= 1
    return -1


@njit(cache=True, inline="always")
def argmax_random(values, valid, rng):
    """Index of the largest valid entry, ties broken uniformly at random; -1 if none is valid."""
    arg, n, best = greedy_ties(values, valid)
    if n > 1:
        arg = pick_tied(values, valid, best, int(rng.random() * n))
    return arg


@njit(cache=True, inline="always")
def epsilon_greedy(values, valid, epsilon, rng):
    """With probability ε a uniformly random valid index, otherwise :func:`argmax_random`."""
    if epsilon > 0.0 and rng.random() < epsilon:
        n = 0
        for i in range(8):
            if valid[i]:
                n += 1
        pick = int(rng.random() * n)
        for i in range(8):
            if valid[i]:
                if pick == 0:
                    return i
                pick -= 1
    return argmax_random(values, valid, rng)


@njit(cache=True, inline="always")
def choose(values, valid, certain, epsilon, rng):
    """The decision rule (Algorithm 1, lines 25–32): commit, or the improved ε-greedy.

    ``certain`` is the ventral striatum's verdict on the sweep
    (:func:`~hcvstr.ventral_striatum.commits`): then the best branch's first action
    (:func:`argmax_random`); otherwise :func:`epsilon_greedy` on the same values.

    Written out flat (the same draws as :func:`epsilon_greedy` and :func:`argmax_random`): each
    nested inlined helper would bind the arrays again, a reference count per array and call in
    the compiled loop.
    """
    if not certain and epsilon > 0.0 and rng.random() < epsilon:
        n = 0
        for i in range(8):
            if valid[i]:
                n += 1
        pick = int(rng.random() * n)
        for i in range(8):
            if valid[i]:
                if pick == 0:
                    return i
                pick -= 1
    best = -np.inf
    arg = -1
    n = 0
    for i in range(8):
        if not valid[i]:
            continue
        v = values[i]
        if arg < 0 or v > best:
            best = v
            arg = i
            n = 1
        elif v == best:
            n += 1
    if n > 1:
        j = int(rng.random() * n)
        for i in range(8):
            if valid[i] and values[i] == best:
                if j == 0:
                    return i
                j -= 1
        return -1
    return arg
