"""Grids in protocol files: expansion, names, seeds that survive a growing grid, a grid equal bit
for bit to the same groups written by hand, the dataset's axis coordinates, validate's design
and run-time estimate, and one-line errors for bad grids."""

from __future__ import annotations

import numpy as np
import pytest
from _shared import MINI, run_main

from hcvstr import ConfigError
from hcvstr.cli import main
from hcvstr.cohort import run_protocol
from hcvstr.protocol import parse_protocol, seed_head
from hcvstr.task import run_subject

# MINI (groups sham and lesion, 2 rats, 4 episodes of phase "one") with a 2 × 2 grid
GRID = MINI + '''
[[grids]]
name = "dose"
agent = { beta = 2.0 }
axes.lesion.hippocampus = [0.0, 0.5]
axes.max_depth = [2, 4]
'''

TWO_PHASES = MINI.replace('''[[phases]]
name = "one"
episodes = 4
goal = "A"
''', '''[[phases]]
name = "one"
episodes = 3
goal = "A"

[[phases]]
name = "two"
episodes = 3
goal = "B"
r_goal = 0.5
''')


def parse(text: str):
    return parse_protocol(text, source="g.toml")


def line_of(text: str, needle: str) -> int:
    return next(i for i, ln in enumerate(text.splitlines(), 1) if needle in ln)


# -- expansion ----------------------------------------------------------------------------------

def test_a_grid_expands_to_the_product_of_its_axes_after_the_groups():
    p = parse(GRID)
    assert [g.name for g in p.groups] == [
        "sham", "lesion",
        "dose-hippocampus=0.0-max_depth=2", "dose-hippocampus=0.0-max_depth=4",
        "dose-hippocampus=0.5-max_depth=2", "dose-hippocampus=0.5-max_depth=4"]
    points = p.groups[2:]
    assert [(g.lesion.hippocampus, g.params.max_depth) for g in points] == [
        (0.0, 2), (0.0, 4), (0.5, 2), (0.5, 4)]
    assert all(g.params.beta == 2.0 and g.grid == "dose" for g in points)     # base key
    assert [g.seed_key for g in points] == [g.name for g in points]
    assert p.groups[0].grid is None and p.groups[0].seed_key is None and p.axes == (
        "lesion.hippocampus", "max_depth")
    assert p.n_subjects == 6 * 2


def test_names_format_the_checked_values_and_strings_bare():
    text = MINI + '''
[[grids]]
name = "pre"
axes.algorithm = ["sarsa", "dyna-q"]
axes.lesion.ventral_striatum = [false, true]
axes.beta = [1]
'''
    names = [g.name for g in parse(text).groups[2:]]
    assert names == ["pre-algorithm=sarsa-ventral_striatum=false-beta=1.0",
                     "pre-algorithm=sarsa-ventral_striatum=true-beta=1.0",
                     "pre-algorithm=dyna-q-ventral_striatum=false-beta=1.0",
                     "pre-algorithm=dyna-q-ventral_striatum=true-beta=1.0"]


def test_a_grid_alone_needs_no_groups_table():
    text = GRID.replace('''[[groups]]
name = "sham"

[[groups]]
name = "lesion"
lesion = { hippocampus = 1.0 }
''', "")
    assert [g.name for g in parse(text).groups][0] == "dose-hippocampus=0.0-max_depth=2"


def test_a_reward_axis_acts_as_the_maze_value_phases_and_the_grid_rewards_win():
    text = TWO_PHASES + '''
[[grids]]
name = "food"
axes.r_goal = [2.0, 3]
axes.max_steps = [20]

[[grids]]
name = "late"
rewards = { one = { r_goal = 0.0 } }
axes.r_goal = [2.0]
'''
    p = parse(text)
    food2, food3, late = p.groups[2:]
    assert food3.name == "food-r_goal=3.0-max_steps=20"
    # phase one takes the axis (it writes no r_goal); phase two keeps its own r_goal = 0.5
    assert [p.group_rewards(3, k).r_goal for k in (0, 1)] == [3.0, 0.5]
    assert [p.group_rewards(3, k).max_steps for k in (0, 1)] == [20, 20]
    assert [p.group_rewards(4, k).r_goal for k in (0, 1)] == [0.0, 0.5]   # the grid's rewards
    assert p.group_rewards(0, 0).r_goal == p.rewards.r_goal                # hand groups: as is


