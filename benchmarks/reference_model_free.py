"""A minimal reference implementation of hcvstr's SARSA, Q-learning and Dyna-Q, for speed checks.

The speed target: the model-free presets run within 1.5× (Dyna-Q: 1.1×) of a minimal
implementation of *the same work*. This module is that implementation, written from hcvstr's
documented rules only (``docs/model.md``) and kept deliberately plain: one compiled function per
block of episodes, the world rules inlined (8 moves, the static corner rule, collisions, the
potential-based or Gaussian reward), ε-greedy with hcvstr's tie-breaking and its order of
generator draws, SARSA's deferred update, and textbook Dyna-Q replay through a deterministic
one-outcome model with hcvstr's default terminal beliefs (volatility) and full backups.

It records nothing hcvstr's runs do not need to be compared (no certainty, no events, no
hippocampal counts), and supports static mazes only (no moving obstacles: a deterministic
world, in which hcvstr's count model never sees a second outcome). ``tests`` of the benchmark
check that it reproduces hcvstr bit for bit: every per-episode series and the final Q table
(``benchmarks/bench_agents.py --check``).

Usage::

    from benchmarks.reference_model_free import ReferenceAgent
    ref = ReferenceAgent(world, "sarsa", AgentParams(), rng=np.random.default_rng(0))
    out = ref.run(["G"] * 50, epsilons=[0.1] * 50)    # dict of per-episode arrays
"""

from __future__ import annotations

import numpy as np
from numba import njit

from hcvstr.params import AgentParams
from hcvstr.worlds import GridWorld

__all__ = ["ReferenceAgent", "ref_block"]

_DX = np.array([0, 1, 1, 1, 0, -1, -1, -1], dtype=np.int64)
_DY = np.array([-1, -1, 0, 1, 1, 1, 0, -1], dtype=np.int64)
SARSA, QLEARN, DYNA = 0, 1, 2


@njit(cache=True)
def _greedy(Q, s, valid, rng):
    """argmax over the valid actions, ties broken uniformly with one draw (hcvstr's order)."""
    best = -np.inf
    arg = -1
    n = 0
    for i in range(8):
        if valid[s, i]:
            v = Q[s, i]
            if arg < 0 or v > best:
                best = v
                arg = i
                n = 1
            elif v == best:
                n += 1
    if n > 1:
        j = int(rng.random() * n)
        for i in range(8):
            if valid[s, i] and Q[s, i] == best:
                if j == 0:
                    return i
                j -= 1
    return arg


@njit(cache=True)
def _act(Q, s, valid, epsilon, rng):
    """ε-greedy: one draw for exploring, one for the random action, else the greedy choice."""
    if epsilon > 0.0 and rng.random() < epsilon:
        n = 0
        for i in range(8):
            if valid[s, i]:
                n += 1
        pick = int(rng.random() * n)
        for i in range(8):
            if valid[s, i]:
                if pick == 0:
                    return i
                pick -= 1
    return _greedy(Q, s, valid, rng)


@njit(cache=True)
def _maxq(Q, s):
    m = Q[s, 0]
    for a in range(1, 8):
        if Q[s, a] > m:
            m = Q[s, a]
    return m


@njit(cache=True)
def ref_block(algo, cell_x, cell_y, cell_of, valid, n_cells, phi_tab, term_tab, table, starts,
              contexts, goals, epsilons, r_obs, r_0, potential, shaping_gamma, max_steps, alpha,
              gamma, n_plan, replay_alpha, tau, rate, Q, m_next, m_r, m_done, m_seen, exp_pair,
              n_exp, last_seen, vol, rng, out):
    """Run consecutive episodes; ``out[e]`` gets steps, reached, return, collisions, path.

    The Dyna model of a static maze: per (s, a) the next state ``m_next``, the last reward
    ``m_r``, whether it ended the episode ``m_done``, ``m_seen`` whether it was tried; the
    experience store ``exp_pair`` in first-seen order; ``last_seen``/``vol`` the volatility
    clock and the running mean terminal reward (hcvstr's defaults).
    """
    h = cell_of.shape[0]
    w = cell_of.shape[1]
    for e in range(starts.shape[0]):
        phi = phi_tab[table[e]]
        term = term_tab[table[e]]
        off = contexts[e] * n_cells
        cell = starts[e]
        s = off + cell
        eps = epsilons[e]
        ret = 0.0
        coll = 0
        path = 0.0
        steps = 0
        reached = False
        pending = False
        ps = 0
        pa = 0
        pr = 0.0
        for t in range(max_steps + 1):
            if t == max_steps and not pending:
                break
            a = _act(Q, s, valid, eps, rng)
            if pending:
                Q[ps, pa] += alpha * (pr + gamma * Q[s, a] - Q[ps, pa])
                pending = False
            if t == max_steps:
                break
            # the world: the move, the corner rule against walls, collisions, the reward
            x = cell_x[cell]
            y = cell_y[cell]
            nx = x + _DX[a]
            ny = y + _DY[a]
            hit = True
            new = cell
            if 0 <= nx < w and 0 <= ny < h and cell_of[ny, nx] >= 0:
                if _DX[a] == 0 or _DY[a] == 0 or (cell_of[y, nx] >= 0 and cell_of[ny, x] >= 0):
                    hit = False
                    new = cell_of[ny, nx]
            done = False
            if hit:
                r = r_obs
                coll += 1
            else:
                if _DX[a] != 0 and _DY[a] != 0:
                    path += np.sqrt(2.0)
                else:
                    path += 1.0
                tr = term[new]
                if not np.isnan(tr):
                    r = tr
                    done = True
                elif potential:
                    r = r_0 + shaping_gamma * phi[new] - phi[cell]
                else:
                    r = r_0 + phi[new]
            ret += r
            steps = t + 1
            s2 = off + new
            # learning
            if algo == SARSA:
                if done:
                    Q[s, a] += alpha * (r - Q[s, a])
                else:
                    pending = True
                    ps = s
                    pa = a
                    pr = r
            else:
                target = r if done else r + gamma * _maxq(Q, s2)
                Q[s, a] += alpha * (target - Q[s, a])
            if algo == DYNA:
                if not m_seen[s, a]:
                    m_seen[s, a] = True
                    exp_pair[n_exp[0]] = s * 8 + a
                    n_exp[0] += 1
                m_next[s, a] = s2
                m_r[s, a] = r
                m_done[s, a] = done
                last_seen[s, a] = vol[0]
                if done:
                    if vol[2] == 0.0:
                        vol[1] = r
                    else:
                        vol[1] += rate * (r - vol[1])
                    vol[2] += 1.0
                vol[0] += 1.0
                m = n_exp[0]
                for _ in range(n_plan):
                    p = exp_pair[int(rng.random() * m)]
                    ss = p >> 3
                    aa = p & 7
                    if m_done[ss, aa]:
                        rr = m_r[ss, aa]
                        if tau > 0.0 and vol[2] != 0.0:
                            wt = 1.0 - np.exp(-(vol[0] - last_seen[ss, aa]) / tau)
                            rr = rr + wt * (vol[1] - rr)
                        target = rr
                    else:
                        target = m_r[ss, aa] + gamma * _maxq(Q, m_next[ss, aa])
                    Q[ss, aa] += replay_alpha * (target - Q[ss, aa])
            cell = new
            s = s2
            if done:
                reached = new == goals[e]
                break
        out[e, 0] = steps
        out[e, 1] = 1.0 if reached else 0.0
        out[e, 2] = ret
        out[e, 3] = coll
        out[e, 4] = path


