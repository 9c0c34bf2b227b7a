"""Issue 11's protocol keys: ``[maze] moves``, ``[[phases]] layout``, per-phase rewards and
``lesion_from`` — exact, hand-checkable behaviour, one-line errors, and run-to-run identity."""

from __future__ import annotations

import numpy as np
import pytest
import xarray as xr

from hcvstr import ConfigError, GridWorld, Rat
from hcvstr.cli import main
from hcvstr.cohort import run_cohort, run_protocol
from hcvstr.dataset import lesion_active, read
from hcvstr.hippocampus import Hippocampus
from hcvstr.protocol import parse_protocol
from hcvstr.task import run_subject
from hcvstr.ventral_striatum import CERT_ENTROPY, CERT_MARGIN, certainty
from hcvstr.worlds import ACTIONS, resolve_move

N, NE, E, SE, S, SW, W, NW = range(8)

# The example of docs/protocols.md ("Example: all four together") with a [record] table.
# Cells (x, y): S (1,1), the short corridor (2,1) (3,1) (4,1), A (5,1); the long way round runs
# down column 1, along row 3 and up column 5. The test phase closes (3,1): the short way is
# blocked, and A stays reachable the long way. tests cite its line numbers: keep them.
DETOUR = '''[protocol]
name = "detour-mini"
description = "4-move maze: unrewarded exploration, training, then a blocked corridor"

[maze]
layout = """
#######
#S...A#
#.###.#
#.....#
#######
"""
moves = 4                     # N, E, S, W
max_steps = 60

[[phases]]
name = "explore"              # unrewarded: trials still end at A
episodes = 10
goal = "A"
r_goal = 0.0

[[phases]]
name = "train"
episodes = 10
goal = "A"

[[phases]]
name = "test"                 # the short corridor is blocked
episodes = 5
goal = "A"
layout = """
#######
#S.#.A#
#.###.#
#.....#
#######
"""

[[groups]]
name = "sham"

[[groups]]
name = "post-lesion"
lesion = { hippocampus = 1.0 }
lesion_from = "test"          # intact until the test phase

[cohort]
subjects = 2
seed = 1

[record]
episodes = [19, 20]
'''
MAZE = '''#######
#S...A#
#.###.#
#.....#
#######'''
BLOCKED = '''#######
#S.#.A#
#.###.#
#.....#
#######'''


@pytest.fixture(scope="module")
def detour():
    return parse_protocol(DETOUR, source="detour.toml")


@pytest.fixture(scope="module")
def detour_ds(detour):
    return run_protocol(detour)


def write(tmp_path, text, name="bad.toml"):
    path = tmp_path / name
    path.write_text(text)
    return path


# -- moves = 4 ------------------------------------------------------------------------------------

ROOM = """\
#######
#.....#
#..S..#
#.....#
#....A#
#######"""


def test_four_moves_mask_every_diagonal_and_seed_minus_infinity_there():
    w4, w8 = GridWorld(ROOM, moves=4), GridWorld(ROOM)
    assert w4.actions == (N, E, S, W) and w8.actions == tuple(range(8))
    assert not w4.choosable_cell[:, [NE, SE, SW, NW]].any()
    assert w4.choosable_cell[:, [N, E, S, W]].all()
    assert w8.choosable_cell[w8.start_cell].all()            # open around S: all eight
    rat = Rat(w4, "dyna-q", rng=np.random.default_rng(0))
    assert np.isneginf(rat.Q[:, [NE, SE, SW, NW]]).all()
    assert np.isneginf(rat.hippocampus.r_hat[:, [NE, SE, SW, NW]]).all()
    assert (rat.Q[:, [N, E, S, W]] == 0).all()


@pytest.mark.parametrize("algorithm", ["sarsa", "q-learning", "dyna-q", "vte-dyna-q",
                                       "vte-no-certainty", "no-sweep"])