def test_a_lesion_from_skips_the_point_without_a_lesion():
    text = TWO_PHASES + '''
[[grids]]
name = "post"
lesion_from = "two"
axes.lesion.hippocampus = [0.0, 1.0]
'''
    none, full = parse(text).groups[2:]
    assert none.lesion_from is None and full.lesion_from == "two"


# -- seeds --------------------------------------------------------------------------------------

def test_seed_head_is_a_stable_sha256_with_bit_63_set():
    import hashlib
    digest = hashlib.sha256(b"dose-hippocampus=0.5").digest()
    assert seed_head("dose-hippocampus=0.5") == int.from_bytes(digest[:8], "little") | 1 << 63
    assert seed_head("dose-hippocampus=0.5") == 0xFFD7CC3E671F26D8     # pinned: never changes
    # a three-word spawn key: never a hand-written group's (group, subject) key
    ss = np.random.SeedSequence(7, spawn_key=(seed_head("x"), 0))
    assert len(ss.spawn_key) == 2 and ss.spawn_key[0] >= 2 ** 63


def _runs(text: str) -> dict[str, dict]:
    p = parse(text)
    return {g.name: run_subject(p, i, 1).episodes for i, g in enumerate(p.groups)}


def test_growing_an_axis_keeps_the_existing_points_runs():
    small = _runs(GRID)
    grown = _runs(GRID.replace("[0.0, 0.5]", "[0.25, 0.0, 0.5, 1.0]")
                  .replace("[2, 4]", "[2, 3, 4]"))
    assert len(grown) == 2 + 12
    for name, episodes in small.items():
        assert all(np.array_equal(episodes[k], grown[name][k]) for k in episodes), name


def test_hand_written_groups_keep_their_position_seeds():
    p = parse(GRID)
    for i in (0, 1):
        assert p.groups[i].spawn_head(i) == i
    alone, with_grid = _runs(MINI), _runs(GRID)
    for name in ("sham", "lesion"):
        assert all(np.array_equal(alone[name][k], with_grid[name][k]) for k in alone[name])


HAND = MINI + '''
[[groups]]
name = "dose-hippocampus=0.0-max_depth=2"
agent = { beta = 2.0, max_depth = 2 }
lesion = { hippocampus = 0.0 }
seed_key = "dose-hippocampus=0.0-max_depth=2"

[[groups]]
name = "dose-hippocampus=0.0-max_depth=4"
agent = { beta = 2.0, max_depth = 4 }
lesion = { hippocampus = 0.0 }
seed_key = "dose-hippocampus=0.0-max_depth=4"

[[groups]]
name = "dose-hippocampus=0.5-max_depth=2"
agent = { beta = 2.0, max_depth = 2 }
lesion = { hippocampus = 0.5 }
seed_key = "dose-hippocampus=0.5-max_depth=2"

[[groups]]
name = "dose-hippocampus=0.5-max_depth=4"
agent = { beta = 2.0, max_depth = 4 }
lesion = { hippocampus = 0.5 }
seed_key = "dose-hippocampus=0.5-max_depth=4"
'''


def test_a_grid_is_bit_identical_to_its_groups_written_by_hand():
    grid, hand = run_protocol(parse(GRID)), run_protocol(parse(HAND))
    assert set(grid.variables) - set(hand.variables) == {"grid", "hippocampus", "max_depth"}
    for name in hand.variables:
        assert hand[name].dtype == grid[name].dtype, name
        assert np.array_equal(hand[name].values, grid[name].values,
                              equal_nan=hand[name].dtype.kind == "f"), name
    assert (hand["subject"].values == np.arange(12)).all()


# -- the dataset --------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def grid_ds():
    text = GRID + '''
[[grids]]
name = "pre"
axes.algorithm = ["sarsa"]
axes.lesion_from = ["one"]
axes.lesion.ventral_striatum = [true]
'''
    return run_protocol(parse(text))


