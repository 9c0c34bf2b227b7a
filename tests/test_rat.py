"""The rat: golden trajectories, seeded learning outcomes, lesions, determinism, TD rules.

Golden trajectories are in ``tests/golden/trajectories.json``; after an intended change of
behaviour regenerate them with ``HCVSTR_UPDATE_GOLDEN=1 python -m pytest tests/test_rat.py``
and say why in the commit.
"""

import json
import os
from pathlib import Path

import numpy as np
import pytest
from scipy import stats

from hcvstr import PRESETS, ConfigError, GridWorld, Lesion, Rat
from hcvstr.params import AgentParams
from hcvstr.worlds import shortest_path_length

TMAZE = "#######\n#A...B#\n###C###\n###.###\n###S###\n#######"
ROOM = """
##########
#S.......#
#........#
#.######.#
#........#
#......G.#
##########
"""
GOLDEN = Path(__file__).parent / "golden" / "trajectories.json"


def _rat(preset="vte-dyna-q", seed=0, layout=TMAZE, max_steps=100, **kw):
    world = GridWorld(layout, rewards={"max_steps": max_steps})
    return Rat(world, preset, rng=np.random.default_rng(seed), **kw)


# -- golden trajectories --------------------------------------------------------------------------

def _golden_run(preset, params=None):
    rat = _rat(preset, seed=2024, params=params)
    hist = rat.train(12, goal="A", record=[0, 1, 11])
    return {
        "steps": hist.episodes["steps"].tolist(),
        "actions": {str(k): tr["action"].tolist() for k, tr in hist.traces.items()},
        "depth": {str(k): tr["depth"].tolist() for k, tr in hist.traces.items()},
        "total_reward": [round(float(x), 10) for x in hist.episodes["total_reward"]],
        "q_sum": round(float(np.sum(rat.Q[np.isfinite(rat.Q)])), 8),
    }


@pytest.mark.parametrize("defaults", [False, True], ids=["paper-literal", "defaults"])
@pytest.mark.parametrize("preset", list(PRESETS))
def test_golden_trajectory(preset, defaults):
    """The paper-literal settings reproduce hcvstr before issue 9 bit for bit; the defaults
    (issue 9's mechanisms on) are pinned too, so that a restructuring can prove it changed
    nothing."""
    key = f"{preset}@defaults" if defaults else preset
    got = _golden_run(preset, None if defaults else AgentParams.paper_literal())
    if os.environ.get("HCVSTR_UPDATE_GOLDEN"):
        data = json.loads(GOLDEN.read_text()) if GOLDEN.exists() else {}
        data[key] = got
        GOLDEN.parent.mkdir(exist_ok=True)
        GOLDEN.write_text(json.dumps(data, indent=1, sort_keys=True))
    want = json.loads(GOLDEN.read_text())[key]
    assert got["steps"] == want["steps"]
    assert got["actions"] == want["actions"]
    assert got["depth"] == want["depth"]
    assert got["total_reward"] == pytest.approx(want["total_reward"], abs=1e-9)
    assert got["q_sum"] == pytest.approx(want["q_sum"], abs=1e-6)


# -- determinism ----------------------------------------------------------------------------------

@pytest.mark.parametrize("preset", ["sarsa", "dyna-q", "vte-dyna-q"])
def test_same_seed_same_run_bit_for_bit(preset):
    runs = []
    for _ in range(2):
        rat = _rat(preset, seed=11, layout=ROOM)
        hist = rat.train(15, goal="G", record=[14])
        runs.append((rat.Q.copy(), hist))
    (q1, h1), (q2, h2) = runs
    np.testing.assert_array_equal(q1, q2)
    for k in h1.episodes:
        np.testing.assert_array_equal(h1.episodes[k], h2.episodes[k])
    for k in h1.events:
        np.testing.assert_array_equal(h1.events[k], h2.events[k])
    np.testing.assert_array_equal(h1.traces[14]["branch_states"], h2.traces[14]["branch_states"])
    other = _rat(preset, seed=12, layout=ROOM).train(15, goal="G")
    assert not np.array_equal(other.episodes["steps"], h1.episodes["steps"])


def test_blocks_and_single_episodes_give_the_same_run():
    a, b = _rat("vte-dyna-q", seed=3), _rat("vte-dyna-q", seed=3)
    ha = a.train(20, goal="A")
    steps = [b.run_episode("A", episode=k, n_episodes=20).steps for k in range(20)]
    assert steps == ha.episodes["steps"].tolist()
    np.testing.assert_array_equal(a.Q, b.Q)


