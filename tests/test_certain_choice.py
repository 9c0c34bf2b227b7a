"""What a certain rat does (``certain_choice``), and the certainty gate without a sweep.

Hand-computed cases of the ventral striatum's outcome memory (did the last trial pay, m̄_T) and
of the rule that turns the gate's verdict into a choice; a rat whose first decision is fixed by
them; the gated presets without sweeps (``gated-no-sweep``, ``gated-dyna-q``) against their
ungated presets and against a sweeping rat whose sweep ends at depth 1; and the outcome memory
through a hippocampal lesion.
"""

import math
import warnings

import numpy as np
import pytest

from hcvstr import PRESETS, GridWorld, Rat
from hcvstr.params import AgentParams
from hcvstr.ventral_striatum import CERT_MARGIN, certain_rule, certainty, outcome_update

TMAZE = "#######\n#A...B#\n###C###\n###.###\n###S###\n#######"
CHOICES = ["epsilon-greedy", "greedy", "greedy-if-paid", "scaled-epsilon",
           "scaled-epsilon-if-paid"]
N, E, S, W = 0, 2, 4, 6          # action indices (hcvstr.worlds: N, NE, E, SE, S, SW, W, NW)


# -- the outcome memory ---------------------------------------------------------------------------

def test_outcome_memory_by_hand():
    """m̄_T starts at the first trial-end reward; a trial pays when its reward is > 0 and ≥ the
    mean of the earlier ones; a trial cut off does not pay and leaves m̄_T alone."""
    out = np.zeros(3)
    assert out[2] == 0.0                     # before the first trial nothing has paid
    outcome_update(out, False, -0.1, 0.05)   # cut off at max_steps (its last step cost 0.1)
    assert out.tolist() == [0.0, 0.0, 0.0]
    outcome_update(out, True, 10.0, 0.05)    # the first trial-end: 10 > 0 pays, starts m̄_T
    assert out.tolist() == [10.0, 1.0, 1.0]
    outcome_update(out, True, 0.0, 0.05)     # an empty arm: 0 < 10, lose
    assert out[2] == 0.0 and out[1] == 2.0
    assert out[0] == pytest.approx(10.0 + 0.05 * (0.0 - 10.0))         # 9.5
    outcome_update(out, True, 10.0, 0.05)    # 10 ≥ 9.5: win
    assert out[2] == 1.0 and out[0] == pytest.approx(9.5 + 0.05 * 0.5)  # 9.525
    m = out[0]
    outcome_update(out, True, m, 0.05)       # exactly the mean: pays (≥)
    assert out[2] == 1.0 and out[0] == m
    outcome_update(out, False, 10.0, 0.05)   # cut off: does not pay, m̄_T kept
    assert out[2] == 0.0 and out[0] == m and out[1] == 4.0


def test_an_empty_arm_never_pays():
    """Trials that all end on an empty arm (r = 0 = m̄_T) are losses, not wins by a tie; a
    negative trial-end never pays, even above a lower mean."""
    out = np.zeros(3)
    for _ in range(3):
        outcome_update(out, True, 0.0, 0.05)
        assert out.tolist()[0::2] == [0.0, 0.0]
    out = np.zeros(3)
    outcome_update(out, True, -1.0, 0.05)
    outcome_update(out, True, -0.5, 0.05)     # -0.5 ≥ m̄_T = -1, but nothing was paid
    assert out[2] == 0.0 and out[0] == pytest.approx(-1.0 + 0.05 * 0.5)
    outcome_update(out, True, 10.0, 0.05)
    assert out[2] == 1.0


def test_outcome_memory_is_scale_free():
    rewards = [0.0, 10.0, 0.0, -0.5, 10.0, 10.0, 0.0, 10.0]
    a, b = np.zeros(3), np.zeros(3)
    for r in rewards:
        outcome_update(a, True, r, 0.05)
        outcome_update(b, True, 8.0 * r, 0.05)
        assert a[2] == b[2] and b[0] == 8.0 * a[0]


# -- the rule ------------------------------------------------------------------------------------

def _flags(choice: str) -> tuple[bool, bool, bool]:
    """(greedy, scaled, needs_paid) of a certain_choice, as Rat._settings builds them."""
    return (choice in ("greedy", "greedy-if-paid"), choice.startswith("scaled-epsilon"),
            choice.endswith("-if-paid"))


