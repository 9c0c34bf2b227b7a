"""Protocol files: the validator's messages, the task forms, and every shipped protocol runs."""

import dataclasses
import re

import numpy as np
import pytest
import xarray as xr
from _shared import DOCS, MINI

from hcvstr import ConfigError
from hcvstr.cohort import run_cohort
from hcvstr.dataset import VARIABLES
from hcvstr.params import AgentParams, UnreadParameterWarning
from hcvstr.protocol import load_protocol, parse_protocol, shipped_protocols
from hcvstr.task import run_subject
from hcvstr.worlds import shortest_path_length

BASE = MINI

AGENT_KEYS = ", ".join(["algorithm"] + [f.name for f in dataclasses.fields(AgentParams)])
ALGORITHMS = ("sarsa, q-learning, dyna-q, dyna-q-plus, vte-dyna-q, vte-dyna-q-printed, "
              "vte-no-certainty, no-sweep, gated-no-sweep, gated-dyna-q")

BAD = [  # (id, old text, new text, expected message with {f} for the file)
    ("unknown-key", 'goal = "A"', 'goall = "A"',
     "{f}:21: phases[0].goall: unknown key (did you mean 'goal'?); expected one of name, "
     "episodes, goal, goals, switch, cued_goals, start, trial_ends, layout, r_goal, r_obs, r_0, "
     "lam, sigma, reward_form, shaping_gamma, r_wrong, max_steps"),
    ("goal-not-a-place", 'goal = "A"', 'goal = "D"',
     "{f}:21: phases[0].goal: expected a named place of the maze ('A', 'B'), got 'D' "
     '(e.g. goal = "A")'),
    ("goal-is-start", 'goal = "A"', 'goal = "S"',
     "{f}:21: phases[0].goal: expected a named place of the maze ('A', 'B'), got 'S' "
     '(e.g. goal = "A")'),
    ("negative-episodes", "episodes = 4", "episodes = -5",
     "{f}:20: phases[0].episodes: expected an integer >= 1, got -5 (e.g. episodes = 50)"),
    ("episodes-as-string", "episodes = 4", 'episodes = "4"',
     "{f}:20: phases[0].episodes: expected an integer >= 1, got '4' (e.g. episodes = 50)"),
    ("negative-subjects", "subjects = 2", "subjects = -2",
     "{f}:31: cohort.subjects: expected an integer >= 1, got -2 (e.g. subjects = 10)"),
    ("missing-seed", "seed = 7\n", "",
     "{f}:30: cohort: missing key 'seed' (e.g. seed = 2024)"),
    ("unknown-table", "[protocol]", "[protocl]",
     "{f}:1: protocl: unknown key (did you mean 'protocol'?); expected one of protocol, maze, "
     "agent, phases, groups, grids, cohort, record"),
    ("unknown-algorithm", 'algorithm = "vte-dyna-q"', 'algorithm = "vte-dynaq"',
     f"{{f}}:15: agent.algorithm: expected one of {ALGORITHMS}, got 'vte-dynaq' (did you mean "
     "'vte-dyna-q'?) (e.g. algorithm = \"vte-dyna-q\")"),
    ("unknown-group-algorithm", 'name = "sham"\n',
     'name = "sham"\nagent = { algorithm = "sarsaa" }\n',
     f"{{f}}:25: groups[0].agent.algorithm: expected one of {ALGORITHMS}, got 'sarsaa' (did you "
     "mean 'sarsa'?) (e.g. algorithm = \"vte-dyna-q\")"),
    ("unknown-parameter", "alpha = 0.1", "alpah = 0.1",
     f"{{f}}:16: agent.alpah: unknown key (did you mean 'alpha'?); expected one of {AGENT_KEYS}"),
    ("wrong-parameter-type", "alpha = 0.1", 'alpha = "fast"',
     "{f}:16: agent.alpha: expected a number in (0,1], got 'fast' (e.g. alpha = 0.1)"),
    ("negative-kappa", 'algorithm = "vte-dyna-q"\nalpha = 0.1',
     'algorithm = "dyna-q-plus"\nkappa = -0.01',
     "{f}:16: agent.kappa: expected a number >=0, got -0.01 (e.g. kappa = 0.001)"),
    ("negative-group-kappa", 'name = "sham"\n',
     'name = "sham"\nagent = { algorithm = "dyna-q-plus", kappa = -1 }\n',
     "{f}:25: groups[0].agent.kappa: expected a number >=0, got -1 (e.g. kappa = 0.001)"),
    ("kappa-as-string", "alpha = 0.1", 'kappa = "small"',
     "{f}:16: agent.kappa: expected a number >=0, got 'small' (e.g. kappa = 0.001)"),
    ("unknown-lesion", "hippocampus = 1.0", "hipocampus = 1.0",
     "{f}:28: groups[1].lesion.hipocampus: unknown area (did you mean 'hippocampus'?); "
     "lesionable: hippocampus, ventral_striatum, dorsal_striatum "
     "(e.g. lesion = { hippocampus = 1.0 })"),
    ("lesion-out-of-range", "hippocampus = 1.0", "hippocampus = 1.5",
     "{f}:28: groups[1].lesion.hippocampus: expected the fraction of place cells silenced, a "
     "number in [0, 1], got 1.5 (e.g. lesion = { hippocampus = 1.0 })"),
    ("duplicate-group", 'name = "lesion"', 'name = "sham"',
     "{f}:27: groups[1].name: group name 'sham' used twice; each group needs its own name "
     '(e.g. name = "lesion")'),
    ("unreachable-place", "#A.C.B#", "#A.C#B#",
     "{f}:5: maze.layout: row 2, column 6: place 'B' cannot be reached from S (diagonals may "
     "not cut a corner of an obstacle)"),
    ("negative-max-steps", "max_steps = 50", "max_steps = -50",
     "{f}:12: maze.max_steps: expected an integer >0, got -50 (e.g. max_steps = 500)"),
    ("mover-on-a-wall", "max_steps = 50\n",
     "max_steps = 50\n\n[[maze.movers]]\nsize = [1, 1]\ntrack = [[1, 2], [2, 2]]\n",
     "{f}:14: maze.movers[0].track: the block covers row 3, column 2, which is an obstacle or "
     "off the maze; a track must run over free cells only"),
    ("bad-toml", "episodes = 4", "episodes = ",
     "{f}:20: not valid TOML: Invalid value (column 12)"),
    ("trial-ends", 'goal = "A"\n', 'goal = "A"\ntrial_ends = "at-end"\n',
     '{f}:22: phases[0].trial_ends: expected one of "at-goal", "at-choice", got \'at-end\' '
     '(e.g. trial_ends = "at-choice")'),
    ("goals-without-switch", 'goal = "A"', 'goals = ["A", "B"]',
     "{f}:18: phases[0]: goals = [...] needs a switch rule (e.g. switch = { "
     "after_consecutive_correct = 5 } or switch = { every = 20 })"),
    ("switch-zero", 'goal = "A"', 'goals = ["A", "B"]\nswitch = { every = 0 }',
     "{f}:22: phases[0].switch.every: expected an integer >= 1, got 0 (e.g. every = 20)"),
    ("two-goal-kinds", 'goal = "A"', 'goal = "A"\ncued_goals = ["A", "B"]',
     "{f}:18: phases[0]: expected exactly one of goal, goals or cued_goals, got goal, "
     'cued_goals (e.g. goal = "A")'),
    ("start-is-goal", 'goal = "A"\n', 'goal = "A"\nstart = ["S", "A"]\n',
     "{f}:22: phases[0].start: expected starts that are never the goal, got 'A', also in goal "
     '(e.g. start = "S")'),
    ("record-out-of-range", "seed = 7\n", "seed = 7\n\n[record]\nepisodes = [0, 9]\n",
     "{f}:35: record.episodes: expected a list of episode indices in -4 … 3, got [0, 9] "
     "(e.g. episodes = [0, 49, 50, -1])"),
]


