"""Issue 9's mechanisms: scale-free certainty, the model's news in sweeps and replays, lesions.

Hand-computed values for each new compiled function, the lookahead's terminal step, and the
invariance of every preset's behaviour to the units of reward.
"""

import math

import numpy as np
import pytest

from hcvstr import PRESETS, GridWorld, Rat
from hcvstr.hippocampus import (
    Hippocampus,
    replay,
    replay_full,
    terminal_belief,
    volatility_update,
)
from hcvstr.params import AgentParams, RewardParams
from hcvstr.ventral_striatum import (
    CERT_ENTROPY,
    CERT_MARGIN,
    certainty,
    effective_beta,
    scale_update,
)

TMAZE = "#######\n#A...B#\n###C###\n###.###\n###S###\n#######"

OBSTACLES = """
##########
#S...#...#
#....#...#
#..#...#.#
#..#...#G#
##########
"""


# -- item 1: certainty ---------------------------------------------------------------------------

def test_entropy_certainty_by_hand():
    valid = np.zeros(8, bool)
    valid[:3] = True
    v = np.array([math.log(2.0), 0.0, 0.0, 0, 0, 0, 0, 0])       # p = (1/2, 1/4, 1/4)
    h = 0.5 * math.log(2) + 0.5 * math.log(4)
    assert certainty(v, valid, 1.0, CERT_ENTROPY) == pytest.approx(1 - h / math.log(3))
    assert certainty(v, valid, 1.0, CERT_MARGIN) == pytest.approx(0.25)


def test_entropy_certainty_is_tie_robust():
    valid = np.ones(8, bool)
    v = np.full(8, -1000.0)
    v[[2, 5]] = 0.0                                               # two equally good moves
    assert certainty(v, valid, 1.0, CERT_MARGIN) == 0.0            # the margin says: no idea
    assert certainty(v, valid, 1.0, CERT_ENTROPY) == pytest.approx(2 / 3)   # 1 − log 2/log 8
    assert certainty(np.zeros(8), valid, 1.0, CERT_ENTROPY) == pytest.approx(0.0, abs=1e-12)
    one = np.zeros(8, bool)
    one[3] = True
    assert certainty(v, one, 1.0, CERT_ENTROPY) == 1.0


def test_scale_update_starts_at_the_rats_own_reward_scale():
    scale = np.zeros(2)
    scale_update(scale, 5.0, 0.0, 0.05)          # no reward yet: nothing to scale by
    assert list(scale) == [0.0, 0.0]
    scale_update(scale, 5.0, -0.1, 0.05)         # first nonzero |r|: both start there
    assert list(scale) == [0.1, 0.1]
    scale_update(scale, 2.0, 10.0, 0.05)
    assert scale[1] == pytest.approx(0.1 + 0.05 * (10 - 0.1))      # ρ̄ = 0.595
    assert scale[0] == pytest.approx(0.1 + 0.05 * (2 - 0.1))       # ū = 0.195


def test_effective_beta_by_hand():
    assert effective_beta(2.0, np.array([0.5, 2.0]), 0.01, True) == pytest.approx(4.0)
    assert effective_beta(2.0, np.array([1e-6, 2.0]), 0.01, True) == pytest.approx(100.0)  # floor
    assert effective_beta(2.0, np.array([0.0, 0.0]), 0.01, True) == 2.0    # nothing seen yet
    assert effective_beta(2.0, np.array([0.5, 2.0]), 0.01, False) == 2.0   # literal β


# -- item 2: the model's news --------------------------------------------------------------------

def test_terminal_belief_regresses_toward_the_mean_terminal_reward():
    reward = np.zeros((1, 8, 9))
    last_seen = np.zeros((1, 8))
    vol = np.zeros(3)
    volatility_update(0, 2, 10.0, True, last_seen, vol, 0.5)   # m̄_T starts at the first, 10
    vol[0] = 10.0
    volatility_update(0, 3, 0.0, True, last_seen, vol, 0.5)    # m̄_T = 10 + 0.5·(0 − 10) = 5
    assert vol[1] == 5.0 and vol[2] == 2.0 and last_seen[0, 3] == 10.0
    vol[0] = 40.0                                              # 30 steps later, τ = 30
    assert terminal_belief(0, 3, 4, reward, last_seen, vol, 30.0) == pytest.approx(
        (1 - math.exp(-1)) * 5.0)
    assert terminal_belief(0, 3, 4, reward, last_seen, vol, 0.0) == 0.0     # off: the last r