def test_no_preset_ever_takes_a_diagonal_with_four_moves(algorithm):
    world = GridWorld(ROOM, moves=4, rewards={"max_steps": 80})
    rat = Rat(world, algorithm, rng=np.random.default_rng(3))
    hist = rat.train(15, "A", record=True)
    actions = np.concatenate([tr["action"] for tr in hist.traces.values()])
    assert set(np.unique(actions)) <= {N, E, S, W}
    branches = np.concatenate([tr["branch_states"] for tr in hist.traces.values()])
    assert (branches[:, [NE, SE, SW, NW]] == -1).all(), "a sweep branch starts diagonally"
    ep = hist.episodes
    # 1 per move, 0 per collision: the path is a whole number of orthogonal moves
    np.testing.assert_array_equal(ep["path_length"], ep["steps"] - ep["collisions"])


def test_certainty_is_normalised_by_the_four_moves():
    world = GridWorld(ROOM, moves=4)
    valid = world.choosable_cell[world.start_cell]
    assert valid.sum() == 4
    values = np.full(8, -np.inf)
    values[[N, E, S, W]] = [1.0, 1.0, 0.0, 0.0]
    # two equally good moves among four: 1 − log 2 / log 4 = 1/2 (among eight it would be 2/3)
    assert certainty(values, valid, 1000.0, CERT_ENTROPY) == pytest.approx(0.5, abs=1e-12)
    values[[N, E, S, W]] = 0.0                                   # four equal moves: 0
    assert certainty(values, valid, 1.0, CERT_ENTROPY) == pytest.approx(0.0, abs=1e-12)
    values[[N, E, S, W]] = [np.log(3.0), 0.0, 0.0, 0.0]        # p = 1/2, 1/6, 1/6, 1/6
    assert certainty(values, valid, 1.0, CERT_MARGIN) == pytest.approx(1 / 3, abs=1e-12)


def test_four_move_dataset_names_four_actions(detour_ds):
    ds = detour_ds
    assert ds.attrs["moves"] == 4
    assert list(ds["branch"].values) == [N, E, S, W] and ds.sizes["branch"] == 4
    for name in ("traj_action", "branch"):
        assert ds[name].attrs["flag_meanings"] == "N E S W"
        assert list(ds[name].attrs["flag_values"]) == [0, 2, 4, 6]
    taken = ds["traj_action"].values
    assert set(np.unique(taken)) <= {-1, N, E, S, W}
    np.testing.assert_array_equal(ds.path_length, ds.steps - ds.collisions)


def test_eight_move_datasets_carry_no_moves_attribute(tmp_path, mini):
    ds = run_protocol(str(mini))
    assert "moves" not in ds.attrs and "lesion_active" not in ds and "area" not in ds.dims


def test_gym_four_moves_is_discrete_4_with_a_mask_of_4():
    gymnasium = pytest.importorskip("gymnasium")
    import hcvstr.gym  # noqa: F401

    env = gymnasium.make("hcvstr/GridMaze-v0", moves=4)      # the T-maze, S at (3, 4)
    assert env.action_space == gymnasium.spaces.Discrete(4)
    assert env.unwrapped.actions == (N, E, S, W)
    _, info = env.reset(seed=0)
    assert info["action_mask"].tolist() == [1, 1, 1, 1] and info["xy"] == (3, 4)
    _, r, _, _, info = env.step(0)                               # N to (3, 3)
    assert info["xy"] == (3, 3) and not info["collided"]
    _, r, _, _, info = env.step(1)                               # E: a wall at (4, 3)
    assert info["xy"] == (3, 3) and info["collided"] and r == -1.0
    assert info["action_mask"].shape == (4,)
    with pytest.raises(ValueError, match=r"0\.\.3 \(N, E, S, W\)"):
        env.step(4)


# -- [[phases]] layout ----------------------------------------------------------------------------

def test_the_states_are_the_cells_open_in_any_phase(detour):
    world = detour.world()
    assert world.n_cells == int(detour.layout.free.sum()) == 12   # BLOCKED only closes a cell
    everywhere = parse_protocol(DETOUR.replace('goal = "A"\nr_goal = 0.0',
                                               f'goal = "A"\nlayout = """\n{BLOCKED}\n"""'),
                                source="t.toml")
    # all but the train phase are blocked: still the union, the train phase's cells
    assert everywhere.world().n_cells == 12
    all_blocked = DETOUR.replace('goal = "A"\nr_goal = 0.0',
                                 f'goal = "A"\nlayout = """\n{BLOCKED}\n"""').replace(
        'name = "train"\nepisodes = 10\ngoal = "A"',
        f'name = "train"\nepisodes = 10\ngoal = "A"\nlayout = """\n{BLOCKED}\n"""')
    assert parse_protocol(all_blocked, source="t.toml").world().n_cells == 11