def write(tmp_path, text, name="bad.toml"):
    path = tmp_path / name
    path.write_text(text)
    return path


def test_dyna_q_plus_and_kappa_are_accepted_in_agent_and_group_tables(tmp_path):
    text = BASE.replace('algorithm = "vte-dyna-q"\nalpha = 0.1',
                        'algorithm = "dyna-q-plus"\nkappa = 0.002', 1)
    text = text.replace('name = "sham"\n', 'name = "sham"\nagent = { kappa = 0 }\n', 1)
    text = text.replace('name = "lesion"\n',
                        'name = "lesion"\nagent = { algorithm = "dyna-q" }\n', 1)
    # the sham group overrides [agent]'s kappa, so only dyna-q takes it, which never reads it
    with pytest.warns(UnreadParameterWarning, match=r"agent\.kappa: not read by preset dyna-q,"):
        p = load_protocol(write(tmp_path, text, "plus.toml"))
    assert p.agent.kappa == 0.002
    (sham, lesion) = p.groups
    assert sham.algorithm == "dyna-q-plus" and sham.params.kappa == 0.0
    assert lesion.algorithm == "dyna-q" and lesion.params.kappa == 0.002


def test_base_protocol_is_valid(tmp_path):
    p = load_protocol(write(tmp_path, BASE, "mini.toml"))
    assert p.name == "mini" and p.n_episodes == 4 and p.n_subjects == 4
    assert [g.name for g in p.groups] == ["sham", "lesion"]
    assert p.groups[1].lesion.hippocampus == 1.0 and p.groups[0].algorithm == "vte-dyna-q"