# -- the TD rules in the loop ---------------------------------------------------------------------

@pytest.mark.parametrize("preset", ["sarsa", "q-learning", "vte-dyna-q"])
def test_first_real_step_updates_q_by_alpha_times_reward(preset):
    """From all-zero values every rule's first target is r (next values are 0)."""
    rat = _rat(preset, seed=1, max_steps=1, params={"n_plan": 0})
    ep = rat.run_episode("A", record=True, epsilon=0.0)
    s, a, r = ep.trace["state"][0], ep.trace["action"][0], ep.trace["reward"][0]
    assert rat.Q[s, a] == pytest.approx(0.1 * r)
    finite = np.isfinite(rat.Q)
    assert np.count_nonzero(rat.Q[finite]) == 1


def test_sarsa_bootstraps_on_the_action_it_takes_next():
    rat = _rat("sarsa", seed=4, max_steps=2, params={"alpha": 0.5, "gamma": 0.9})
    rat.Q[np.isfinite(rat.Q)] = 0.0
    ep = rat.run_episode("A", record=True, epsilon=1.0)
    (s0, s1), (a0, a1), (r0, r1) = ep.trace["state"], ep.trace["action"], ep.trace["reward"]
    assert (s0, a0) != (s1, a1)                 # this seed's two steps are different pairs
    # the first update used Q(s1, a1) = 0 (SARSA); the cut-off step's update waited for the
    # decision at the cut-off state, whose value is still 0 too
    assert rat.Q[s0, a0] == pytest.approx(0.5 * r0)
    assert rat.Q[s1, a1] == pytest.approx(0.5 * r1)


# -- seeded learning outcomes ---------------------------------------------------------------------

def _episodes_to_criterion(steps, optimum, slack=2, run=3):
    """First episode that starts ``run`` consecutive episodes within ``optimum + slack`` steps."""
    ok = steps <= optimum + slack
    for k in range(len(steps) - run + 1):
        if ok[k:k + run].all():
            return k
    return len(steps)


def test_dyna_q_learns_in_fewer_episodes_than_sarsa():
    """Over 12 seeds on a 8×5 room with a wall, one-sided Mann-Whitney p < 0.01.

    Measured when written: Dyna-Q 44.6 episodes to criterion on average, SARSA 67.8.
    """
    world = GridWorld(ROOM, rewards={"max_steps": 300})
    opt = shortest_path_length(world.layout.free, world.layout.start, world.layout.places["G"])
    result = {}
    for preset in ("dyna-q", "sarsa"):
        result[preset] = [_episodes_to_criterion(
            Rat(world, preset, rng=np.random.default_rng(seed)).train(80, "G").episodes["steps"],
            opt) for seed in range(12)]
    assert np.mean(result["dyna-q"]) < np.mean(result["sarsa"]) - 10
    assert stats.mannwhitneyu(result["dyna-q"], result["sarsa"], alternative="less").pvalue < 0.01


def test_vte_sweep_depth_falls_with_training():
    """T-maze, 10 seeds: mean depth over the first 10 trials above that over the last 10, in every
    rat (when written: about 1.25 → 1.00)."""
    first, last = [], []
    for seed in range(10):
        d = _rat("vte-dyna-q", seed=100 + seed).train(50, goal="A").episodes["sweep_depth_mean"]
        first.append(d[:10].mean())
        last.append(d[-10:].mean())
    assert all(a > b for a, b in zip(first, last, strict=True))
    assert np.mean(first) - np.mean(last) > 0.1


