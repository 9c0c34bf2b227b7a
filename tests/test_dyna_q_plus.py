"""Dyna-Q+ (issue 11, item 2): the bonus κ·√τ and the untried actions, with hand-computed values.

The unit tests drive the compiled model functions in the order ``rat.run_episode`` calls them for
the ``dyna-q-plus`` preset (encode, store the untried actions, stamp the clock, tick), so every
τ and every target below is counted by hand. The golden trajectory of the preset is in
``tests/test_rat.py`` with the others.
"""

import numpy as np
import pytest
import xarray as xr
from scipy import stats

from hcvstr import GridWorld, Rat
from hcvstr.dorsal_striatum import initial_values
from hcvstr.hippocampus import Hippocampus, encode, replay_plus, store_untried, volatility_update
from hcvstr.worlds import ACTION_SLOT, STAY_SLOT

N, E, S, W = 0, 2, 4, 6                      # the four moves choosable in a corridor
CORRIDOR = "######\n#S..A#\n######"          # cells 0 (S), 1, 2, 3 (A), west to east
KAPPA, GAMMA = 0.25, 0.9


def _step(hc, s, a, r, *, hit=False):
    """One real step of the loop for dyna-q-plus: encode, store, stamp, tick."""
    m = hc.model
    k = STAY_SLOT if hit else ACTION_SLOT[a]
    s2 = hc.world.succ[s, k]
    first = hc.total[s, a] == 0
    if encode(s, a, k, r, False, s, s2, m.counts, m.total, m.best_slot, m.multi, m.reward,
              m.done, m.r_hat, m.exp_pair, m.n_exp, m.alive_cell):
        store_untried(s, a, first, m.total, m.r_hat, m.exp_pair, m.n_exp)
        volatility_update(s, a, r, False, m.last_seen, m.vol, 0.05)
    m.vol[0] += 1.0


def _five_steps():
    """0 →E 1 →E 2 →W 1 →W 0, then a bump north at 0: the clock reads 5."""
    hc = Hippocampus(GridWorld(CORRIDOR))
    for s, a, r, hit in ((0, E, -0.1, False), (1, E, -0.1, False), (2, W, -0.1, False),
                         (1, W, -0.1, False), (0, N, -1.0, True)):
        _step(hc, s, a, r, hit=hit)
    return hc


def _replay_one(hc, Q, s, a, *, full, seed=0):
    """One Dyna-Q+ replay of (s, a) at α_r = 1 (the store handed over holds that pair only)."""
    m = hc.model
    replay_plus(1, Q, hc.world.succ, m.counts, m.total, m.best_slot, m.multi, m.reward, m.done,
                np.array([s * 8 + a]), np.array([1]), m.last_seen, m.vol, 0.0, 1.0, GAMMA,
                KAPPA, full, np.random.default_rng(seed))
    return Q[s, a]


def _values(hc):
    Q = initial_values(hc.world.choosable)
    Q[0, [N, E, S, W]] = -1.0, 0.7, 0.0, 0.1      # max Q(0, ·) = 0.7
    Q[1, [N, E, S, W]] = 0.0, 1.0, 0.0, 0.2       # max Q(1, ·) = 1.0
    Q[2, [N, E, S, W]] = 0.4, 0.6, 0.0, 0.2       # max Q(2, ·) = 0.6
    return Q


def test_the_store_holds_every_choosable_action_of_a_visited_state_once():
    hc = _five_steps()
    # state 0's first step stores E (encode), then N, S, W (untried); likewise 1 and 2; the later
    # first tries (1, W) and (0, N) were stored already, so the store did not grow
    want = [0 * 8 + a for a in (E, N, S, W)] + [1 * 8 + a for a in (E, N, S, W)] \
        + [2 * 8 + a for a in (W, N, E, S)]
    assert hc.exp_pair[:hc.n_experienced].tolist() == want
    assert hc.vol[0] == 5.0
    assert hc.last_seen[0, E] == 0 and hc.last_seen[1, W] == 3 and hc.last_seen[0, N] == 4
    assert hc.total[0, S] == 0 and hc.total[1, N] == 0          # stored, never tried