@pytest.mark.parametrize("old, new, expected", [case[1:] for case in BAD],
                         ids=[case[0] for case in BAD])
def test_bad_protocol_message(tmp_path, old, new, expected):
    assert old in BASE
    path = write(tmp_path, BASE.replace(old, new, 1))
    with pytest.raises(ConfigError) as err:
        load_protocol(path)
    assert str(err.value) == expected.replace("{f}", str(path))
    assert "\n" not in str(err.value)


def test_missing_protocol_names_the_shipped_ones():
    with pytest.raises(ConfigError, match=r"^tmaze_reversl: no such protocol file or shipped "
                                          r"protocol \(did you mean 'tmaze_reversal'\?\); "
                                          r"shipped: bett2012"):
        load_protocol("tmaze_reversl")


def test_protocol_file_is_never_evaluated(tmp_path):
    text = BASE.replace('name = "mini"', 'name = "__import__(\'os\').system(\'false\')"')
    assert load_protocol(write(tmp_path, text)).name.startswith("__import__")


# -- the task forms -----------------------------------------------------------------------------

PLUS = BASE.replace('''#######
#A.C.B#
###.###
###S###
#######''', '''#######
###N###
#W.C.E#
###.###
###S###
#######''')


def run_one(text, group=0, subject=0):
    p = parse_protocol(text, source="t.toml")
    return p, run_subject(p, group, subject)


def test_serial_reversal_after_consecutive_correct_moves_the_goal_after_the_criterion():
    text = PLUS.replace('episodes = 4\ngoal = "A"', 'episodes = 60\ngoals = ["W", "N", "E"]\n'
                        'switch = { after_consecutive_correct = 3 }\ntrial_ends = "at-choice"')
    switched = 0
    for subject in (0, 1):
        # subject 0 is never rewarded in 60 trials (sure of N from its second trial: the
        # never-rewarded certainty that docs/model.md lists as a known limitation)
        _, run = run_one(text, 0, subject)
        goal, correct = run.episodes["goal"], run.episodes["choice"] == run.episodes["goal"]
        streak, expected = 0, ["W"]
        order = ["W", "N", "E"]
        for k in range(len(goal) - 1):
            streak = streak + 1 if correct[k] else 0
            if streak == 3:
                streak = 0
                expected.append(order[(order.index(expected[-1]) + 1) % 3])
            else:
                expected.append(expected[-1])
        assert list(goal) == expected
        switched += len(set(goal)) > 1
    assert switched, "no reversal happened in 60 trials"


def test_serial_reversal_every_n():
    text = PLUS.replace('episodes = 4\ngoal = "A"', 'episodes = 10\ngoals = ["W", "E"]\n'
                        "switch = { every = 3 }")
    _, run = run_one(text)
    assert "".join(run.episodes["goal"]) == "WWWEEEWWWE"