def test_vte_dyna_q_relearns_after_the_goal_moves():
    """Huang et al. Figure 12: sweeps deepen at the switch and recover.

    With replay only after rewarded episodes ("after-goal") no rat, when written, found the new
    goal in 50 trials; with replay after every episode (the default) 7 of these 8 rats did within
    a few (the eighth locked into a shuttle between two cells with certainty above threshold, a
    weakness documented in docs/reproduction.md). Tolerance: at least 7 of 8 relearn.
    """
    world = GridWorld("#########\n#A.....B#\n####C####\n####.####\n####S####\n#########",
                      rewards={"max_steps": 200})
    steps, depth = [], []
    for seed in range(8):
        rat = Rat(world, "vte-dyna-q", rng=np.random.default_rng(seed))
        eps = np.linspace(0.5, 0.01, 100, endpoint=False)
        h = rat.run(["A"] * 50 + ["B"] * 50, epsilons=eps)
        steps.append(h.episodes["steps"])
        depth.append(h.episodes["sweep_depth_mean"])
    steps, depth = np.array(steps), np.array(depth)
    relearned = steps[:, 90:].mean(axis=1) < 7                 # the new goal (optimum: 6 steps)
    assert relearned.sum() >= 7
    depth = depth[relearned]
    before, after, late = depth[:, 40:50].mean(), depth[:, 50:55].mean(), depth[:, 90:].mean()
    # deliberation returns, then fades (a smaller rise with the issue-9 defaults, whose
    # scale-free certainty saturates in a corridor, than under the paper-literal settings)
    assert after > before + 0.25 and late < after


def test_vte_dyna_q_learns_the_tmaze():
    reached = [_rat("vte-dyna-q", seed=s).train(40, goal="A").episodes for s in range(10)]
    assert np.mean([e["reached_goal"][-10:].mean() for e in reached]) == 1.0
    # optimum: 5; the default certain_choice = "epsilon-greedy" keeps exploring when certain
    # (5.63 measured; under "greedy" it was below 5.5)
    assert np.mean([e["steps"][-10:].mean() for e in reached]) < 6.0


# -- lesions --------------------------------------------------------------------------------------

def test_hippocampus_lesion_zero_equals_intact_bit_for_bit():
    intact = _rat("vte-dyna-q", seed=5, layout=ROOM)
    sham = _rat("vte-dyna-q", seed=5, layout=ROOM, lesion={"hippocampus": 0.0})
    h1, h2 = intact.train(20, "G"), sham.train(20, "G")
    np.testing.assert_array_equal(intact.Q, sham.Q)
    for k in h1.episodes:
        np.testing.assert_array_equal(h1.episodes[k], h2.episodes[k])


def test_full_hippocampus_lesion_leaves_no_model_no_sweep_no_replay():
    rat = _rat("vte-dyna-q", seed=5, layout=ROOM, lesion={"hippocampus": 1.0})
    hist = rat.train(20, "G", record=[19])
    hc = rat.hippocampus
    assert not hc.alive_cell.any()
    assert hc.n_experienced == 0 and hc.total.sum() == 0       # nothing encoded, nothing to replay
    assert np.all(hist.episodes["sweep_depth_mean"] == 1.0)     # never beyond depth 1
    assert np.all(hist.traces[19]["branch_states"] == -1)       # no theta sequences
    assert np.all(hist.events["depth"] == 1)
    # the dorsal striatum still learns from real experience (a model-free habit)
    assert np.count_nonzero(rat.Q[np.isfinite(rat.Q)]) > 0


def test_partial_hippocampus_lesion_loses_states_from_the_model():
    rat = _rat("vte-dyna-q", seed=6, layout=ROOM, lesion={"hippocampus": 0.5})
    rat.train(30, "G")
    hc, w = rat.hippocampus, rat.world
    silenced = ~hc.alive_cell
    assert silenced.sum() == round(0.5 * w.n_cells)
    known = hc.total > 0
    from_silenced = known[np.nonzero(silenced)[0]]
    assert not from_silenced.any()                             # no transition from a silenced cell
    pred = hc.predicted_table()
    assert not np.isin(pred[pred >= 0] % w.n_cells, np.nonzero(silenced)[0]).any()


def test_ventral_striatum_lesion_removes_certainty_and_sweeps_to_max_depth():
    """With vstr_lesion = "stop-rule" the lesioned model is exactly its no-certainty variant."""
    stop = {"vstr_lesion": "stop-rule"}
    lesioned = _rat("vte-dyna-q", seed=8, layout=ROOM, lesion={"ventral_striatum": True},
                    params=stop)
    variant = _rat("vte-no-certainty", seed=8, layout=ROOM, params=stop)
    h1, h2 = lesioned.train(25, "G"), variant.train(25, "G")
    np.testing.assert_array_equal(h1.episodes["steps"], h2.episodes["steps"])
    np.testing.assert_array_equal(lesioned.Q, variant.Q)
    assert np.isnan(h1.episodes["certainty_mean"]).all()        # the signal is absent downstream
    assert np.isnan(h1.events["certainty"]).all() and h1.events["vte"].all()
    assert not np.isnan(h2.episodes["certainty_mean"]).any()