def test_a_cell_a_phase_closes_is_an_obstacle_there(detour):
    world = detour.world()
    open_maze, blocked = detour.phase_maze(world, 1), detour.phase_maze(world, 2)
    assert open_maze is world.maze
    c = int(world.cell_of[1, 2])                                 # (2, 1), west of the block
    empty = np.zeros_like(world.occ)
    nxt, hit = resolve_move(c, E, world.cell_x, world.cell_y, open_maze.cell_of, empty)
    assert (world.cell_x[nxt], world.cell_y[nxt], hit) == (3, 1, False)
    nxt, hit = resolve_move(c, E, world.cell_x, world.cell_y, blocked.cell_of, empty)
    assert (nxt, hit) == (c, True)
    assert blocked.cell_of[1, 3] == -1 and (blocked.succ is world.succ)   # the same states


def test_the_corner_rule_follows_the_phase_walls():
    world = GridWorld("#####\n#S..#\n#...#\n#..A#\n#####")
    c = int(world.cell_of[1, 1])                                 # S; its SE passes (2,1), (1,2)
    assert world.maze.choosable_cell[c, SE]
    free = world.layout.free.copy()
    free[1, 2] = False                                           # a phase closes (2, 1)
    assert not world.maze_for(free).choosable_cell[c, SE]
    assert world.maze_for(free).choosable_cell[c, S]


def test_the_rat_bumps_into_the_block_then_the_short_way_is_closed(detour, detour_ds):
    ds = detour_ds
    last_train, first_test = 0, 1                                # positions along recorded
    x, y = ds.traj_x.values, ds.traj_y.values
    a, r = ds.traj_action.values, ds.traj_reward.values
    # trained: the short way, through (3, 1), in the last training trial
    for subject in range(ds.sizes["subject"]):
        xs = x[subject, last_train]
        assert ((xs == 3) & (y[subject, last_train] == 1)).any()
    # in the test phase (3, 1) is never entered, and every E from (2, 1) is a collision
    bumps = 0
    for subject in range(ds.sizes["subject"]):
        xs, ys = x[subject, first_test], y[subject, first_test]
        assert not ((xs == 3) & (ys == 1)).any()
        at = np.flatnonzero((xs[:-1] == 2) & (ys[:-1] == 1) & (a[subject, first_test, :-1] == E))
        assert (r[subject, first_test, at] == -1.0).all()      # r_obs
        assert (xs[at + 1] == 2).all() and (ys[at + 1] == 1).all()
        bumps += at.size
    assert bumps > 0, "no rat tried the blocked corridor"


@pytest.mark.slow
def test_serial_and_jobs_runs_of_a_phase_layout_protocol_are_identical(tmp_path, detour):
    serial = read(run_cohort(detour, tmp_path / "serial.nc", progress=False))
    jobs = read(run_cohort(detour, tmp_path / "jobs.nc", jobs=2, progress=False))
    for ds in (serial, jobs):
        del ds.attrs["created"], ds.attrs["history"]
    xr.testing.assert_identical(serial, jobs)


@pytest.mark.slow
def test_dask_run_of_a_phase_layout_protocol_is_identical(tmp_path, detour):
    pytest.importorskip("dask.distributed")
    serial = read(run_cohort(detour, tmp_path / "serial.nc", progress=False))
    local = read(run_cohort(detour, tmp_path / "local.nc", scheduler="local", jobs=2,
                            progress=False))
    for ds in (serial, local):
        del ds.attrs["created"], ds.attrs["history"]
    xr.testing.assert_identical(serial, local)


# -- per-phase rewards ----------------------------------------------------------------------------

ZERO = "r_obs = 0.0\nr_0 = 0.0\nlam = 0.0\n"