def _tmaze_hippocampus():
    world = GridWorld(TMAZE)
    return world, Hippocampus(world)


def test_full_backup_by_hand():
    world, hc = _tmaze_hippocampus()
    s = world.state(world.cell((3, 2)))
    a = 6                                                       # W, towards A
    s_west = world.succ[s, 3]                                   # slot 3: dx = −1, dy = 0
    s_stay = world.succ[s, 4]
    for _ in range(3):
        hc.observe(s, a, s_west, -0.1, False)
    hc.observe(s, a, s_stay, 10.0, True)                        # one outcome ends the trial
    Q = np.zeros((world.n_states, 8))
    Q[s_west, 1] = 2.0
    m = hc.model
    args = (world.succ, m.counts, m.total, m.best_slot, m.multi, m.reward, m.done, m.pred_next,
            m.pred_reward, m.exp_pair, m.n_exp, m.last_seen, m.vol, 0.0, 1.0, 0.9)
    # τ 0, α_r = 1: Q = the target
    rng = np.random.default_rng(0)
    replay_full(1, Q, *args, rng)
    assert Q[s, a] == pytest.approx(0.75 * (-0.1 + 0.9 * 2.0) + 0.25 * 10.0)
    seen = set()
    for _ in range(40):                                         # one outcome drawn per replay
        replay(1, Q, *args, rng)
        seen.add(round(Q[s, a], 12))
    assert seen == {round(-0.1 + 0.9 * 2.0, 12), 10.0}


def test_lookahead_values_a_terminal_step_by_the_model():
    """A branch whose predicted step ends the trial is valued by r̂, not by the cached Q."""
    world, hc = _tmaze_hippocampus()
    a_cell = world.cell("A")
    x = world.cell_x[a_cell]
    s1 = world.state(world.cell_of[world.cell_y[a_cell], x + 1])     # next to A
    west = 6
    hc.observe(s1, west, world.state(a_cell), 0.0, True)            # A is empty now
    east = 2
    s2 = world.state(world.cell_of[world.cell_y[a_cell], x + 2])
    hc.observe(s2, west, s1, -0.1, False)
    V = np.where(world.choosable, 0.0, -np.inf)
    V[s1, west] = 5.0                                             # stale: A used to pay
    V[s2, west] = 4.0
    V[s2, east] = -np.inf                                         # only west is a branch
    valid = np.zeros(8, bool)
    valid[west] = True
    kw = dict(max_depth=2, sweep_gamma=0.5, beta=1.0, sweep_cert_thr=1.0, gate=False,
              valid_now=valid, sweep_value="lookahead")
    # depth 1 from s1: the branch steps into A
    literal = AgentParams(certainty_form="margin", volatility_tau=0.0)
    assert hc.sweep(s1, V, literal, **kw, sweep_terminal="cached")["sums"][west] == 5.0
    assert hc.sweep(s1, V, literal, **kw, sweep_terminal="model")["sums"][west] == 0.0
    # depth 2 from s2: r̂(s2, W) + γ·(the terminal step's value)
    assert hc.sweep(s2, V, literal, **kw, sweep_terminal="cached")["sums"][west] == \
        pytest.approx(-0.1 + 2.5)
    assert hc.sweep(s2, V, literal, **kw, sweep_terminal="model")["sums"][west] == \
        pytest.approx(-0.1)


# -- item 3: shaping follows gamma ---------------------------------------------------------------

def test_shaping_gamma_follows_gamma_unless_set():
    assert RewardParams().shaping_gamma_for(0.95) == 0.95
    assert RewardParams(shaping_gamma=0.9).shaping_gamma_for(0.95) == 0.9


# -- item 1: invariance to the units of reward ---------------------------------------------------

def _behaviour(preset, world_text, scale, goal, movers=(), certain_choice=None):
    rewards = {k: v * scale for k, v in dict(r_goal=10.0, r_obs=-1.0, r_0=-0.1, lam=0.08,
                                             r_wrong=-0.5).items()}
    rewards["max_steps"] = 150
    world = GridWorld(world_text, rewards=rewards, movers=list(movers))
    # Dyna-Q+'s κ is a reward (per √step): it scales with the rewards
    params = {"kappa": AgentParams().kappa * scale} if preset == "dyna-q-plus" else None
    if certain_choice is not None:
        params = {"certain_choice": certain_choice}
    rat = Rat(world, preset, params, rng=np.random.default_rng(7))
    terminals = [w for w in world.place_names if w not in (goal, "S")]
    h = rat.run([goal] * 40, epsilons=np.linspace(0.5, 0.01, 40),
                terminals=[terminals] * 40, record=[39])
    ep = h.episodes
    return (ep["steps"], ep["path_length"], ep["sweep_depth_mean"], ep["certainty_mean"],
            ep["reached_goal"], h.choices, h.events["action"], h.events["vte"],
            h.traces[39]["depth"], h.traces[39]["action"], ep["total_reward"])