def test_dorsal_striatum_lesion_has_no_habit_values_but_still_finds_the_goal():
    rat = _rat("vte-dyna-q", seed=9, lesion={"dorsal_striatum": True})
    hist = rat.train(40, "A")
    finite = np.isfinite(rat.Q)
    assert np.all(rat.Q[finite] == 0.0)                        # Q never learned nor replayed
    assert rat.V is rat.hippocampus.r_hat                      # decisions read the model
    assert hist.episodes["reached_goal"][-10:].all()
    assert hist.episodes["steps"][-10:].mean() < 8


def test_bad_algorithm_and_lesion():
    w = GridWorld(TMAZE)
    with pytest.raises(ConfigError, match="unknown 'dyna_q' .did you mean 'dyna-q'"):
        Rat(w, "dyna_q", rng=np.random.default_rng(0))
    with pytest.raises(ConfigError, match="hipocampus: unknown area .did you mean 'hippocampus'"):
        Rat(w, lesion={"hipocampus": 1.0}, rng=np.random.default_rng(0))
    with pytest.raises(ConfigError, match=r"a number in \[0, 1\], got 1.5"):
        Lesion.from_mapping({"hippocampus": 1.5})
    with pytest.raises(ConfigError, match="alpha: expected a number in .0,1., got 0"):
        Rat(w, params={"alpha": 0}, rng=np.random.default_rng(0))
    with pytest.raises(TypeError, match="numpy.random.Generator"):
        Rat(w, rng=np.random.RandomState(0))


def test_choice_is_the_first_place_entered_not_a_bump_at_the_start():
    world = GridWorld(TMAZE, rewards={"max_steps": 30})
    rat = Rat(world, "q-learning", rng=np.random.default_rng(0))
    n = 20
    hist = rat.run(["B"] * n, epsilons=[1.0] * n, starts=["A"] * n, record=range(n))
    names = {c: name for name, c in world.places.items()}
    for k in range(n):
        tr = hist.traces[k]
        after = np.append(tr["cell"][1:], hist.episodes["end_cell"][k])
        entered = [names[c] for c, hit in zip(after, tr["collided"], strict=True)
                   if not hit and c in names and names[c] != "A"]       # A is the start
        assert hist.choices[k] == (entered[0] if entered else None)


def test_returning_to_the_start_place_is_not_the_trials_choice():
    plus = "#########\n####N####\n####.####\n#W..C..E#\n####.####\n####S####\n#########"
    world = GridWorld(plus, rewards={"max_steps": 60})
    rat = Rat(world, "q-learning", rng=np.random.default_rng(3))
    n = 100
    hist = rat.run(["W"] * n, epsilons=[0.5] * n, starts=["N"] * n, terminals=[["E"]] * n)
    assert "N" not in hist.choices
    for choice, reached in zip(hist.choices, hist.episodes["reached_goal"], strict=True):
        # W and E both end the trial; N is the start: the first place entered is the one it ended
        assert choice == "W" if reached else choice in ("E", None)
    assert "W" in hist.choices and "E" in hist.choices


def test_a_start_on_a_moving_obstacles_track_is_refused():
    world = GridWorld("##########\n#S.......#\n##########",
                      movers=[{"size": [1, 1], "track": [[4, 1], [6, 1]], "speed": 1.0}])
    rat = Rat(world, "q-learning", rng=np.random.default_rng(0))
    with pytest.raises(ConfigError, match="lies on a moving obstacle's track"):
        rat.run([(8, 1)], epsilons=[0.1], starts=[(5, 1)])


def test_ventral_striatum_lesion_by_default_removes_the_sweeps_evaluation():
    """Default vstr_lesion = "evaluation": the sweep runs unread, choices use Q(s_t, ·)."""
    lesioned = _rat("vte-dyna-q", seed=8, layout=ROOM, lesion={"ventral_striatum": True})
    assert not lesioned.read_sweep
    h = lesioned.train(25, "G")
    assert np.isnan(h.episodes["certainty_mean"]).all() and h.events["vte"].all()
    assert h.episodes["sweep_depth_mean"].mean() > 2.0        # the hippocampus still sweeps
    assert h.episodes["reached_goal"][-5:].all()              # habit values still learn


# -- the loop's habit variant: chosen by its constants, the general loop bit for bit -------------