def test_at_choice_trials_end_at_the_first_named_place():
    text = PLUS.replace('goal = "A"', 'goal = "E"\ntrial_ends = "at-choice"').replace(
        "episodes = 4", "episodes = 30")
    _, run = run_one(text)
    ep = run.episodes
    ended = ep["choice"] != ""
    assert ended.any()
    assert np.array_equal(ep["reached_goal"][ended], ep["choice"][ended] == "E")


def test_cued_goals_draw_a_cue_per_trial_and_set_the_context():
    text = PLUS.replace('goal = "A"', 'cued_goals = ["W", "E"]\ntrial_ends = "at-choice"').replace(
        "episodes = 4", "episodes = 40")
    p, run = run_one(text)
    assert p.cues == ("W", "E")
    goal, ctx = run.episodes["goal"], run.episodes["context"]
    assert set(goal) == {"W", "E"}
    assert np.array_equal(ctx, np.where(goal == "W", 1, 2))


def test_start_lists_are_drawn_per_trial():
    text = PLUS.replace('goal = "A"', 'goal = "E"\nstart = ["S", "N"]').replace(
        "episodes = 4", "episodes = 30")
    _, run = run_one(text)
    assert set(run.episodes["start"]) == {"S", "N"}


def test_a_subject_depends_only_on_seed_group_and_index():
    p = parse_protocol(BASE, source="t.toml")
    a, b = run_subject(p, 1, 1), run_subject(p, 1, 1)
    c = run_subject(p, 1, 0)
    assert all(np.array_equal(a.episodes[k], b.episodes[k]) for k in a.episodes)
    assert not np.array_equal(a.episodes["total_reward"], c.episodes["total_reward"])


def test_shortened_keeps_recorded_positions_within_phases():
    text = BASE.replace("episodes = 4", "episodes = 100") + "\n[record]\nepisodes = [0, 49, -1]\n"
    p = parse_protocol(text, source="t.toml").shortened(episodes_scale=0.1, subjects=1)
    assert p.n_episodes == 10 and p.record == (0, 4, 9) and p.subjects == 1


# -- shipped protocols --------------------------------------------------------------------------

def test_every_shipped_protocol_is_listed():
    assert set(shipped_protocols()) == {
        "tmaze_sweep_vs_nosweep", "tmaze_reversal", "bett2012_spatial_reversal",
        "bett2012_visual_discrimination", "huang2024_static", "huang2024_dynamic",
        "tolman1930_latent_learning", "tolman1930_detour", "hippocampal_dose_response"}


@pytest.mark.parametrize("name", ["huang2024_static", "huang2024_dynamic"])
def test_huang_mazes_best_path_is_70_to_78_steps(name):
    p = load_protocol(name)
    lay = p.layout
    assert 70 <= shortest_path_length(lay.free, lay.start, lay.places["G"]) <= 78
    assert p.n_episodes == 1500 and p.subjects == 10
    assert [g.algorithm for g in p.groups] == ["sarsa", "dyna-q", "vte-no-certainty",
                                               "vte-dyna-q", *CONTROLS["huang"]]


#: The controls of the model, after the paper's groups (so that those keep their seeds).
CONTROLS = {"tmaze": ["gated-no-sweep", "vte-dyna-q-printed"],
            "huang": ["gated-dyna-q", "gated-no-sweep", "vte-dyna-q-printed"]}
_CONTROLLED = {"tmaze_sweep_vs_nosweep": (["vte-dyna-q", "no-sweep"], CONTROLS["tmaze"]),
               "huang2024_static": (["sarsa", "dyna-q", "vte-no-certainty", "vte-dyna-q"],
                                    CONTROLS["huang"]),
               "huang2024_dynamic": (["sarsa", "dyna-q", "vte-no-certainty", "vte-dyna-q"],
                                     CONTROLS["huang"])}