def test_one_coordinate_per_axis_numeric_where_the_values_are(grid_ds):
    ds = grid_ds
    hip, depth = ds["hippocampus"], ds["max_depth"]
    assert hip.dims == ("subject",) and hip.dtype == np.float64 and depth.dtype == np.float64
    assert np.isnan(hip.values[:4]).all() and np.isnan(hip.values[-2:]).all()
    assert hip.values[4:12].tolist() == [0.0] * 4 + [0.5] * 4
    assert depth.values[4:12].tolist() == [2.0, 2.0, 4.0, 4.0] * 2
    assert ds["grid"].values.tolist() == [""] * 4 + ["dose"] * 8 + ["pre"] * 2
    assert ds["lesion_from"].dtype.kind == "U"
    assert ds["lesion_from"].values.tolist() == [""] * 12 + ["one"] * 2
    assert ds["ventral_striatum"].values[-2:].tolist() == [1.0, 1.0]
    assert ds["algorithm"].values[-1] == "sarsa"          # the algorithm axis: its coordinate
    assert hip.attrs == {"long_name": "grid axis lesion.hippocampus: its value at the subject's "
                                      "grid point (NaN: a group outside the axis's grids)",
                         "units": "1", "grid_axis": "lesion.hippocampus"}
    assert "units" not in ds["lesion_from"].attrs and "units" not in ds["grid"].attrs


def test_groupby_an_axis(grid_ds):
    by = grid_ds["steps"].mean("episode").groupby("hippocampus").mean()
    assert by["hippocampus"].values.tolist() == [0.0, 0.5]
    rats = grid_ds["steps"].where(grid_ds["hippocampus"] == 0.5, drop=True)
    assert rats.sizes["subject"] == 4
    assert float(by.sel(hippocampus=0.5)) == pytest.approx(float(rats.mean()))


def test_a_grid_dataset_survives_the_parts_and_the_file(tmp_path):
    from hcvstr.cohort import run_cohort
    from hcvstr.dataset import read

    p = parse(GRID)
    out = run_cohort(p, tmp_path / "g.nc", jobs=1, progress=False)
    back, memory = read(out), run_protocol(p)
    for name in ("grid", "hippocampus", "max_depth", "steps", "group"):
        assert back[name].equals(memory[name]), name
    assert back["hippocampus"].attrs["grid_axis"] == "lesion.hippocampus"


# -- validate and run ---------------------------------------------------------------------------

def test_validate_prints_the_design_and_an_estimate(tmp_path, capsys):
    path = tmp_path / "g.toml"
    path.write_text(GRID)
    r = run_main(main, ["validate", path], capsys)
    assert r.returncode == 0, r.stderr
    lines = r.stdout.splitlines()
    assert "  design: 6 groups × 2 rats × 4 episodes = 48 rat-episodes" in lines
    assert "    written by hand: sham, lesion" in lines
    assert ("    grid dose: lesion.hippocampus = [0.0, 0.5]; max_depth = [2, 4] (2 × 2 = 4 "
            "points): dose-hippocampus=0.0-max_depth=2, dose-hippocampus=0.0-max_depth=4, "
            "dose-hippocampus=0.5-max_depth=2, dose-hippocampus=0.5-max_depth=4") in lines
    run_time = next(ln for ln in lines if ln.startswith("  run time: about "))
    # the whole protocol (4 episodes) is shorter than a first probe round (6): one round
    assert "serially" in run_time and "with --jobs 2 (an estimate: 12 probe episodes of one " \
        "rat each of sham, dose-hippocampus=0.0-max_depth=2, dose-hippocampus=0.5-max_depth=4" \
        " took " in run_time


def test_validate_without_grids_prints_the_design_and_no_probe(tmp_path, capsys):
    path = tmp_path / "m.toml"
    path.write_text(MINI)
    r = run_main(main, ["validate", path], capsys)
    assert "  design: 2 groups × 2 rats × 4 episodes = 16 rat-episodes" in r.stdout
    assert "run time" not in r.stdout
    r = run_main(main, ["validate", path, "--probe"], capsys)
    assert "  run time: about " in r.stdout


def test_run_refuses_a_grid_of_more_than_a_day_without_yes(tmp_path, capsys, monkeypatch):
    """6 × 10¹⁰ rat-episodes: at the probe's speed in this maze (about 25 µs an episode) weeks."""
    import hcvstr.cohort

    def never(*args, **kwargs):             # the run itself must not start (nor, if it did,
        raise RuntimeError("the run started")   # take weeks here)
    monkeypatch.setattr(hcvstr.cohort, "run_cohort", never)
    huge = GRID.replace("episodes = 4", "episodes = 100000").replace("subjects = 2",
                                                                     "subjects = 100000")
    path, out = tmp_path / "huge.toml", tmp_path / "huge.nc"
    path.write_text(huge)
    r = run_main(main, ["run", path, "-o", out, "--quiet"], capsys)
    assert r.returncode == 2 and r.stdout == ""
    lines = r.stderr.splitlines()
    assert len(lines) == 1
    assert lines[0].startswith(f"{path}: the design (6 groups × 100000 rats × 100000 episodes = "
                               "60000000000 rat-episodes) would take about ")
    assert "days on 1 process at a short probe's speed, more than a day; pass --yes to run it" \
        in lines[0]
    assert list(tmp_path.iterdir()) == [path]
    with pytest.raises(RuntimeError, match="the run started"):      # --yes: no refusal
        main(["run", str(path), "-o", str(out), "--quiet", "--yes"])


