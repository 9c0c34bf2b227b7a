"""Sutton & Barto's tabular Dyna-Q, written from the book alone, for checking hcvstr's preset.

Sutton & Barto (2018), *Reinforcement Learning: An Introduction*, 2nd ed., §8.2, the box
"Tabular Dyna-Q": for every real step

(a) S ← current (nonterminal) state; (b) A ← ε-greedy(S, Q);
(c) take action A; observe the reward R and the state S';
(d) Q(S, A) ← Q(S, A) + α[R + γ max_a Q(S', a) − Q(S, A)];
(e) Model(S, A) ← R, S' (the last outcome: a deterministic environment is assumed);
(f) n times: a previously observed (S, A) at random, R, S' ← Model(S, A), and the update (d).

A grid maze of the book's kind (§8.2–8.3): four moves N, E, S, W, a move into a wall or off the
grid leaves the agent where it is, the goal ends the episode. The rewards are parameters (the
book's: 1 at the goal, 0 otherwise). A terminal S' has no successor values (max_a Q = 0).

Nothing here is imported from hcvstr: the maze is parsed from its text, the values and the model
are dictionaries. To be comparable draw for draw with a generator shared by both, the random
choices are made in one fixed order with ``rng.random()`` only:

- ε-greedy: one draw ``u < ε`` to explore (none when ε = 0), then one draw for the action among
  the four (in the order N, E, S, W); else the greedy action, ties broken by one draw among the
  tied actions (in that order), no draw without a tie;
- (f): one draw picks a previously observed (S, A) *pair* uniformly, pairs kept in the order
  first observed. The book's pseudocode picks a state, then an action taken there; the two are
  the same distribution only when every visited state has had equally many actions tried. This
  is the reading hcvstr implements (uniform over observed pairs).

**Dyna-Q+** (§8.3, ``kappa`` given): in planning the modelled reward gains κ√τ, τ the real
time steps since (S, A) was last tried (0 right after trying it); actions never tried from a
visited state are planned too, as leading back to S with reward 0 (the book's footnote), τ
counted from the first step. The pairs planned are those of every visited state, the untried
ones included: a state's first tried action, then its others in the order N, E, S, W (one
fixed order; the book does not say), each once.
"""

from __future__ import annotations

import math

MOVES = ((0, -1), (1, 0), (0, 1), (-1, 0))     # N, E, S, W


def parse(layout: str) -> tuple[set[tuple[int, int]], tuple[int, int], dict[str, tuple[int, int]]]:
    """Open cells, the start ``S`` and the lettered places of a ``#``/``.`` maze text."""
    rows = [r for r in layout.strip("\n").split("\n")]
    free, places, start = set(), {}, None
    for y, row in enumerate(rows):
        for x, ch in enumerate(row):
            if ch == "#":
                continue
            free.add((x, y))
            if ch == "S":
                start = (x, y)
            elif ch.isalpha():
                places[ch] = (x, y)
    return free, start, places


class TabularDynaQ:
    """One tabular Dyna-Q (§8.2) or, with ``kappa``, Dyna-Q+ (§8.3) agent in a grid maze.

    Parameters
    ----------
    alpha, gamma, epsilon : float
        Step size, discount, exploration probability.
    n : int
        Planning updates per real step.
    kappa : float, optional
        Dyna-Q+'s bonus κ (reward per √step); None: Dyna-Q.
    rng : numpy.random.Generator
        Every random choice (see the module's docstring for their order).
    """

    def __init__(self, *, alpha: float, gamma: float, epsilon: float, n: int, rng,
                 kappa: float | None = None):
        self.alpha, self.gamma, self.epsilon, self.n, self.rng = alpha, gamma, epsilon, n, rng
        self.kappa = kappa                   # None: Dyna-Q; a number: Dyna-Q+'s κ
        self.Q: dict[tuple[tuple[int, int], int], float] = {}
        self.model: dict[tuple[tuple[int, int], int], tuple[float, tuple[int, int], bool]] = {}
        self.observed: list[tuple[tuple[int, int], int]] = []
        self.last_tried: dict[tuple[tuple[int, int], int], float] = {}
        self.t = 0                           # real time steps taken before this one

    def q(self, s, a) -> float:
        return self.Q.get((s, a), 0.0)

    def max_q(self, s) -> float:
        return max(self.q(s, a) for a in range(4))

    def act(self, s) -> int:
        rng = self.rng
        if self.epsilon > 0.0 and rng.random() < self.epsilon:
            return int(rng.random() * 4)
        best = self.max_q(s)
        tied = [a for a in range(4) if self.q(s, a) == best]
        return tied[int(rng.random() * len(tied))] if len(tied) > 1 else tied[0]

    def update(self, s, a, r, s2, done) -> None:
        target = r if done else r + self.gamma * self.max_q(s2)
        q = self.q(s, a)
        self.Q[(s, a)] = q + self.alpha * (target - q)

    def episode(self, free, start, goal, *, r_goal: float, r_step: float, r_wall: float,
                max_steps: int) -> tuple[int, bool]:
        """One episode from ``start`` until ``goal`` or ``max_steps``: (steps, reached)."""
        s = start
        for t in range(max_steps):
            a = self.act(s)
            dx, dy = MOVES[a]
            nxt = (s[0] + dx, s[1] + dy)
            if nxt in free:
                s2, done = nxt, nxt == goal
                r = r_goal if done else r_step
            else:
                s2, done, r = s, False, r_wall
            self.update(s, a, r, s2, done)                            # (d)
            if self.kappa is None:
                if (s, a) not in self.model:
                    self.observed.append((s, a))
            elif not any((s, b) in self.model for b in range(4)):    # Dyna-Q+: a new state
                self.observed += [(s, a)] + [(s, b) for b in range(4) if b != a]
            self.model[(s, a)] = (r, s2, done)                        # (e)
            self.last_tried[(s, a)] = float(self.t)
            for _ in range(self.n):                                   # (f)
                ps, pa = self.observed[int(self.rng.random() * len(self.observed))]
                if self.kappa is None:
                    pr, ps2, pdone = self.model[(ps, pa)]
                    self.update(ps, pa, pr, ps2, pdone)
                    continue
                tau = float(self.t) - self.last_tried.get((ps, pa), 0.0)
                bonus = self.kappa * math.sqrt(max(tau, 0.0))
                if (ps, pa) in self.model:
                    pr, ps2, pdone = self.model[(ps, pa)]
                    target = bonus + pr if pdone else bonus + pr + self.gamma * self.max_q(ps2)
                else:                                                 # untried: back to S, 0
                    target = bonus + self.gamma * self.max_q(ps)
                q = self.q(ps, pa)
                self.Q[(ps, pa)] = q + self.alpha * (target - q)
            self.t += 1
            if done:
                return t + 1, True
            s = s2
        return max_steps, False