@pytest.mark.parametrize("full", [False, True], ids=["sample", "full"])
def test_a_tried_pair_is_planned_with_r_plus_kappa_sqrt_tau(full):
    hc = _five_steps()
    Q = _values(hc)
    # (0, E) was tried at step 0; steps 1–4 followed: τ = 4, bonus 0.25·√4 = 0.5;
    # target = r + κ√τ + γ max Q(1, ·) = −0.1 + 0.5 + 0.9·1.0
    assert _replay_one(hc, Q, 0, E, full=full) == pytest.approx(1.3, abs=1e-12)
    # (0, N) was tried at the last step: τ = 0, no bonus; target = −1 + 0.9·max Q(0, ·)
    Q = _values(hc)
    assert _replay_one(hc, Q, 0, N, full=full) == pytest.approx(-1.0 + 0.9 * 0.7, abs=1e-12)


@pytest.mark.parametrize("full", [False, True], ids=["sample", "full"])
def test_an_untried_action_is_planned_as_staying_put_with_reward_zero(full):
    hc = _five_steps()
    Q = _values(hc)
    # (0, S) never tried: τ counts from the rat's first step, 5 − 0 − 1 = 4, bonus 0.5;
    # target = 0 + κ√τ + γ max Q(0, ·) = 0.5 + 0.9·0.7
    assert _replay_one(hc, Q, 0, S, full=full) == pytest.approx(1.13, abs=1e-12)
    # (2, E), stored at step 2 and never tried: the same τ = 4 (from the first step, not from
    # the visit), target = 0.5 + 0.9·max Q(2, ·) = 0.5 + 0.54
    assert _replay_one(hc, Q, 2, E, full=full) == pytest.approx(1.04, abs=1e-12)


def _two_outcomes():
    """The five steps, then 0 →E 1 (step 5), a bump east at 1 (step 6), 1 →W 0, 3 bumps at 0."""
    hc = _five_steps()
    _step(hc, 0, E, -0.1)
    _step(hc, 1, E, -1.0, hit=True)                              # step 6
    for s, a, r, hit in ((1, W, -0.1, False), (0, N, -1.0, True), (0, N, -1.0, True),
                         (0, N, -1.0, True)):
        _step(hc, s, a, r, hit=hit)
    return hc


def test_the_full_backup_adds_the_bonus_to_the_models_expectation():
    hc = _two_outcomes()
    assert hc.vol[0] == 11.0 and hc.last_seen[1, E] == 6 and hc.multi[1, E]
    Q = _values(hc)
    # (1, E): one move to 2 (r −0.1), one bump (r −1); τ = 11 − 6 − 1 = 4, bonus 0.5;
    # target = 0.5 + ½[(−0.1 + 0.9·0.6) + (−1 + 0.9·1.0)] = 0.5 + ½(0.44 − 0.1) = 0.67
    assert _replay_one(hc, Q, 1, E, full=True) == pytest.approx(0.67, abs=1e-12)


@pytest.mark.parametrize("seed", range(6))
def test_the_sample_backup_adds_the_bonus_to_one_drawn_outcome(seed):
    hc = _two_outcomes()
    Q = _values(hc)
    u = np.random.default_rng(seed).random(2)[1]     # the draw after the store index
    # slot order: the bump (slot 4) before the move east (slot 5), one count each
    want = 0.5 + (-1.0 + 0.9 * 1.0) if u < 0.5 else 0.5 + (-0.1 + 0.9 * 0.6)
    assert _replay_one(hc, Q, 1, E, full=False, seed=seed) == pytest.approx(want, abs=1e-12)


# -- the preset in the loop -----------------------------------------------------------------------

ROOM = "##########\n#S.......#\n#........#\n#.######.#\n#........#\n#......G.#\n##########"