# -- bad grids ----------------------------------------------------------------------------------

AXES = ("a grid axis is any [agent] key (algorithm: the preset), a reward key of [maze] (r_goal, "
        "r_obs, r_0, lam, sigma, reward_form, shaping_gamma, r_wrong, max_steps), "
        "lesion.hippocampus, lesion.ventral_striatum, lesion.dorsal_striatum or lesion_from")
BAD = [  # (id, old, new, line of, expected after "file:line: ")
    ("unknown-axis", "axes.max_depth", "axes.max_dpeth", "max_dpeth",
     f"grids[0].axes.max_dpeth: unknown axis (did you mean 'max_depth'?); {AXES}"),
    ("wrong-table", "axes.max_depth = [2, 4]", "axes.moves = [4, 8]", "axes.moves",
     "grids[0].axes.moves: not a key a grid can vary (moves is a [maze] key, not a key of "
     f"grids[0].axes (e.g. [maze] moves = 4)); {AXES}"),
    ("area-without-lesion", "axes.lesion.hippocampus", "axes.hippocampus", "axes.hippocampus",
     "grids[0].axes.hippocampus: unknown axis; a lesioned area is the axis lesion.hippocampus "
     "(e.g. axes.lesion.hippocampus = [0.5, ...])"),
    ("area-typo", "axes.lesion.hippocampus", "axes.lesion.hipocampus", "hipocampus",
     f"grids[0].axes.lesion.hipocampus: unknown axis (did you mean 'lesion.hippocampus'?); "
     f"{AXES}"),
    ("empty-axis", "[2, 4]", "[]", "axes.max_depth",
     "grids[0].axes.max_depth: expected a non-empty list of values (each value one point of "
     "the grid), got [] (e.g. axes.max_depth = [8, ...])"),
    ("bad-fraction", "[0.0, 0.5]", "[0.0, 1.5]", "axes.lesion",
     "grids[0].axes.lesion.hippocampus: value 2 of the axis, 1.5: expected the fraction of "
     "place cells silenced, a number in [0, 1], got 1.5 (e.g. axes.lesion.hippocampus = "
     "[0.5, ...])"),
    ("bad-depth", "[2, 4]", "[2, -4]", "axes.max_depth",
     "grids[0].axes.max_depth: value 2 of the axis, -4: expected an integer >=0, got -4 "
     "(e.g. axes.max_depth = [8, ...])"),
    ("bad-preset", "axes.max_depth = [2, 4]", 'axes.algorithm = ["sarsa", "sarza"]',
     "axes.algorithm", "grids[0].axes.algorithm: value 2 of the axis, 'sarza': expected one of "
     "sarsa, q-learning, dyna-q, dyna-q-plus, vte-dyna-q, vte-dyna-q-printed, vte-no-certainty, "
     "no-sweep, gated-no-sweep, gated-dyna-q, got 'sarza' (did you mean 'sarsa'?) (e.g. "
     'axes.algorithm = ["sarsa", ...])'),
    ("same-value-twice", "[0.0, 0.5]", "[0.5, 0.50]", "axes.lesion",
     "grids[0].axes.lesion.hippocampus: value 2 of the axis, 0.5, is value 1 again; each value "
     "of an axis is one point (e.g. axes.lesion.hippocampus = [0.5, ...])"),
    ("duplicate-after-expansion", 'name = "lesion"\n',
     'name = "dose-hippocampus=0.5-max_depth=4"\n', "GRID-NAME",
     "grids[0].name: point 'dose-hippocampus=0.5-max_depth=4' of this grid has the name of "
     'groups[1]; group names must be unique once the grids expand (rename one, e.g. name = '
     '"dose-2")'),
    ("grid-named-like-a-group", 'name = "dose"', 'name = "sham"', "GRID-NAME",
     "grids[0].name: grid name 'sham' is also the name of groups[0]; a grid needs a name of "
     'its own (e.g. name = "sham-grid")'),
    ("axis-key-in-the-grid", "agent = { beta = 2.0 }", "beta = 2.0", "beta = 2.0",
     "grids[0].beta: beta is an [agent] key, not a [[grids]] key (e.g. [agent] beta = 0.5, or "
     "as an axis of this grid axes.beta = [0.5, ...])"),
    ("no-axes", "axes.lesion.hippocampus = [0.0, 0.5]\naxes.max_depth = [2, 4]\n", "",
     "[[grids]]", "grids[0]: missing key 'axes' (e.g. axes.lesion.hippocampus = [0.0, 0.5, "
                  "1.0])"),
]


