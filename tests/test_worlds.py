"""Worlds: layouts and their errors, the corner rule, rewards, moving obstacles, true model."""

import itertools
import math

import numpy as np
import pytest

from hcvstr import ConfigError, GridWorld, Mover, parse_layout
from hcvstr.worlds import ACTIONS, DX, DY, REVERSE, shortest_path_length

TMAZE = """
#######
#A...B#
###C###
###.###
###S###
#######
"""


# -- layouts --------------------------------------------------------------------------------------

def test_parse_layout_coordinates_and_places():
    lay = parse_layout(TMAZE)
    assert (lay.width, lay.height) == (7, 6)
    assert lay.start == (3, 4)
    assert lay.places == {"A": (1, 1), "B": (5, 1)}
    assert lay.choice_points == ((3, 2),)
    assert lay.free.sum() == 5 + 3


def test_indented_layout_is_dedented():
    lay = parse_layout("\n    #####\n    #A.B#\n    ##S##\n    #####\n")
    assert lay.start == (2, 2)


@pytest.mark.parametrize("text, message", [
    ("#####\n#A.B#\n#####", "no 'S' in the layout"),
    ("#####\n#A.B#\n##S#\n#####", "row 3 has 4 columns, expected 5"),
    ("#####\n#A.x#\n##S##\n#####", "row 2, column 4: unknown character 'x'"),
    ("#####\n#A#B#\n##S##\n#####", "row 2, column 2: place 'A' cannot be reached from S"),
    ("#####\n#S.S#\n#####", "row 2, column 4: a second 'S'"),
    ("#####\n#A.A#\n##S##\n#####", "row 2, column 4: place 'A' appears twice"),
    ("", "the layout is empty"),
])
def test_bad_layouts_name_row_and_column(text, message):
    with pytest.raises(ConfigError) as err:
        parse_layout(text, source="maze.toml: maze.layout")
    assert message in str(err.value)
    assert str(err.value).startswith("maze.toml: maze.layout")
    assert "\n" not in str(err.value)


def test_diagonal_cannot_cut_a_corner_to_reach_a_place():
    # A is only diagonally adjacent to a free cell, through two obstacle corners
    with pytest.raises(ConfigError, match="place 'A' cannot be reached"):
        parse_layout("####\n#A##\n##.#\n##S#\n####")


def test_shortest_path_length():
    lay = parse_layout(TMAZE)
    # N, N, N, W, W: NW from C would cut the corner of the wall at (2, 2)
    assert shortest_path_length(lay.free, lay.start, lay.places["A"]) == 5
    assert shortest_path_length(lay.free, lay.start, lay.start) == 0


# -- the eight actions and the corner rule --------------------------------------------------------

def test_action_geometry():
    assert ACTIONS == ("N", "NE", "E", "SE", "S", "SW", "W", "NW")
    assert list(zip(DX, DY, strict=True))[0] == (0, -1)       # N is up (y decreases)
    assert list(zip(DX, DY, strict=True))[2] == (1, 0)        # E is right
    for a in range(8):
        assert DX[REVERSE[a]] == -DX[a] and DY[REVERSE[a]] == -DY[a]


def test_corner_rule_on_every_neighbour_pattern():
    """A diagonal is choosable iff both orthogonal cells it passes are free; orthogonals always.

    All 256 patterns of blocked neighbours in one test (one pytest item, not 256: the suite's
    item count stays readable and the per-item overhead goes).
    """
    wrong = []
    for pattern in itertools.product([False, True], repeat=8):
        rows = [list("#####") for _ in range(5)]
        for y in range(1, 4):
            for x in range(1, 4):
                rows[y][x] = "."
        rows[2][2] = "S"
        blocked = {}
        for a, b in enumerate(pattern):
            x, y = 2 + DX[a], 2 + DY[a]
            blocked[(int(x), int(y))] = b
            if b:
                rows[y][x] = "#"
        world = GridWorld("\n".join("".join(r) for r in rows))
        mask = world.choosable_cell[world.start_cell]
        for a in range(8):
            dx, dy = int(DX[a]), int(DY[a])
            if dx and dy:
                expected = not blocked[(2 + dx, 2)] and not blocked[(2, 2 + dy)]
            else:
                expected = True
            if mask[a] != expected:
                wrong.append((ACTIONS[a], pattern))
    assert not wrong, wrong[:5]