#: The paper as printed reads β in units of Q (``beta_scale = "fixed"``): not scale-free.
SCALE_FREE = [p for p in PRESETS if p != "vte-dyna-q-printed"]


def test_the_printed_model_is_not_invariant_to_the_units_of_reward():
    ref = _behaviour("vte-dyna-q-printed", TMAZE, 1.0, "A")
    new = _behaviour("vte-dyna-q-printed", TMAZE, 8.0, "A")
    assert any(not np.array_equal(np.asarray(r), np.asarray(n))
               for r, n in zip(ref[:-1], new[:-1], strict=True))


#: The readings of what a certain rat does besides the default, on the presets that read it.
_CERTAIN = [(p, c) for c in ("greedy", "greedy-if-paid", "scaled-epsilon",
                             "scaled-epsilon-if-paid")
            for p in ("vte-dyna-q", "gated-no-sweep", "gated-dyna-q")]


@pytest.mark.parametrize("preset, certain_choice", [(p, None) for p in SCALE_FREE] + _CERTAIN)
@pytest.mark.parametrize("scale", [8.0, 0.25])
def test_every_decision_is_invariant_to_the_units_of_reward(preset, certain_choice, scale):
    """Rewards × 2^k: every decision, sweep depth and trial bit-identical (defaults, and each
    certain_choice on the gated presets: "paid" compares a trial-end reward with m̄_T, in the
    same units; Dyna-Q+'s κ, in units of reward, scaled with them)."""
    for text, goal, movers in ((TMAZE, "A", ()), (OBSTACLES, "G", ()),
                               (OBSTACLES, "G", [dict(track=[[6, 1], [6, 2]], size=[1, 1],
                                                      speed=0.5)])):
        ref = _behaviour(preset, text, 1.0, goal, movers, certain_choice)
        new = _behaviour(preset, text, scale, goal, movers, certain_choice)
        for r, n in zip(ref[:-1], new[:-1], strict=True):
            np.testing.assert_array_equal(np.asarray(r), np.asarray(n))
        np.testing.assert_array_equal(ref[-1] * scale, new[-1])


def test_default_certainty_is_scale_free():
    p = AgentParams()
    assert p.beta_scale == "td"


# -- item 4: lesions and VTE ---------------------------------------------------------------------

def test_vstr_lesion_evaluation_decides_on_habit_values():
    world = GridWorld(TMAZE)
    rat = Rat(world, "vte-dyna-q", {"vstr_lesion": "evaluation"},
              {"ventral_striatum": True}, rng=np.random.default_rng(0))
    assert not rat.read_sweep
    h = rat.train(20, "A")
    assert np.isnan(h.episodes["certainty_mean"]).all()


def test_vte_by_sweep_needs_a_hippocampus():
    world = GridWorld(TMAZE)
    rat = Rat(world, "vte-dyna-q", {"vte_measure": "sweep"}, {"hippocampus": 1.0},
              rng=np.random.default_rng(0))
    h = rat.train(20, "A")
    assert not h.events["vte"].any()          # no model, no sweep beyond depth 1, no VTE
    rat = Rat(world, "vte-dyna-q", {"vte_measure": "certainty"}, {"hippocampus": 1.0},
              rng=np.random.default_rng(0))
    assert rat.train(20, "A").events["vte"].any()


def test_a_rat_does_no_work_for_a_mechanism_it_does_not_use():
    """The running scales and the model's volatility clock are tracked only when read."""
    world = GridWorld(TMAZE)
    literal = Rat(world, "vte-dyna-q", AgentParams.paper_literal(), rng=np.random.default_rng(0))
    literal.train(5, goal="A")
    assert not literal.scale.any() and not literal.hippocampus.vol.any()
    model_free = Rat(GridWorld(TMAZE), "sarsa", rng=np.random.default_rng(0))
    model_free.train(5, goal="A")
    assert model_free.scale.all() and not model_free.hippocampus.vol.any()
    default = Rat(GridWorld(TMAZE), "vte-dyna-q", rng=np.random.default_rng(0))
    default.train(5, goal="A")
    assert default.scale.all() and default.hippocampus.vol[0] > 0