def test_an_unrewarded_phase_ends_at_the_goal_with_zero_reward():
    text = (DETOUR.replace('goal = "A"\nr_goal = 0.0', 'goal = "A"\nr_goal = 0.0\n' + ZERO)
            .replace('name = "train"\nepisodes = 10\ngoal = "A"',
                     'name = "train"\nepisodes = 10\ngoal = "A"\nr_goal = 5.0\n' + ZERO))
    p = parse_protocol(text, source="t.toml")
    assert p.phase_rewards(0).r_goal == 0.0 and p.phase_rewards(1).r_goal == 5.0
    assert p.phase_rewards(2) is p.rewards and p.rewards.r_goal == 10.0
    run = run_subject(p, 0, 0)
    ep = run.episodes
    explore, train, test = slice(0, 10), slice(10, 20), slice(20, 25)
    # the unrewarded trials end at A (or at max_steps: without any reward they are random walks)
    assert ep["reached_goal"][explore].any()
    np.testing.assert_array_equal(ep["reached_goal"][explore], ep["steps"][explore] < 60)
    assert (ep["choice"][explore][ep["reached_goal"][explore]] == "A").all()
    assert (ep["total_reward"][explore] == 0.0).all()           # nothing but r_goal = 0
    reached = ep["reached_goal"][train]
    np.testing.assert_array_equal(ep["total_reward"][train], np.where(reached, 5.0, 0.0))
    assert (ep["total_reward"][test] != 0.0).all()              # the [maze] rewards again


def test_a_phase_may_run_longer_episodes_than_the_maze():
    text = DETOUR.replace("max_steps = 60", "max_steps = 5").replace(
        'goal = "A"\nr_goal = 0.0', 'goal = "A"\nr_goal = 0.0\nmax_steps = 200')
    p = parse_protocol(text, source="t.toml")
    steps = run_subject(p, 0, 0).episodes["steps"]
    assert steps[:10].max() > 5 and steps[10:].max() <= 5


# -- lesion_from ----------------------------------------------------------------------------------

def test_lesion_active_switches_at_the_named_phase(detour, detour_ds):
    ds = detour_ds
    flags = ds["lesion_active"]
    assert flags.dims == ("subject", "episode", "area")
    assert list(ds["area_name"].values) == ["hippocampus", "ventral_striatum", "dorsal_striatum"]
    hip = flags.sel(area_name="hippocampus").values
    expected = np.zeros((4, 25), dtype=bool)
    expected[2:, 20:] = True                                     # post-lesion rats, test phase
    np.testing.assert_array_equal(hip, expected)
    assert not flags.sel(area_name=["ventral_striatum", "dorsal_striatum"]).values.any()
    assert list(ds.lesion.values) == ["none", "none", "hippocampus=1.0", "hippocampus=1.0"]
    # without a hippocampus from the test phase on: no sweep beyond depth 1 there, before it yes
    depth = ds.sweep_depth_mean.values
    assert (depth[2:, 20:] == 1.0).all() and (depth[2:, :20] > 1.0).any()
    xr.testing.assert_equal(lesion_active(ds), flags)


def test_lesion_active_is_derived_when_every_lesion_acts_from_the_start(mini):
    ds = run_protocol(str(mini))
    flags = lesion_active(ds)
    assert flags.dims == ("subject", "episode", "area")
    np.testing.assert_array_equal(flags.sel(area_name="hippocampus").values,
                                  np.repeat([[False], [False], [True], [True]], 4, axis=1))


def test_a_ventral_striatum_lesion_from_a_phase_removes_certainty_from_then_on(detour):
    text = DETOUR.replace("lesion = { hippocampus = 1.0 }", "lesion = { ventral_striatum = true }")
    run = run_subject(parse_protocol(text, source="t.toml"), 1, 0)
    cert = run.episodes["certainty_mean"]
    assert np.isfinite(cert[:20]).all() and np.isnan(cert[20:]).all()
    np.testing.assert_array_equal(run.silenced["ventral_striatum"], np.arange(25) >= 20)


def test_a_post_training_hippocampal_lesion_leaves_the_model_of_a_lesion_from_the_start():
    world = GridWorld("#######\n#A...B#\n###C###\n###.###\n###S###\n#######")
    silenced = np.zeros(world.n_cells, dtype=bool)
    silenced[world.cell_of[1, 3]] = True                         # the junction (3, 1)
    later, early = Hippocampus(world), Hippocampus(world, silenced=silenced)
    rng = np.random.default_rng(5)
    true_next, _ = world.transition_table()
    for _ in range(300):                                         # the same experience for both
        s = int(rng.integers(world.n_states))
        a = int(rng.choice(np.flatnonzero(world.choosable[s])))
        r = float(rng.random())
        for h in (later, early):
            h.observe(s, a, int(true_next[s, a]), r, False)
    assert later.n_experienced > early.n_experienced
    later.silence(silenced)
    for name in ("counts", "total", "best_slot", "multi", "reward", "done", "r_hat",
                 "alive_cell"):
        np.testing.assert_array_equal(getattr(later, name), getattr(early, name), err_msg=name)
    n = early.n_experienced
    assert later.n_experienced == n
    np.testing.assert_array_equal(later.exp_pair[:n], early.exp_pair[:n])