def test_collision_keeps_the_robot_in_place_and_costs_r_obs():
    world = GridWorld(TMAZE, rewards={"r_obs": -2.5})
    s0 = world.reset(goal="A")
    s, r, term, trunc, info = world.step(ACTIONS.index("E"))
    assert s == s0 and r == -2.5 and info["collided"] and not term and not trunc


# -- rewards --------------------------------------------------------------------------------------

def test_gaussian_reward_on_given_cells():
    world = GridWorld(TMAZE, rewards={"r_0": -0.3, "lam": 0.2, "sigma": 2.0, "r_goal": 7.0,
                                      "reward_form": "gaussian"})
    world.reset(goal="A")                     # A at (1, 1); S at (3, 4)
    _, r, term, _, info = world.step(ACTIONS.index("N"))   # to (3, 3): d² = 4 + 4 = 8
    assert info["xy"] == (3, 3) and not term
    assert r == pytest.approx(-0.3 + 0.2 * math.exp(-8 / 8.0), abs=1e-12)
    _, r, _, _, _ = world.step(ACTIONS.index("N"))          # to (3, 2): d² = 4 + 1 = 5
    assert r == pytest.approx(-0.3 + 0.2 * math.exp(-5 / 8.0), abs=1e-12)
    s, r, _, _, info = world.step(ACTIONS.index("NW"))      # cuts a corner: not choosable
    assert info["collided"] and r == world.rewards.r_obs and info["xy"] == (3, 2)
    _, r, _, _, info = world.step(ACTIONS.index("N"))       # to (3, 1): d² = 4
    assert r == pytest.approx(-0.3 + 0.2 * math.exp(-4 / 8.0), abs=1e-12)
    _, r, _, _, info = world.step(ACTIONS.index("W"))       # to (2, 1): d² = 1
    assert info["xy"] == (2, 1)
    assert r == pytest.approx(-0.3 + 0.2 * math.exp(-1 / 8.0), abs=1e-12)
    _, r, term, _, _ = world.step(ACTIONS.index("W"))       # into A
    assert r == 7.0 and term


def test_potential_based_reward():
    world = GridWorld(TMAZE, rewards={"r_0": -0.1, "lam": 1.0, "sigma": 2.0,
                                      "reward_form": "potential", "shaping_gamma": 0.9})
    world.reset(goal="A")
    phi = lambda d2: math.exp(-d2 / 8.0)  # noqa: E731
    _, r, _, _, _ = world.step(ACTIONS.index("N"))         # (3,4) -> (3,3): d² 13 -> 8
    assert r == pytest.approx(-0.1 + 0.9 * phi(8) - phi(13), abs=1e-12)


def test_default_sigma_is_a_third_of_the_larger_side():
    world = GridWorld(TMAZE, rewards={"lam": 1.0})
    phi, terminal_r = world.goal_arrays("A")
    sigma = 7 / 3
    c = world.cell((3, 4))
    assert phi[c] == pytest.approx(math.exp(-13 / (2 * sigma ** 2)))
    assert terminal_r[world.cell("A")] == world.rewards.r_goal
    assert np.isnan(terminal_r[c])


def test_single_choice_trial_ends_unrewarded_in_another_place():
    world = GridWorld(TMAZE, rewards={"r_wrong": -0.5})
    world.reset(goal="A", terminals=["B"])
    for a in ("N", "N", "N", "E"):
        world.step(ACTIONS.index(a))
    _, r, term, _, _ = world.step(ACTIONS.index("E"))
    assert term and r == -0.5