@pytest.mark.parametrize("choice", CHOICES)
def test_certain_rule_by_hand(choice):
    """(commit, ε) from the verdict, the certainty c = 0.75, ε_k = 0.4 and the last outcome."""
    expect = {  # (certain, paid) -> (commit, ε)
        "epsilon-greedy": {(True, True): (False, 0.4), (True, False): (False, 0.4)},
        "greedy": {(True, True): (True, 0.4), (True, False): (True, 0.4)},
        "greedy-if-paid": {(True, True): (True, 0.4), (True, False): (False, 0.4)},
        "scaled-epsilon": {(True, True): (False, 0.1), (True, False): (False, 0.1)},
        "scaled-epsilon-if-paid": {(True, True): (False, 0.1), (True, False): (False, 0.4)},
    }[choice]
    for paid in (True, False):
        commit, eps = certain_rule(True, 0.75, 0.4, paid, *_flags(choice))
        assert (commit, eps) == pytest.approx(expect[(True, paid)])
        # uncertain: ε-greedy at ε_k, whatever the rule and the last outcome
        assert certain_rule(False, 0.1, 0.4, paid, *_flags(choice)) == (False, 0.4)


def test_every_choice_is_a_setting():
    """Each option is a documented value of certain_choice; Algorithm 1's is the literal one."""
    from dataclasses import fields
    meta = {f.name: f for f in fields(AgentParams)}["certain_choice"].metadata
    assert meta["check"] == "choice:" + "|".join(
        ["greedy", "epsilon-greedy", "greedy-if-paid", "scaled-epsilon",
         "scaled-epsilon-if-paid"])
    assert meta["literal"] == "greedy" and AgentParams().certain_choice == "epsilon-greedy"
    for c in CHOICES:
        assert c in meta["doc"]


# -- a rat whose first decision the rule fixes ---------------------------------------------------

def _first_action(preset: str, choice: str, q_north: float, paid: bool, seed: int) -> int:
    """The first action at S of a T-maze rat with Q(S, ·) = (N: q_north, E, S, W: 0), ε = 1."""
    world = GridWorld(TMAZE)
    rat = Rat(world, preset, {"certain_choice": choice, "certainty_form": "margin"},
              rng=np.random.default_rng(seed))
    s = world.state(world.cell("S"))
    valid = world.choosable[s]
    assert valid.nonzero()[0].tolist() == [N, E, S, W]   # diagonals masked, walls bumpable
    rat.Q[s, valid] = 0.0
    rat.Q[s, N] = q_north
    if paid:
        rat.outcome[:] = [10.0, 1.0, 1.0]
    h = rat.run(["A"], epsilons=[1.0], record=[0])
    return int(h.traces[0]["action"][0])


def _random_choice(seed: int) -> int:
    """ε-greedy at ε = 1 over N, E, S, W: the rat's first two draws (nothing draws before)."""
    rng = np.random.default_rng(seed)
    assert rng.random() < 1.0
    return [N, E, S, W][int(rng.random() * 4)]


@pytest.mark.parametrize("preset", ["gated-no-sweep", "gated-dyna-q"])
def test_a_certain_gated_rat_after_a_paid_trial_takes_argmax_q(preset):
    """β = 0.5 (scale unknown before any reward: β itself), Q(S, N) = 10, the other three 0:
    the margin certainty is (e^5 − 1)/(e^5 + 3) = 0.974 ≥ 0.2. After a paid trial the rat
    goes N even at ε = 1; before any trial has paid it draws ε-greedily, as when uncertain.
    With Q(S, N) = 0.1 the certainty is (e^0.05 − 1)/(e^0.05 + 3) = 0.0127 < 0.2: ε-greedy
    after a paid trial too."""
    assert AgentParams().beta == 0.5 and AgentParams().sweep_cert_thr == 0.2
    q = np.array([10.0, -np.inf, 0.0, -np.inf, 0.0, -np.inf, 0.0, -np.inf])
    valid = np.isfinite(q)
    c = certainty(q, valid, 0.5, CERT_MARGIN)
    assert c == pytest.approx((math.exp(5) - 1) / (math.exp(5) + 3), rel=1e-12)
    q[N] = 0.1
    c_low = certainty(q, valid, 0.5, CERT_MARGIN)
    assert c_low == pytest.approx((math.exp(0.05) - 1) / (math.exp(0.05) + 3), rel=1e-12)
    for seed in range(12):
        rnd = _random_choice(seed)
        assert _first_action(preset, "greedy-if-paid", 10.0, True, seed) == N
        assert _first_action(preset, "greedy-if-paid", 10.0, False, seed) == rnd
        assert _first_action(preset, "greedy-if-paid", 0.1, True, seed) == rnd
        assert _first_action(preset, "greedy", 10.0, False, seed) == N
        assert _first_action(preset, "epsilon-greedy", 10.0, True, seed) == rnd
    # the ungated preset is ε-greedy whatever its certainty
    base = {"gated-no-sweep": "no-sweep", "gated-dyna-q": "dyna-q"}[preset]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")       # certain_choice: not read by the ungated preset
        assert [_first_action(base, "greedy", 10.0, True, k) for k in range(12)] == \
            [_random_choice(k) for k in range(12)]