class ReferenceAgent:
    """One reference agent (``"sarsa"``, ``"q-learning"`` or ``"dyna-q"``) in a static maze.

    Parameters are read from :class:`~hcvstr.params.AgentParams` as hcvstr reads them (Dyna-Q
    per-step replay with ``n_plan``, ``replay_alpha``, ``volatility_tau``, ``td_scale_rate``);
    ``replay_backup`` may be either form (a deterministic model makes them one update).
    """

    def __init__(self, world: GridWorld, algorithm: str, params: AgentParams | None = None, *,
                 rng: np.random.Generator):
        if world.mv_len.size:
            raise ValueError("the reference implementation supports static mazes only")
        p = params or AgentParams()
        self.world, self.params, self.rng = world, p, rng
        self.algo = {"sarsa": SARSA, "q-learning": QLEARN, "dyna-q": DYNA}[algorithm]
        ns = world.n_states
        self.Q = np.where(world.choosable, 0.0, -np.inf)
        self.m_next = np.zeros((ns, 8), np.int64)
        self.m_r = np.zeros((ns, 8))
        self.m_done = np.zeros((ns, 8), np.bool_)
        self.m_seen = np.zeros((ns, 8), np.bool_)
        self.exp_pair = np.zeros(ns * 8, np.int64)
        self.n_exp = np.zeros(1, np.int64)
        self.last_seen = np.zeros((ns, 8))
        self.vol = np.zeros(3)
        self._goals: dict = {}

    def run(self, goals, *, epsilons, starts=None) -> dict[str, np.ndarray]:
        """Run the episodes; per-episode ``steps``, ``reached_goal``, ``total_reward``, ..."""
        w, p = self.world, self.params
        n = len(goals)
        keys: dict = {}
        table = np.zeros(n, np.int64)
        for e, g in enumerate(goals):
            c = w.cell(g)
            if c not in self._goals:
                self._goals[c] = w.goal_arrays(c)
            table[e] = keys.setdefault(c, len(keys))
        phi_tab = np.array([self._goals[k][0] for k in keys])
        term_tab = np.array([self._goals[k][1] for k in keys])
        goal_cells = np.array(list(keys), np.int64)[table]
        start_cells = np.array([w.cell(s) for s in (starts or ["S"] * n)], np.int64)
        rw = w.reward_rule(p.gamma)
        out = np.zeros((n, 5))
        replay_alpha = p.alpha if p.replay_alpha is None else p.replay_alpha
        ref_block(self.algo, w.cell_x, w.cell_y, w.cell_of, w.choosable, w.n_cells, phi_tab,
                  term_tab, table, start_cells, np.zeros(n, np.int64), goal_cells,
                  np.asarray(epsilons, np.float64), rw.r_obs, rw.r_0, rw.potential,
                  rw.shaping_gamma, rw.max_steps, p.alpha, p.gamma, p.n_plan, replay_alpha,
                  float(p.volatility_tau), p.td_scale_rate, self.Q, self.m_next, self.m_r,
                  self.m_done, self.m_seen, self.exp_pair, self.n_exp, self.last_seen, self.vol,
                  self.rng, out)
        return dict(steps=out[:, 0].astype(np.int64), reached_goal=out[:, 1] > 0,
                    total_reward=out[:, 2], collisions=out[:, 3].astype(np.int64),
                    path_length=out[:, 4])
