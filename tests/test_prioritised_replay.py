"""Prioritised replay: ``replay_order``, ``replay_nearness`` and ``priority_threshold``.

Exact values on a hand-computed corridor model (the queue's order and ties, a backup, the push
of a predecessor, the threshold, the nearness γ^d), a golden trajectory of the prioritised rat,
that the default (uniform) is untouched and Dyna-Q+ never reads the order, and a seeded
statistical outcome: prioritised sweeping finds the goal of Sutton & Barto's Dyna maze in fewer
steps than uniform Dyna-Q with few planning steps (Sutton & Barto 2018, §8.4, Example 8.4).

Golden values are in ``tests/golden/trajectories.json`` (keys ``...@prioritised...``); after an
intended change of behaviour regenerate them with ``HCVSTR_UPDATE_GOLDEN=1 python -m pytest
tests/test_prioritised_replay.py`` and say why in the commit.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import pytest
from scipy import stats

from hcvstr import GridWorld, Rat
from hcvstr.hippocampus import (
    Hippocampus,
    nearness,
    pq_pop,
    pq_push,
    prioritise,
    replay_prioritised,
)
from hcvstr.params import AgentParams

E, W = 2, 6                       # action indices (N, NE, E, SE, S, SW, W, NW)
CORRIDOR = "######\n#S..G#\n######"
GOLDEN = Path(__file__).parent / "golden" / "trajectories.json"


def _corridor():
    """Cells 0 (S), 1, 2, 3 (G) in a row; the model has seen 0→1, 1→2 (r −0.1) and 2→G (r 10)."""
    world = GridWorld(CORRIDOR, rewards={"lam": 0.0}, moves=4)
    hc = Hippocampus(world, replay_queue=True)
    for s, r, done in ((0, -0.1, False), (1, -0.1, False), (2, 10.0, True)):
        hc.observe(s, E, s + 1, r, done)
    Q = np.where(world.choosable, 0.0, -np.inf)
    return world, hc, Q


def _args(world, hc, Q):
    m = hc.model
    return (Q, world.succ, m.counts, m.total, m.reward, m.done, m.pred_next, m.pred_reward,
            m.last_seen, m.vol, 0.0)


def _queue(hc):
    m = hc.model
    return m.pq_pair, m.pq_key, m.pq_raw, m.pq_pos, m.pq_n


def _replay(world, hc, Q, n, *, theta=1e-3, use_near=False, ref=0, gamma=0.9, tau=0.0):
    m = hc.model
    replay_prioritised(n, Q, world.succ, m.counts, m.total, m.best_slot, m.multi, m.reward,
                       m.done, m.pred_next, m.pred_reward, m.exp_pair, m.n_exp, m.last_seen,
                       m.vol, tau, 1.0, gamma, True, theta, use_near, ref, *_queue(hc), m.near,
                       m.bfs, np.random.default_rng(0))


def test_queue_pops_largest_key_first_ties_to_the_lower_pair():
    _, hc, _ = _corridor()
    q = _queue(hc)
    for pair, key in ((9, 0.5), (3, 2.0), (17, 0.5), (12, 1.0), (4, 0.5)):
        pq_push(pair, key, key, *q)
    pq_push(12, 3.0, 3.0, *q)          # already queued: the higher key stands
    pq_push(3, 0.1, 0.1, *q)           # already queued with 2.0: unchanged
    assert q[4][0] == 5                # each pair once
    order = [int(pq_pop(*q)) for _ in range(5)]
    assert order == [12, 3, 4, 9, 17]  # 3.0, 2.0, then the three 0.5s by pair index
    assert q[4][0] == 0 and (q[3] == -1).all()


def test_a_real_step_is_queued_with_its_priority_if_above_threshold():
    world, hc, Q = _corridor()
    a = _args(world, hc, Q)
    q = _queue(hc)
    prioritise(2, E, *a, 0.9, 1e-3, *q)       # target: the goal's 10, Q 0
    prioritise(1, E, *a, 0.9, 0.2, *q)        # target −0.1 + 0.9·0: P 0.1 ≤ θ 0.2
    prioritise(0, W, *a, 0.9, 0.0, *q)        # never tried: not queued
    assert q[4][0] == 1
    assert (q[0][0], q[1][0], q[2][0]) == (2 * 8 + E, 10.0, 10.0)


def test_backups_push_predecessors_and_stop_when_the_queue_empties():
    world, hc, Q = _corridor()
    q = _queue(hc)
    prioritise(2, E, *_args(world, hc, Q), 0.9, 1e-3, *q)
    _replay(world, hc, Q, 1)                  # one backup: Q(2, E) = 10 (α_r = 1)
    assert Q[2, E] == 10.0 and Q[1, E] == 0.0
    # its predecessor (1, E) is queued: |−0.1 + 0.9·10 − 0| = 8.9
    assert q[4][0] == 1 and q[0][0] == 1 * 8 + E and q[2][0] == pytest.approx(8.9)
    _replay(world, hc, Q, 50)                 # a ceiling: two backups empty the queue
    assert Q[1, E] == pytest.approx(8.9)
    assert Q[0, E] == pytest.approx(-0.1 + 0.9 * 8.9)
    assert q[4][0] == 0
    assert Q[0, W] == 0.0 and Q[3, W] == 0.0   # untried pairs never backed up


def test_threshold_stops_the_sweep():
    world, hc, Q = _corridor()
    q = _queue(hc)
    prioritise(2, E, *_args(world, hc, Q), 0.9, 8.0, *q)
    _replay(world, hc, Q, 50, theta=8.0)
    # 10 > 8 and 8.9 > 8 are backed up; (0, E)'s 7.91 is not queued
    assert Q[2, E] == 10.0 and Q[1, E] == pytest.approx(8.9) and Q[0, E] == 0.0
    assert q[4][0] == 0


def test_nearness_is_gamma_to_the_model_distance():
    world, hc, _ = _corridor()
    m = hc.model
    nearness(0, 0.9, world.succ, m.counts, m.total, m.done, m.near, m.bfs)
    # 0 → 1 → 2 known; the goal is entered only by a trial's end: not a state the rat stands in
    assert m.near.tolist() == pytest.approx([1.0, 0.9, 0.81, 0.0])
    nearness(2, 0.9, world.succ, m.counts, m.total, m.done, m.near, m.bfs)
    assert m.near.tolist() == [0.0, 0.0, 1.0, 0.0]   # no way back is known


@pytest.mark.parametrize("use_near, first", [(False, (2, E)), (True, (1, E))])
def test_nearness_reorders_the_queue(use_near, first):
    """Raw priorities 1.0 at state 2 and 0.95 at state 1; seen from state 0 with γ = 0.9 the
    keys are 0.81 and 0.855: the nearer pair goes first."""
    world, hc, Q = _corridor()
    q = _queue(hc)
    pq_push(2 * 8 + E, 1.0, 1.0, *q)
    pq_push(1 * 8 + E, 0.95, 0.95, *q)
    _replay(world, hc, Q, 1, use_near=use_near, ref=0)
    s, a = first
    want = 10.0 if s == 2 else -0.1               # its model backup, α_r = 1, Q 0 elsewhere
    assert Q[s, a] == pytest.approx(want)
    assert np.count_nonzero(Q[np.isfinite(Q)]) == 1


def test_drifting_terminal_beliefs_are_requeued():
    """With volatility (τ > 0) an empty arm's belief drifts toward m̄_T with the time since it
    was sampled: each replay re-measures the terminal pairs, so the drift is backed up although
    no step brought it. Clock 100 steps, (2, E) last sampled at 0 with r = 0, m̄_T = 10, τ = 100:
    belief 0 + (10 − 0)·(1 − e^−1) = 6.3212."""
    world, hc, Q = _corridor()
    m = hc.model
    m.reward[2, E, :] = 0.0
    m.pred_reward[2, E] = 0.0                 # the arm was found empty
    m.vol[:] = (100.0, 10.0, 3.0)             # clock, m̄_T, terminal outcomes met
    _replay(world, hc, Q, 1, tau=0.0)         # no volatility: nothing queued, nothing backed up
    assert Q[2, E] == 0.0 and m.pq_n[0] == 0
    _replay(world, hc, Q, 1, tau=100.0)
    assert Q[2, E] == pytest.approx(10.0 * (1.0 - np.exp(-1.0)))
    assert m.pq_n[0] == 1 and m.pq_pair[0] == 1 * 8 + E    # its predecessor, next


# -- the rat ------------------------------------------------------------------------------

TMAZE = "#######\n#A...B#\n###C###\n###.###\n###S###\n#######"
#: Sutton & Barto's (2018) Dyna maze, Figure 8.2: 9 × 6, start S, goal G.
DYNA_MAZE = """
###########
#.......#G#
#..#....#.#
#S.#....#.#
#..#......#
#.....#...#
#.........#
###########
"""
PRIORITISED = {"prioritised": {"replay_order": "prioritised"},
               "prioritised-near": {"replay_order": "prioritised",
                                    "replay_nearness": "discounted"},
               "prioritised-near-per-step": {"replay_order": "prioritised",
                                             "replay_nearness": "discounted",
                                             "plan_cadence": "per-step"}}


def _golden_run(preset, params):
    world = GridWorld(TMAZE, rewards={"max_steps": 100})
    rat = Rat(world, preset, params, rng=np.random.default_rng(2024))
    hist = rat.train(12, goal="A", record=[0, 1, 11])
    return {
        "steps": hist.episodes["steps"].tolist(),
        "actions": {str(k): tr["action"].tolist() for k, tr in hist.traces.items()},
        "total_reward": [round(float(x), 10) for x in hist.episodes["total_reward"]],
        "q_sum": round(float(np.sum(rat.Q[np.isfinite(rat.Q)])), 8),
        "queued": int(rat.hippocampus.pq_n[0]),
    }


@pytest.mark.parametrize("variant", list(PRIORITISED))
@pytest.mark.parametrize("preset", ["vte-dyna-q", "dyna-q"])
def test_golden_trajectory(preset, variant):
    key = f"{preset}@{variant}"
    got = _golden_run(preset, PRIORITISED[variant])
    if os.environ.get("HCVSTR_UPDATE_GOLDEN"):
        data = json.loads(GOLDEN.read_text())
        data[key] = got
        GOLDEN.write_text(json.dumps(data, indent=1, sort_keys=True))
    want = json.loads(GOLDEN.read_text())[key]
    assert got["steps"] == want["steps"]
    assert got["actions"] == want["actions"]
    assert got["total_reward"] == pytest.approx(want["total_reward"], abs=1e-9)
    assert got["q_sum"] == pytest.approx(want["q_sum"], abs=1e-6)
    assert got["queued"] == want["queued"]


@pytest.mark.parametrize("preset", ["vte-dyna-q", "dyna-q", "vte-dyna-q-printed"])
def test_default_is_uniform_and_the_option_changes_the_run(preset):
    uniform = _golden_run(preset, {"replay_order": "uniform"})
    default = _golden_run(preset, None)
    assert uniform == default and default["queued"] == 0
    assert _golden_run(preset, PRIORITISED["prioritised"]) != default


def test_dyna_q_plus_keeps_uniform_draws():
    world = GridWorld(TMAZE)
    rat = Rat(world, "dyna-q-plus", {"replay_order": "prioritised"},
              rng=np.random.default_rng(0), warn_unread=False)
    assert not rat._settings().prioritised
    assert AgentParams().replay_order == "uniform"
    assert AgentParams.literal_values()["replay_order"] == "uniform"


def _steps_to_goal(order: str, seed: int) -> int:
    world = GridWorld(DYNA_MAZE, rewards={"max_steps": 2000, "lam": 0.0}, moves=4)
    params = {"n_plan": 5, "epsilon_start": 0.1, "epsilon_final": 0.1, "replay_order": order}
    rat = Rat(world, "dyna-q", params, rng=np.random.default_rng(seed))
    return int(rat.train(15, goal="G").episodes["steps"].sum())


def test_prioritised_sweeping_learns_the_dyna_maze_in_fewer_steps():
    """Sutton & Barto 2018, Example 8.4: with 5 planning steps, prioritised sweeping needs
    fewer real steps than uniform Dyna-Q. Textbook Dyna-Q (last-outcome model, α = 0.1), ε 0.1,
    15 episodes, 12 rats each (seeds 0–11, the same for both). Measured: uniform 1008 real steps
    (mean), prioritised 833, all 12 rats faster, paired p = 1.5e-4; the test asks a paired
    one-sided t-test at p < 0.01 and at least 10 of the 12 rats faster."""
    uni = np.array([_steps_to_goal("uniform", s) for s in range(12)])
    pri = np.array([_steps_to_goal("prioritised", s) for s in range(12)])
    assert stats.ttest_rel(pri, uni, alternative="less").pvalue < 0.01
    assert np.sum(pri < uni) >= 10