def test_a_rat_lesioned_later_keeps_its_values():
    world = GridWorld("#######\n#A...B#\n###C###\n###.###\n###S###\n#######")
    rat = Rat(world, "vte-dyna-q", lesion={"hippocampus": 1.0}, rng=np.random.default_rng(2),
              lesion_active=False)
    assert rat.silenced_areas == () and rat.hippocampus.alive_cell.all()
    rat.train(10, "A")
    q = rat.Q.copy()
    assert rat.hippocampus.n_experienced > 0
    rat.activate_lesion()
    assert rat.silenced_areas == ("hippocampus",)
    np.testing.assert_array_equal(rat.Q, q)
    assert rat.hippocampus.n_experienced == 0 and not rat.hippocampus.alive_cell.any()
    assert (rat.hippocampus.best_slot == -1).all()


# -- bad input: one line naming file, line and key ------------------------------------------------

BAD = [  # (id, old text, new text, expected message with {f} for the file)
    ("moves-6", "moves = 4 ", "moves = 6 ",
     "{f}:13: maze.moves: expected 4 (N, E, S, W) or 8 (with the diagonals), got 6 "
     "(e.g. moves = 4)"),
    ("layout-of-another-size", BLOCKED, "########\n#S.#.A.#\n#.###..#\n#......#\n########",
     "{f}:31: phases[2].layout: expected a layout of 7 × 5 cells (the size of maze.layout), got "
     "8 × 5; walls may change between phases, the maze's size may not"),
    ("a-place-moves", "#S.#.A#", "#S.#A.#",
     "{f}:31: phases[2].layout: row 2, column 5: place 'A' is at row 2, column 6 in "
     "maze.layout; S and the named places stay where maze.layout has them in every phase"),
    ("a-place-disappears", "#S.#.A#", "#S.#..#",
     "{f}:31: phases[2].layout: row 2, column 6: place 'A' of maze.layout is missing; S and "
     "the named places stay where maze.layout has them in every phase (write 'A' there)"),
    ("S-moves", "#S.#.A#\n#.###.#", "#..#.A#\n#S###.#",
     "{f}:31: phases[2].layout: row 3, column 2: 'S' is at row 2, column 2 in maze.layout; S "
     "and the named places stay where maze.layout has them in every phase"),
    ("a-new-place", "#S.#.A#", "#SB#.A#",
     "{f}:31: phases[2].layout: row 2, column 3: place 'B' is not in maze.layout; named places "
     "are maze.layout's in every phase"),
    ("a-new-choice-point", "#S.#.A#", "#SC#.A#",
     "{f}:31: phases[2].layout: row 2, column 3: a 'C' that maze.layout does not mark; the "
     "choice points are maze.layout's in every phase (write '.' here, or mark the cell 'C' in "
     "maze.layout)"),
    ("the-goal-cut-off", "#.###.#\n#.....#\n#######\n\"\"\"\n\n[[groups]]",
     "#.###.#\n#..#..#\n#######\n\"\"\"\n\n[[groups]]",
     "{f}:31: phases[2].layout: row 2, column 6: goal 'A' cannot be reached from 'S' in this "
     "layout (moves = 4: orthogonal moves only); expected every goal of the phase reachable "
     "from each of its starts"),
    ("lesion-from-no-phase", 'lesion_from = "test"', 'lesion_from = "tset"',
     "{f}:45: groups[1].lesion_from: expected the name of a phase ('explore', 'train', 'test'), "
     "got 'tset' (did you mean 'test'?) (e.g. lesion_from = \"test\")"),
    ("lesion-from-without-a-lesion", "lesion = { hippocampus = 1.0 }\n", "",
     "{f}:44: groups[1].lesion_from: a lesion_from needs a lesion to begin (e.g. lesion = "
     "{ hippocampus = 1.0 }, lesion_from = \"test\")"),
    ("a-bad-phase-reward", "r_goal = 0.0", 'r_goal = "none"',
     "{f}:20: phases[0].r_goal: expected a number, got 'none' (e.g. r_goal = 10.0)"),
    ("an-unknown-phase-key", "r_goal = 0.0", "r_gaol = 0.0",
     "{f}:20: phases[0].r_gaol: unknown key (did you mean 'r_goal'?); expected one of name, "
     "episodes, goal, goals, switch, cued_goals, start, trial_ends, layout, r_goal, r_obs, r_0, "
     "lam, sigma, reward_form, shaping_gamma, r_wrong, max_steps"),
]