def test_in_the_loop_the_store_is_every_choosable_pair_of_the_visited_states():
    world = GridWorld(ROOM, rewards={"max_steps": 200})
    for params in ({}, {"volatility_tau": 0.0, "replay_backup": "sample"}):
        rat = Rat(world, "dyna-q-plus", params, rng=np.random.default_rng(4))
        hist = rat.train(10, "G")
        hc = rat.hippocampus
        store = hc.exp_pair[:hc.n_experienced]
        assert len(set(store.tolist())) == len(store)              # each pair once
        visited = (hc.total > 0).any(axis=1)
        want = {s * 8 + a for s in np.nonzero(visited)[0] for a in range(8)
                if world.choosable[s, a]}
        assert set(store.tolist()) == want
        assert hc.vol[0] == hist.episodes["steps"].sum()          # the clock runs without τ_vol
        assert np.array_equal(np.isfinite(rat.Q), world.choosable)  # planning kept the mask


def _assert_store_is_every_choosable_pair_of_the_visited_states(rat):
    hc, world = rat.hippocampus, rat.world
    store = hc.exp_pair[:hc.n_experienced].tolist()
    assert len(set(store)) == len(store)                           # each pair once
    visited = (hc.total > 0).any(axis=1)
    assert set(store) == {s * 8 + a for s in np.nonzero(visited)[0] for a in range(8)
                          if world.choosable[s, a]}


@pytest.mark.parametrize("memory", [1, 2])
def test_a_bounded_memory_keeps_the_store_exact(memory):
    """``forget`` leaves a tried pair at a count of ``memory``: with 1, every encoded pair
    looked like a first try to a test of the count after encoding, and each step from a visited
    state took one entry off the store, until its size went negative and the replay read outside
    it (a segmentation fault)."""
    world = GridWorld(ROOM, rewards={"max_steps": 200})
    rat = Rat(world, "dyna-q-plus", {"model_memory": memory}, rng=np.random.default_rng(4))
    for _ in range(5):
        rat.train(4, "G")
        _assert_store_is_every_choosable_pair_of_the_visited_states(rat)
    assert (rat.hippocampus.total <= memory).all()


def test_a_later_hippocampal_lesion_keeps_the_untried_pairs_of_the_visited_states():
    """A post-training lesion forgets the outcomes from or into silenced cells; a state that
    keeps an outcome keeps its untried actions in the store, one left with none leaves it, and
    the store stays exact while the lesioned rat goes on."""
    world = GridWorld(ROOM, rewards={"max_steps": 200})
    rat = Rat(world, "dyna-q-plus", lesion={"hippocampus": 0.3}, rng=np.random.default_rng(5),
              lesion_active=False)
    rat.train(8, "G")
    before = rat.hippocampus.n_experienced
    rat.activate_lesion()
    _assert_store_is_every_choosable_pair_of_the_visited_states(rat)
    assert rat.hippocampus.n_experienced < before
    rat.train(8, "G")
    _assert_store_is_every_choosable_pair_of_the_visited_states(rat)


#: The protocol that crashed (exit 139): Dyna-Q+ with a one-outcome memory and a layout change.
PHASE_CHANGE = '''[protocol]
name = "phase-change-dyna-q-plus"
description = "Dyna-Q+ with a one-outcome memory while a wall closes the short way."
[maze]
layout = """
#######
#....G#
#.....#
#S....#
#######
"""
moves = 4
max_steps = 2000
[agent]
algorithm = "dyna-q-plus"
model_memory = 1
[[phases]]
name = "open"
episodes = 20
goal = "G"
[[phases]]
name = "closed"
episodes = 20
goal = "G"
layout = """
#######
#....G#
#.###.#
#S....#
#######
"""
[[groups]]
name = "plus"
[cohort]
subjects = 2
seed = 1
'''