def test_scaled_epsilon_explores_with_the_uncertainty():
    """ε_k·(1 − c) at ε_k = 1: the rat explores with probability 1 − c = 0.026 (c = 0.974), so
    its first draw u explores only if u < 0.026, then its second picks the move."""
    c = (math.exp(5) - 1) / (math.exp(5) + 3)
    for seed in range(40):
        rng = np.random.default_rng(seed)
        u = rng.random()
        want = [N, E, S, W][int(rng.random() * 4)] if u < 1.0 * (1.0 - c) else N
        assert _first_action("gated-no-sweep", "scaled-epsilon", 10.0, False, seed) == want
        rnd = _random_choice(seed)       # ...if-paid: only after a paid trial
        assert _first_action("gated-no-sweep", "scaled-epsilon-if-paid", 10.0, False,
                             seed) == rnd
        assert _first_action("gated-no-sweep", "scaled-epsilon-if-paid", 10.0, True,
                             seed) == want


# -- the gated presets against their neighbours ---------------------------------------------------

GOALS = ["A"] * 20 + ["B"] * 20
#: every third trial single-choice (the other arm ends it unrewarded, R_wrong = -0.5)
TERMINALS = [["B"] if k < 20 and k % 3 == 0 else ["A"] if k % 3 == 0 else [] for k in range(40)]


def _run(preset: str, params: dict, lesion=None, seed: int = 5):
    """Goal A, then B; single-choice trials; a short cut-off: trials that pay, lose, are cut."""
    world = GridWorld(TMAZE, rewards={"max_steps": 15, "r_wrong": -0.5})
    rat = Rat(world, preset, params, lesion, rng=np.random.default_rng(seed), warn_unread=False)
    h = rat.run(GOALS, epsilons=list(np.linspace(1.0, 0.2, 40)), terminals=TERMINALS,
                record=list(range(40)))
    return rat, h


def _actions(h) -> list:
    return [h.traces[e]["action"].tolist() for e in sorted(h.traces)]


@pytest.mark.parametrize("gated, base", [("gated-no-sweep", "no-sweep"),
                                         ("gated-dyna-q", "dyna-q")])
def test_at_epsilon_greedy_a_gated_preset_is_its_ungated_one(gated, base):
    """certain_choice = "epsilon-greedy" (the default) makes a certain choice the uncertain
    one: without a sweep to stop, the gate changes nothing, bit for bit."""
    (ra, ha), (rb, hb) = _run(gated, {}), _run(base, {})
    for k in ha.episodes:
        np.testing.assert_array_equal(ha.episodes[k], hb.episodes[k], err_msg=k)
    assert _actions(ha) == _actions(hb)
    np.testing.assert_array_equal(ra.Q, rb.Q)


@pytest.mark.parametrize("choice", CHOICES)
def test_a_gated_no_sweep_rat_decides_as_a_sweep_that_ends_at_depth_one(choice):
    """vte-dyna-q at max_depth = 1 with the cached terminal values sums Q(s_t, ·) and gates on
    their certainty: every decision, trial and value the same as gated-no-sweep's (only the
    recorded sweep depth differs: 1 against 0)."""
    sweep = {"certain_choice": choice, "max_depth": 1, "sweep_terminal": "cached"}
    (ra, ha), (rb, hb) = _run("vte-dyna-q", sweep), _run("gated-no-sweep",
                                                         {"certain_choice": choice})
    assert _actions(ha) == _actions(hb)
    for k in ("steps", "path_length", "total_reward", "reached_goal", "certainty_mean",
              "deliberation_fraction", "end_cell"):
        np.testing.assert_array_equal(ha.episodes[k], hb.episodes[k], err_msg=k)
    np.testing.assert_array_equal(ha.episodes["sweep_depth_mean"], 1.0)
    np.testing.assert_array_equal(hb.episodes["sweep_depth_mean"], 0.0)
    np.testing.assert_array_equal(ra.Q, rb.Q)
    np.testing.assert_array_equal(ra.outcome, rb.outcome)