_MOVING = """
##########
#S.......#
#........#
#........#
#......G.#
##########
"""
_HABIT = ["dyna-q", "no-sweep", "q-learning", "sarsa", "gated-no-sweep", "gated-dyna-q"]
_LESIONS = [None, {"hippocampus": 0.5}, {"ventral_striatum": True}, {"dorsal_striatum": True}]
_LESION_IDS = ["intact", "hpc-0.5", "vstr", "dstr"]


@pytest.mark.parametrize("lesion", _LESIONS, ids=_LESION_IDS)
@pytest.mark.parametrize("preset", sorted(PRESETS))
def test_the_habit_variant_runs_exactly_the_wirings_its_constants_allow(preset, lesion):
    """The habit variant fixes ``sweeping`` and ``dyna_plus`` False and ``learn_q`` True at
    compile time: it runs a wiring exactly when its settings say so (a sweeping preset at
    ``max_depth = 0`` too), and
    the model is encoded wherever anything reads it (the habit variant is compiled without the
    sweep, so a wiring it took by mistake would run without one)."""
    from hcvstr.rat import specialises
    for max_depth in (0, 2):
        rat = Rat(GridWorld(TMAZE), preset, AgentParams(max_depth=max_depth), lesion,
                  rng=np.random.default_rng(0))
        st = rat._settings()
        assert specialises(st) == (not st.sweeping and st.learn_q and not st.dyna_plus)
        habit = not (PRESETS[preset].sweeps and max_depth >= 1) and preset != "dyna-q-plus" \
            and not (lesion or {}).get("dorsal_striatum")
        assert specialises(st) == habit
        # SARSA and Q-learning read no model, unless their decisions read r̂ (no habit values)
        model_free = preset in ("sarsa", "q-learning") \
            and not (lesion or {}).get("dorsal_striatum")
        assert rat.encodes == (not model_free)


@pytest.mark.parametrize("reading", ["defaults", "paper-literal", "memory-2", "if-paid"])
@pytest.mark.parametrize("lesion", _LESIONS[:3], ids=_LESION_IDS[:3])
@pytest.mark.parametrize("preset", _HABIT)
def test_the_habit_variant_is_the_general_loop_bit_for_bit(preset, lesion, reading):
    """Every summary, event, trace and value the same through either variant (moving
    obstacles, cue contexts, single-choice terminals, SARSA's cut-off at max_steps, traced
    episodes; the defaults, the paper-literal settings, and a model of bounded memory,
    ``model_memory``): the constants the habit variant fixes change no result."""
    params = {"defaults": AgentParams(), "paper-literal": AgentParams.paper_literal(),
              "memory-2": AgentParams(model_memory=2),
              "if-paid": AgentParams(certain_choice="greedy-if-paid")}[reading]
    runs = []
    for specialise in (True, False):
        world = GridWorld(_MOVING, rewards={"max_steps": 60}, n_contexts=2,
                          movers=[{"size": [1, 1], "track": [[3, 2], [7, 2]], "speed": 0.5}])
        rat = Rat(world, preset, params, lesion, rng=np.random.default_rng(3))
        rat.specialise = specialise
        n = 30
        hist = rat.run(["G"] * n, epsilons=list(np.linspace(0.5, 0.05, n)),
                       contexts=[k % 2 for k in range(n)], terminals=[["S"] if k % 3 else []
                                                                     for k in range(n)],
                       starts=[(1, 4)] * n, record=[0, 7, n - 1])
        runs.append((rat, hist))
    (a, ha), (b, hb) = runs
    for k in ha.episodes:
        np.testing.assert_array_equal(ha.episodes[k], hb.episodes[k], err_msg=k)
    assert ha.choices == hb.choices
    for k in ha.events:
        np.testing.assert_array_equal(ha.events[k], hb.events[k], err_msg=k)
    for e in ha.traces:
        for k in ha.traces[e]:
            np.testing.assert_array_equal(ha.traces[e][k], hb.traces[e][k], err_msg=k)
    np.testing.assert_array_equal(a.Q, b.Q)
    np.testing.assert_array_equal(a.scale, b.scale)
    np.testing.assert_array_equal(a.outcome, b.outcome)
    for x, y in zip(a.hippocampus.model, b.hippocampus.model, strict=True):
        np.testing.assert_array_equal(x, y)
    assert (a.hippocampus.n_experienced > 0) == a.encodes    # nothing reads it: not encoded