def test_truncation_at_max_steps():
    world = GridWorld(TMAZE, rewards={"max_steps": 3})
    world.reset(goal="A")
    flags = [world.step(ACTIONS.index("S"))[3] for _ in range(3)]
    assert flags == [False, False, True]


def test_bad_reward_parameter():
    with pytest.raises(ConfigError, match="r_gaol: unknown parameter .did you mean 'r_goal'"):
        GridWorld(TMAZE, rewards={"r_gaol": 1.0})
    with pytest.raises(ConfigError, match="max_steps: expected an integer >0, got -4"):
        GridWorld(TMAZE, rewards={"max_steps": -4})


# -- the true model -------------------------------------------------------------------------------

def test_transition_table_of_the_static_world():
    world = GridWorld(TMAZE, n_contexts=2)
    nxt, col = world.transition_table()
    s = world.state(world.start_cell, 1)
    assert nxt[s, ACTIONS.index("N")] == world.state(world.cell((3, 3)), 1)
    assert nxt[s, ACTIONS.index("E")] == s and col[s, ACTIONS.index("E")]
    assert nxt[s, ACTIONS.index("NE")] == -1                  # not choosable (corner rule)
    assert world.n_states == 2 * world.n_cells


# -- moving obstacles -----------------------------------------------------------------------------

CORRIDOR = """
##########
#S.......#
##########
"""


def test_mover_positions_over_time_and_turnaround():
    world = GridWorld(CORRIDOR, movers=[Mover((1, 1), ((4, 1), (7, 1)), speed=0.5)])
    world.reset(goal=(8, 1))
    xs = []
    for _ in range(14):
        world.step(ACTIONS.index("W"))   # the robot bumps the west wall, staying at (1, 1)
        xs.append(int(world.mover_positions()[0, 0]))
    assert xs == [4, 5, 5, 6, 6, 7, 7, 6, 6, 5, 5, 4, 4, 5]


def test_mover_clock_runs_on_across_episodes_unless_reset():
    world = GridWorld(CORRIDOR, movers=[{"size": [1, 1], "track": [[4, 1], [7, 1]],
                                         "speed": 1.0}])
    world.reset(goal=(8, 1))
    world.step(ACTIONS.index("W"))
    world.step(ACTIONS.index("W"))
    world.reset(goal=(8, 1))
    assert world.mover_positions()[0, 0] == 6
    world.reset_movers()
    assert world.mover_positions()[0, 0] == 4


def test_step_order_obstacles_move_then_robot_then_reward():
    """The robot's move is resolved against where the obstacle is *after* it moved."""
    world = GridWorld(CORRIDOR, movers=[Mover((1, 1), ((5, 1), (3, 1)), speed=1.0)],
                      rewards={"r_obs": -3.0})
    world.reset(goal=(8, 1))
    _, r, _, _, info = world.step(ACTIONS.index("E"))   # mover 5 -> 4, robot 1 -> 2
    assert info["xy"] == (2, 1) and world.mover_positions()[0, 0] == 4
    _, r, _, _, info = world.step(ACTIONS.index("E"))   # mover 4 -> 3 first: robot collides
    assert world.mover_positions()[0, 0] == 3
    assert info["xy"] == (2, 1) and info["collided"] and r == -3.0


def test_mover_never_steps_onto_the_robot_it_waits():
    world = GridWorld(CORRIDOR, movers=[Mover((1, 1), ((4, 1), (2, 1)), speed=1.0)])
    world.reset(goal=(8, 1))
    xs, robot = [], []
    for a in ("E", "N", "N", "W", "N"):
        _, _, _, _, info = world.step(ACTIONS.index(a))
        xs.append(int(world.mover_positions()[0, 0]))
        robot.append(info["xy"][0])
    # step 1: mover 4 -> 3, robot 1 -> 2; steps 2-4: the robot is on x = 2, the mover waits at 3
    # (step 4: the robot leaves only after the mover's turn); step 5: mover 3 -> 2, one cell only
    assert xs == [3, 3, 3, 3, 2]
    assert robot == [2, 2, 2, 1, 1]