@pytest.mark.parametrize("name", sorted(_CONTROLLED))
def test_controls_follow_the_papers_groups_and_share_the_agent_table(name):
    """The paper's groups come first, as before the controls (a rat's seed derives from its
    group's position); a certain_choice written in [agent] reaches the model and every gated
    control alike, so that the ablation runs the model's choice rule."""
    paper, controls = _CONTROLLED[name]
    p = load_protocol(name)
    assert [g.name for g in p.groups] == [*paper, *controls]
    assert all(g.name == g.algorithm for g in p.groups)       # the findings' by = "algorithm"
    text = p.text.replace("[agent]\n", '[agent]\ncertain_choice = "greedy-if-paid"\n', 1)
    groups = {g.name: g for g in parse_protocol(text, source=f"{name}.toml").groups}
    for g in ("vte-dyna-q", *[c for c in controls if c.startswith("gated-")]):
        assert groups[g].params.certain_choice == "greedy-if-paid", g
    shipped = {g.name: g.params.certain_choice for g in p.groups}
    assert {shipped[g] for g in ("vte-dyna-q", *controls) if g.startswith(("vte-dyna-q",
                                                                         "gated-"))
            and g != "vte-dyna-q-printed"} == {shipped["vte-dyna-q"]}


@pytest.mark.parametrize("name", sorted(_CONTROLLED))
def test_the_printed_group_runs_every_literal_value(name):
    """Nothing in the shipped [agent] tables overrides a literal reading of the printed model."""
    printed = next(g for g in load_protocol(name).groups if g.algorithm == "vte-dyna-q-printed")
    for key, value in AgentParams.literal_values().items():
        assert getattr(printed.params, key) == value, key


def test_huang_dynamic_has_three_half_speed_3x3_movers():
    movers = load_protocol("huang2024_dynamic").movers
    assert len(movers) == 3 and all(m.size == (3, 3) and m.speed == 0.5 for m in movers)


def test_bett_protocols_compare_sham_and_lesion():
    for name in ("bett2012_spatial_reversal", "bett2012_visual_discrimination"):
        p = load_protocol(name)
        assert [g.lesion.hippocampus for g in p.groups] == [0.0, 1.0]
        assert all(ph.trial_ends == "at-choice" for ph in p.phases)
    sr = load_protocol("bett2012_spatial_reversal").phases[0]
    assert len(sr.goals) == 3 and sr.switch.rule == "after_consecutive_correct"
    vd = load_protocol("bett2012_visual_discrimination").phases
    assert [len(ph.goals) for ph in vd] == [2, 3] and all(ph.cued for ph in vd)


def documented_names():
    text = (DOCS / "datasets.md").read_text()
    return set(re.findall(r"^\| `(\w+)`", text, flags=re.M)) | {
        n for pair in re.findall(r"^\| `(\w+)`, `(\w+)`", text, flags=re.M) for n in pair}


@pytest.mark.parametrize("name", sorted(shipped_protocols()))
def test_shipped_protocol_runs_shortened(tmp_path, name):
    p = load_protocol(name).shortened(subjects=1, episodes_scale=0.01)
    out = run_cohort(p, tmp_path / f"{name}.nc", progress=False)
    with xr.open_dataset(out) as ds:
        assert ds.sizes["subject"] == len(p.groups) and ds.sizes["episode"] == p.n_episodes
        assert ds.attrs["protocol"] == p.text and ds.attrs["protocol_name"] == p.name
        assert ds.attrs["episodes_scale"] == 0.01
        for var in ds.variables.values():                 # CF: no units on strings
            assert "long_name" in var.attrs
            assert ("units" in var.attrs) == (var.dtype.kind not in "OUS")
        names = set(ds.variables) | set(ds.dims)
    documented = documented_names()
    assert names <= documented, f"undocumented in docs/datasets.md: {names - documented}"
    assert set(VARIABLES) <= documented


def test_docs_protocols_md_documents_every_key():
    from hcvstr import protocol as proto

    text = (DOCS / "protocols.md").read_text()
    keys = (*proto._PROTOCOL_KEYS, *proto._MAZE_KEYS, "size", "track", "speed", "algorithm",
            *proto._PHASE_KEYS, *proto._SWITCH_KEYS, *proto._GROUP_KEYS, *proto._COHORT_KEYS,
            *proto._RECORD_KEYS, *proto.TRIAL_ENDS, "hippocampus", "ventral_striatum",
            "dorsal_striatum")
    missing = [k for k in keys if not re.search(rf"`[^`\n]*(?<![\w-]){k}(?![\w-])", text)]
    missing += [t for t in proto._TABLES if f"[{t}]" not in text]
    assert not missing, f"docs/protocols.md does not document {missing}"