@pytest.mark.parametrize("old, new, where, expected", [c[1:] for c in BAD],
                         ids=[c[0] for c in BAD])
def test_a_bad_grid_is_one_line_exit_2_and_nothing_written(tmp_path, capsys, old, new, where,
                                                           expected):
    text = GRID.replace(old, new, 1)
    # GRID-NAME: the grid's name line (the line after its header)
    line = line_of(text, "[[grids]]") + 1 if where == "GRID-NAME" else line_of(text, where)
    path, out = tmp_path / "bad.toml", tmp_path / "out.nc"
    path.write_text(text)
    with pytest.raises(ConfigError) as err:
        parse_protocol(text, source=str(path))
    assert str(err.value) == f"{path}:{line}: {expected}"
    for command in (["validate", path], ["run", path, "-o", out, "--quiet"]):
        r = run_main(main, command, capsys)
        assert (r.returncode, r.stdout, r.stderr) == (2, "", f"{path}:{line}: {expected}\n")
    assert list(tmp_path.iterdir()) == [path]


def test_a_protocol_without_groups_or_grids_is_refused():
    text = MINI.replace('''[[groups]]
name = "sham"

[[groups]]
name = "lesion"
lesion = { hippocampus = 1.0 }
''', "")
    with pytest.raises(ConfigError, match=r"^g\.toml: missing key 'groups' \(e\.g\. \[\[groups\]\] "
                                          r'name = "sham", or a \[\[grids\]\] table: '):
        parse(text)


def test_an_unread_axis_is_warned_once_at_the_axis(recwarn):
    from hcvstr.params import UnreadParameterWarning

    text = MINI + '''
[[grids]]
name = "s"
agent = { algorithm = "sarsa" }
axes.max_depth = [2, 4]
'''
    parse(text)
    found = [str(w.message) for w in recwarn if issubclass(w.category, UnreadParameterWarning)]
    assert len(found) == 1 and found[0].startswith(
        f"g.toml:{line_of(text, 'axes.max_depth')}: grids[0].axes.max_depth: not read by "
        "preset sarsa, so max_depth = 2 has no effect")


def test_the_docs_example_expands_as_the_docs_say():
    from _shared import DOCS

    text = (DOCS / "protocols.md").read_text()
    section = text[text.index("## Grids: parameter and lesion studies"):]
    example = section[section.index("```toml\n") + 8:section.index("```\n")]
    p = parse_protocol(example, source="dose-mini.toml")
    names = [g.name for g in p.groups]
    assert len(names) == 11 and names[:3] == ["sham", "dose-hippocampus=0.0-max_depth=4",
                                              "dose-hippocampus=0.0-max_depth=8"]
    assert names[3] == "dose-hippocampus=0.25-max_depth=4" and names[-1] == \
        "dose-hippocampus=1.0-max_depth=8"
    assert "design: 11 groups × 10 rats × 100 episodes = 11000 rat-episodes" in section
    point = p.groups[3]
    assert point.params.sweep_cert_thr == 0.2 and point.lesion.hippocampus == 0.25
    # the hand-written version the docs show gives the same group
    snippet = section[section.index("  [[groups]]"):].split("  ```")[0].replace("\n  ", "\n")
    hand = (example.split("[[grids]]")[0] + snippet.strip()
            + "\n\n[cohort]\nsubjects = 10\nseed = 1\n")
    q = parse_protocol(hand, source="hand.toml")
    twin = next(g for g in q.groups if g.grid is None and g.name == point.name)
    assert (twin.params, twin.lesion, twin.spawn_head(1)) == (point.params, point.lesion,
                                                              point.spawn_head(3))