def test_movers_mask_diagonals_beside_them():
    room = "#######\n#S....#\n#.....#\n#.....#\n#######"
    world = GridWorld(room, movers=[Mover((1, 1), ((3, 2), (3, 3)), speed=1.0)])
    world.reset(goal=(5, 3), start=(2, 2))
    mask = dict(zip(ACTIONS, world.action_mask(), strict=True))
    # the mover on (3, 2) is beside the paths of NE and SE: both masked, as a wall there would
    assert (mask["NE"], mask["SE"], mask["NW"], mask["SW"], mask["E"]) == (0, 0, 1, 1, 1)
    world.step(ACTIONS.index("W"))                      # mover 3,2 -> 3,3 ; robot -> (1, 2)
    world.step(ACTIONS.index("E"))                      # mover turns to 3,2 ; robot -> (2, 2)
    world.step(ACTIONS.index("N"))                      # mover -> 3,3 ; robot -> (2, 1)
    mask = dict(zip(ACTIONS, world.action_mask(), strict=True))
    assert mask["SE"] == 1                              # (3, 1) and (2, 2) are free now


@pytest.mark.parametrize("mover, message", [
    ({"size": [1, 2], "track": [[2, 1], [5, 1]]}, "obstacle or off the maze"),
    ({"size": [1, 1], "track": [[1, 1], [4, 1]]}, "passes over 'S'"),
    ({"size": [1, 1], "track": [[2, 1], [4, 2]]}, "horizontal, vertical or 45"),
    ({"size": [1, 1], "track": [[2, 1], [4, 1]], "speed": 2}, "expected a number in (0, 1]"),
    ({"size": [1, 1], "track": [[2, 1], [4, 1]], "sped": 1}, "unknown key 'sped'"),
])
def test_bad_movers(mover, message):
    with pytest.raises(ConfigError, match=message.replace("(", r"\(").replace("]", r"\]")):
        GridWorld(CORRIDOR, movers=[mover], source="m.toml")


def test_overlapping_tracks_are_refused():
    room = "#######\n#S....#\n#.....#\n#.....#\n#######"
    with pytest.raises(ConfigError, match=r"crosses the track of maze.movers\[0\]"):
        GridWorld(room, movers=[Mover((1, 1), ((3, 1), (3, 3))), Mover((1, 1), ((2, 2), (5, 2)))])


def test_python_stepping_refuses_bad_actions_and_starts():
    world = GridWorld(CORRIDOR, movers=[Mover((1, 1), ((4, 1), (6, 1)))])
    world.reset(goal=(8, 1))
    with pytest.raises(ValueError, match="outside 0..7"):
        world.step(-1)
    with pytest.raises(ConfigError, match="is the goal"):
        world.reset(goal=(8, 1), start=[8, 1])
    with pytest.raises(ConfigError, match="lies on a moving obstacle's track"):
        world.reset(goal=(8, 1), start=[4, 1])
    assert world.cell([2, 1]) == world.cell((2, 1))


def test_slow_mover_keeps_exact_time_despite_floating_point():
    """0.1 added ten times is 0.9999999999999999: the block must still move every 10 steps."""
    world = GridWorld(CORRIDOR, movers=[Mover((1, 1), ((3, 1), (7, 1)), speed=0.1)])
    world.reset(goal=(8, 1))
    moves = []
    for t in range(1, 41):
        before = int(world.mover_positions()[0, 0])
        world.step(ACTIONS.index("W"))
        if int(world.mover_positions()[0, 0]) != before:
            moves.append(t)
    assert moves == [10, 20, 30, 40]