@pytest.mark.parametrize("old, new, expected", [case[1:] for case in BAD],
                         ids=[case[0] for case in BAD])
def test_bad_keys_get_one_line_naming_file_line_and_key(tmp_path, old, new, expected):
    assert DETOUR.count(old) == 1, old
    path = write(tmp_path, DETOUR.replace(old, new))
    with pytest.raises(ConfigError) as err:
        parse_protocol(path.read_text(), source=str(path))
    assert str(err.value) == expected.replace("{f}", str(path))
    assert "\n" not in str(err.value)


def test_a_layout_that_closes_a_movers_track_is_refused(tmp_path):
    text = DETOUR.replace("max_steps = 60\n", "max_steps = 60\n\n[[maze.movers]]\n"
                          "size = [1, 1]\ntrack = [[1, 3], [4, 3]]\n")
    text = text.replace("#.###.#\n#.....#\n#######\n\"\"\"\n\n[[groups]]",
                        "#.###.#\n#...#.#\n#######\n\"\"\"\n\n[[groups]]")
    with pytest.raises(ConfigError) as err:
        parse_protocol(text, source="m.toml")
    assert str(err.value) == (
        "m.toml:35: phases[2].layout: row 4, column 5: closes a cell of the track of "
        "maze.movers[0]; moving obstacles keep their tracks in every phase (open the cell)")


@pytest.mark.parametrize("case", ["moves-6", "layout-of-another-size", "a-place-moves",
                                  "the-goal-cut-off", "lesion-from-no-phase"])
def test_bad_keys_exit_2_with_one_line_and_write_nothing(tmp_path, capsys, case):
    _, old, new, expected = next(c for c in BAD if c[0] == case)
    path = write(tmp_path, DETOUR.replace(old, new))
    out = tmp_path / "out.nc"
    assert main(["run", str(path), "-o", str(out), "--quiet"]) == 2
    captured = capsys.readouterr()
    assert captured.out == "" and captured.err == expected.replace("{f}", str(path)) + "\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bad.toml"]


def test_the_action_names_of_four_moves():
    assert [ACTIONS[a] for a in GridWorld(ROOM, moves=4).actions] == ["N", "E", "S", "W"]
    with pytest.raises(ConfigError, match=r"moves: expected 4 or 8, got 6"):
        GridWorld(ROOM, moves=6)


def test_docs_show_this_example_and_its_messages(docs):
    import re

    text = (docs / "protocols.md").read_text()
    example = re.search(r"### Example: all four together\n\n```toml\n(.*?)```", text, re.S)
    assert example and example.group(1).strip() == DETOUR.split("\n[record]")[0].strip()
    for case in ("moves-6", "layout-of-another-size", "a-place-moves", "the-goal-cut-off",
                 "lesion-from-no-phase"):
        expected = next(c for c in BAD if c[0] == case)[3]
        assert expected.replace("{f}", "my_task.toml") in text, case


def test_the_theta_sweep_figure_names_the_four_moves(detour_ds):
    pytest.importorskip("matplotlib")
    from hcvstr.analysis import figures

    fig, ax = figures.theta_sweep(detour_ds)
    labels = [t.get_text() for a in ax for t in (a.get_legend().get_texts()
                                                 if a.get_legend() else [])]
    named = {part.split(" (")[0] for label in labels for part in label.split(", ")}
    named -= {"path so far", "rat"}
    assert named and named <= {"N", "E", "S", "W"}, labels