def test_the_gated_presets_are_data():
    for name, base in (("gated-no-sweep", "no-sweep"), ("gated-dyna-q", "dyna-q")):
        g, b = PRESETS[name], PRESETS[base]
        assert g.certainty_gates and not g.sweeps
        assert (g.rule, g.plans, g.cadence, g.exploration_bonus) == \
            (b.rule, b.plans, b.cadence, b.exploration_bonus)


def test_a_sweeping_preset_at_max_depth_zero_stays_ungated():
    """vte-dyna-q at max_depth = 0 is ε-greedy on Q(s_t, ·) (the paper's sweep-depth-0 rat),
    whatever certain_choice: the gate without a sweep is the gated presets' alone."""
    (ra, ha), (_, hb) = (_run("vte-dyna-q", {"max_depth": 0, "certain_choice": "greedy"}),
                          _run("no-sweep", {}))
    assert _actions(ha) == _actions(hb)
    assert not ra._settings().gate_q and ra._settings().gate


# -- the outcome memory is the ventral striatum's --------------------------------------------------

def _expected_outcome(world: GridWorld, h) -> np.ndarray:
    """outcome_update replayed from the episodes: the goal pays R_goal = 10, the other arm of a
    single-choice trial R_wrong = -0.5; an episode ending elsewhere was cut off."""
    out = np.zeros(3)
    for k, end in enumerate(h.episodes["end_cell"]):
        wrong = end in [world.cell(x) for x in TERMINALS[k]]
        reached = bool(h.episodes["reached_goal"][k])
        outcome_update(out, reached or wrong, 10.0 if reached else -0.5,
                       AgentParams().td_scale_rate)
    return out


@pytest.mark.parametrize("lesion", [None, {"hippocampus": 1.0}], ids=["intact", "hpc-1.0"])
def test_the_outcome_memory_survives_a_hippocampal_lesion(lesion):
    """The memory follows every trial's end whether or not the hippocampus encodes it; in an
    intact rat it equals the hippocampal model's own m̄_T."""
    rat, h = _run("vte-dyna-q", {"certain_choice": "greedy-if-paid"}, lesion)
    reached = h.episodes["reached_goal"]
    wrong = [h.episodes["end_cell"][k] in [rat.world.cell(x) for x in TERMINALS[k]]
             for k in range(40)]
    assert reached.sum() > 5 and sum(wrong) > 1 and (~reached & ~np.array(wrong)).sum() > 0
    want = _expected_outcome(rat.world, h)
    np.testing.assert_array_equal(rat.outcome, want)
    if lesion is None:
        assert rat.hippocampus.vol[1] == rat.outcome[0]       # both m̄_T
    else:
        assert rat.hippocampus.vol[2] == 0.0                  # the model met no trial's end


def test_the_outcome_memory_is_kept_only_when_read():
    """A rat does no work for a mechanism it does not use."""
    rat, _ = _run("vte-dyna-q", {})
    assert not rat.outcome.any()


def test_vte_no_certainty_is_the_sweep_without_the_gate():
    """The converse ablation: it sweeps to max_depth (no stop rule: depth below max_depth only
    where no branch moves on) and chooses ε-greedily, whatever certain_choice says."""
    runs = [_run("vte-no-certainty", {"certain_choice": c, "max_depth": 4}) for c in CHOICES]
    (r0, h0) = runs[0]
    for r, h in runs[1:]:
        assert _actions(h) == _actions(h0)
        np.testing.assert_array_equal(r.Q, r0.Q)
    depth = np.concatenate([h0.traces[e]["depth"] for e in sorted(h0.traces)])
    gated = _run("vte-dyna-q", {"max_depth": 4})[1]
    gdepth = np.concatenate([gated.traces[e]["depth"] for e in sorted(gated.traces)])
    assert (depth == 4).mean() > 0.9 and gdepth.mean() < depth.mean()
    assert not r0._settings().gate