def test_dyna_q_plus_with_a_one_outcome_memory_runs_a_phase_change_to_a_dataset(tmp_path, cli):
    """In a subprocess, so that a crash of the compiled code fails this test, not the session."""
    (tmp_path / "p.toml").write_text(PHASE_CHANGE)
    out = tmp_path / "p.nc"
    done = cli("run", tmp_path / "p.toml", "-o", out, "--quiet", timeout=600)
    assert done.returncode == 0, done.stderr
    with xr.open_dataset(out) as ds:
        assert ds.sizes["subject"] == 2 and ds.sizes["episode"] == 40
        assert bool(ds["reached_goal"].all())


def test_without_replays_dyna_q_plus_is_q_learning_bit_for_bit():
    """The bonus lives in planning only: with n_plan = 0 nothing of Dyna-Q+ runs."""
    world = GridWorld(ROOM, rewards={"max_steps": 200})
    a = Rat(world, "dyna-q-plus", {"n_plan": 0}, rng=np.random.default_rng(2))
    b = Rat(world, "q-learning", {"n_plan": 0}, rng=np.random.default_rng(2))
    ha, hb = a.train(15, "G"), b.train(15, "G")
    np.testing.assert_array_equal(ha.episodes["steps"], hb.episodes["steps"])
    np.testing.assert_array_equal(a.Q, b.Q)
    assert not a.dyna_plus


# -- behaviour: a shortcut opens (Sutton & Barto 2018, Example 8.3, small) ------------------------

SHORTCUT = """
#############
#..........G#
#...........#
#.#########.#
#...........#
#.....S.....#
#############
"""
#: Phase 1 blocks the right-hand gap with an obstacle that never moves; phase 2 removes it. The
#: two worlds share the layout, hence the states, so the rat's values and model carry over.
BLOCK = [{"size": [1, 1], "track": [[11, 3], [11, 3]], "speed": 1.0}]
#: Sutton & Barto's reward units and constants: 1 at the goal, nothing else; γ = 0.95, α = 0.1
#: for real and planned updates, ε = 0.1, κ = 1e-3.
TEXTBOOK = {"max_steps": 300, "r_goal": 1.0, "r_0": 0.0, "r_obs": 0.0, "lam": 0.0}


def _carry(rat, world):
    """The same rat (values, model, clock, generator) put into another world of the same layout."""
    new = Rat(world, rat.preset.name, rat.params, rat.lesion, rng=rat.rng)
    np.copyto(new.Q, rat.Q)
    np.copyto(new.scale, rat.scale)
    for mine, theirs in zip(new.hippocampus.model, rat.hippocampus.model, strict=True):
        np.copyto(mine, theirs)
    return new


def test_dyna_q_plus_finds_a_shortcut_that_dyna_q_misses():
    """12 seeds, 60 episodes with the gap shut, 60 with it open; steps per episode over the last
    20. Measured when written: Dyna-Q 19.2 (none found the 8-step shortcut), Dyna-Q+ 15.6 (the
    best seeds 11–14); one-sided Mann-Whitney p < 0.01.

    hcvstr's model counts outcomes, so an action that bumped n times before the gap opened is
    believed passable with probability 1/(n + 1) after one success: the shortcut is learned more
    slowly than by Sutton & Barto's last-outcome model, for both agents.
    """
    shut = GridWorld(SHORTCUT, rewards=TEXTBOOK, movers=BLOCK)
    open_ = GridWorld(SHORTCUT, rewards=TEXTBOOK)
    params = {"kappa": 1e-3, "gamma": 0.95, "replay_alpha": 0.1}
    late = {}
    for preset in ("dyna-q", "dyna-q-plus"):
        late[preset] = []
        for seed in range(12):
            rat = Rat(shut, preset, params, rng=np.random.default_rng(seed))
            rat.run(["G"] * 60, epsilons=[0.1] * 60)
            rat = _carry(rat, open_)
            steps = rat.run(["G"] * 60, epsilons=[0.1] * 60).episodes["steps"]
            late[preset].append(steps[-20:].mean())
    assert np.mean(late["dyna-q-plus"]) < np.mean(late["dyna-q"]) - 2
    assert stats.mannwhitneyu(late["dyna-q-plus"], late["dyna-q"],
                              alternative="less").pvalue < 0.01
