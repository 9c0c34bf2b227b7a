"""The Gymnasium adapter hcvstr.gym: API conformance, exact steps, movers, determinism."""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest

gymnasium = pytest.importorskip("gymnasium")

from gymnasium.utils.env_checker import check_env  # noqa: E402

import hcvstr.gym  # noqa: E402,F401  (registers the environment)
from hcvstr import ConfigError  # noqa: E402
from hcvstr.gym import ENV_ID, GridMazeEnv  # noqa: E402

N, NE, E, SE, S, SW, W, NW = range(8)

# Free cells, numbered row by row:  A=0 (1,1)  1=(2,1)  2=(3,1)  3=(4,1)  B=4 (5,1)
#                                    5=(3,2)  6=(3,3)  S=7 (3,4)
T_MAZE = """\
#######
#A...B#
###.###
###.###
###S###
#######"""

# An open room with a 1×1 mover running down column x = 2 beside the start (1, 4).
ROOM = """\
#########
#.......#
#.......#
#.......#
#S.....A#
#########"""
ROOM_MOVER = [{"size": [1, 1], "track": [[2, 1], [2, 4]], "speed": 1.0}]

# The paper's kind of obstacle: a 3×3 block at half a cell per step.
HALL = """\
###########
#S........#
#.........#
#.........#
#.........#
#........A#
###########"""
HALL_MOVER = [{"size": [3, 3], "track": [[3, 2], [6, 2]], "speed": 0.5}]

ORTHO_ONLY = [1, 0, 1, 0, 1, 0, 1, 0]


# -- API conformance ------------------------------------------------------------------------------

@pytest.mark.parametrize("kwargs", [
    {},
    {"layout": T_MAZE, "goal": "B", "render_mode": "ansi"},
    {"layout": ROOM, "goal": "A", "movers": ROOM_MOVER, "render_mode": "ansi"},
    {"layout": HALL, "goal": "A", "movers": HALL_MOVER, "n_contexts": 2, "context": 1},
])
def test_check_env_on_made_env(kwargs):
    env = gymnasium.make(ENV_ID, **kwargs)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # the unwrapped env from make passes without a warning
        check_env(env.unwrapped)
    with warnings.catch_warnings():
        # the wrapped env passes too; check_env only warns that it is wrapped
        warnings.filterwarnings("ignore", message=".*different from the unwrapped.*")
        check_env(env)


def test_check_env_on_direct_instance():
    env = GridMazeEnv(layout=T_MAZE, goal="A", render_mode="ansi")
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=".*not having a spec.*")
        check_env(env)


def test_make_with_layout_and_goal():
    env = gymnasium.make(ENV_ID, layout=T_MAZE, goal="A", max_steps=50)
    assert env.spec.id == ENV_ID
    u = env.unwrapped
    assert isinstance(u, GridMazeEnv)
    assert env.observation_space == gymnasium.spaces.Discrete(8)
    assert env.action_space == gymnasium.spaces.Discrete(8)
    assert u.world.rewards.max_steps == 50
    assert u.world.places == {"A": 0, "B": 4}
    obs, info = env.reset(seed=1)
    assert obs == 7


def test_default_maze():
    env = gymnasium.make(ENV_ID)
    obs, info = env.reset(seed=0)
    assert env.unwrapped.goal == "A"
    assert obs == env.unwrapped.world.start_cell


def test_mask_in_info_on_reset_and_every_step():
    env = gymnasium.make(ENV_ID, layout=T_MAZE, goal="A")
    obs, info = env.reset(seed=0)
    masks = [info["action_mask"]]
    for a in (N, N, N, E, W):
        *_, info = env.step(a)
        masks.append(info["action_mask"])
    for m in masks:
        assert m.dtype == np.uint8 and m.shape == (8,)
    # at S, (3,3), (3,2) only orthogonal moves are choosable; at (3,1) the two southern
    # diagonals pass free cells; at (4,1) every diagonal passes a wall
    assert [m.tolist() for m in masks] == [
        ORTHO_ONLY, ORTHO_ONLY, ORTHO_ONLY, [1, 0, 1, 1, 1, 1, 1, 0], ORTHO_ONLY,
        [1, 0, 1, 1, 1, 1, 1, 0]]


# -- exact values on a T-maze ---------------------------------------------------------------------

def test_scripted_t_maze_exact():
    r_goal, r_obs, r_0, lam = 5.0, -0.5, -0.05, 0.2
    env = gymnasium.make(ENV_ID, layout=T_MAZE, goal="A", r_goal=r_goal, r_obs=r_obs, r_0=r_0,
                         lam=lam, reward_form="gaussian")
    two_sigma2 = 2 * (7 / 3) ** 2  # sigma = max(width 7, height 6) / 3

    def shaped(d2):
        return r_0 + lam * math.exp(-d2 / two_sigma2)

    obs, info = env.reset(seed=0)
    assert obs == 7
    # (action, next state, reward, terminated, collided); d² to A = (1, 1)
    script = [
        (N, 6, shaped(8), False, False),    # (3,3): d² = 2² + 2²
        (E, 6, r_obs, False, True),         # (4,3) is a wall: stay
        (NW, 6, r_obs, False, True),        # masked (passes (2,3) = #): a collision
        (N, 5, shaped(5), False, False),    # (3,2): 2² + 1²
        (N, 2, shaped(4), False, False),    # (3,1): 2² + 0²
        (W, 1, shaped(1), False, False),    # (2,1): 1²
        (W, 0, r_goal, True, False),        # A
    ]
    # the same rewards as numbers, computed by hand once
    assert shaped(8) == pytest.approx(0.04593045376600888, abs=1e-12)
    assert shaped(5) == pytest.approx(0.07635983789851643, abs=1e-12)
    assert shaped(4) == pytest.approx(0.08851386484103956, abs=1e-12)
    assert shaped(1) == pytest.approx(0.13245081536570907, abs=1e-12)
    for a, s2, r, term, hit in script:
        obs, rew, terminated, truncated, info = env.step(a)
        assert (obs, terminated, truncated, info["collided"]) == (s2, term, False, hit)
        assert rew == pytest.approx(r, abs=1e-12)
        assert isinstance(obs, int) and isinstance(rew, float)


def test_options_goal_start_context():
    env = gymnasium.make(ENV_ID, layout=T_MAZE, goal="A", n_contexts=2, context=1, lam=0.2,
                         r_0=0.0, reward_form="gaussian")
    obs, _ = env.reset(seed=0)
    assert obs == 8 + 7                      # context 1: state = 1 * n_cells + cell
    obs, _ = env.reset(options={"goal": "B", "start": [3, 2], "context": 0})
    assert obs == 5 and env.unwrapped.goal == "B"
    obs, r, *_ = env.step(N)                 # (3,1): d² to B = (5,1) is 4
    assert obs == 2 and r == pytest.approx(0.2 * math.exp(-4 / (2 * (7 / 3) ** 2)), abs=1e-12)
    obs, r, term, *_ = env.step(E)
    obs, r, term, *_ = env.step(E)
    assert (obs, r, term) == (4, 10.0, True)  # B, default r_goal
    obs, _ = env.reset()                       # options last one episode only
    assert obs == 15 and env.unwrapped.goal == "A"


def test_terminals_end_unrewarded():
    env = gymnasium.make(ENV_ID, layout=T_MAZE, goal="A", terminals=["B"], r_wrong=-3.0)
    env.reset(seed=0)
    for a in (N, N, N, E):
        _, _, term, _, _ = env.step(a)
        assert not term
    obs, r, term, trunc, _ = env.step(E)
    assert (obs, r, term, trunc) == (4, -3.0, True, False)


def test_truncation_at_max_steps():
    env = gymnasium.make(ENV_ID, layout=T_MAZE, goal="A", max_steps=3)
    env.reset(seed=0)
    flags = [env.step(W)[2:4] for _ in range(3)]   # W from S is a wall: three collisions
    assert flags == [(False, False), (False, False), (False, True)]
    env.reset()
    assert env.step(N)[3] is False                  # a new episode counts from zero


# -- moving obstacles -----------------------------------------------------------------------------

def test_mover_beside_robot_changes_mask():
    env = gymnasium.make(ENV_ID, layout=ROOM, goal="A", movers=ROOM_MOVER, render_mode="ansi")
    u = env.unwrapped
    obs, info = env.reset(seed=0)
    start = obs
    # at S = (1,4): SE and NW cut a wall; NE passes (2,4) and (1,3), both free
    assert info["action_mask"].tolist() == [1, 1, 1, 0, 1, 0, 1, 0]
    assert u.world.mover_positions().tolist() == [[2, 1]]
    for y in (2, 3):                                # bump the west wall while it comes down
        obs, r, _, _, info = env.step(W)
        assert u.world.mover_positions().tolist() == [[2, y]]
        assert info["action_mask"].tolist() == [1, 1, 1, 0, 1, 0, 1, 0]
    # E: (2,4) is free at decision time, but the mover moves first onto it -> collision
    obs, r, _, _, info = env.step(E)
    assert u.world.mover_positions().tolist() == [[2, 4]]
    assert (obs, r, info["collided"]) == (start, -1.0, True)
    # the mover now stands on (2,4), beside the robot: NE would cut its corner -> masked
    assert info["action_mask"].tolist() == [1, 0, 1, 0, 1, 0, 1, 0]
    text = env.render()
    assert text.splitlines()[4] == "#@m....A#"
    # the mover turns round at the end of its track; NE is choosable again
    obs, r, _, _, info = env.step(S)
    assert u.world.mover_positions().tolist() == [[2, 3]]
    assert info["action_mask"].tolist() == [1, 1, 1, 0, 1, 0, 1, 0]
    assert env.render().splitlines()[3] == "#.m.....#"


def test_three_by_three_mover_runs():
    env = gymnasium.make(ENV_ID, layout=HALL, goal="A", movers=HALL_MOVER, max_steps=60)
    u = env.unwrapped
    rng = np.random.default_rng(3)
    obs, info = env.reset(seed=3)
    seen = set()
    for _ in range(400):
        obs, r, term, trunc, info = env.step(int(rng.integers(8)))
        assert env.observation_space.contains(obs)
        x, y = info["xy"]
        assert u.world.occ[y, x] == 0               # never under an obstacle
        seen.add(tuple(u.world.mover_positions()[0]))
        if term or trunc:
            obs, info = env.reset()
    assert len(seen) == 4                           # the block travelled its whole track


def test_seeded_reset_restarts_movers_unseeded_keeps_clock():
    env = gymnasium.make(ENV_ID, layout=ROOM, goal="A", movers=ROOM_MOVER)
    u = env.unwrapped
    env.reset(seed=0)
    env.step(W)
    env.step(W)
    assert u.world.mover_positions().tolist() == [[2, 3]]
    env.reset()
    assert u.world.mover_positions().tolist() == [[2, 3]]   # the clock runs on
    env.reset(seed=5)
    assert u.world.mover_positions().tolist() == [[2, 1]]   # a seed restarts it
    env.step(W)
    env.reset(options={"reset_movers": True})
    assert u.world.mover_positions().tolist() == [[2, 1]]


# -- determinism ----------------------------------------------------------------------------------

def _trajectory(env, seed, actions):
    obs, info = env.reset(seed=seed)
    out = [(obs, info["action_mask"].tolist())]
    for a in actions:
        obs, r, term, trunc, info = env.step(int(a))
        out.append((obs, r, term, trunc, info["collided"], info["action_mask"].tolist(),
                    env.unwrapped.world.mover_positions().tolist()))
        if term or trunc:
            obs, info = env.reset()
            out.append((obs, info["action_mask"].tolist()))
    return out


def test_same_seed_same_trajectory():
    actions = np.random.default_rng(11).integers(8, size=300)
    make = dict(layout=HALL, goal="A", movers=HALL_MOVER, max_steps=40)
    env1, env2 = gymnasium.make(ENV_ID, **make), gymnasium.make(ENV_ID, **make)
    t1 = _trajectory(env1, 42, actions)
    assert t1 == _trajectory(env2, 42, actions)
    assert t1 == _trajectory(env1, 42, actions)     # the same env, seeded again
    assert env1.unwrapped.np_random_seed == 42


# -- errors ---------------------------------------------------------------------------------------

def test_unknown_keyword_names_it_and_the_valid_ones():
    with pytest.raises(ConfigError, match=r"rgoal.*did you mean 'r_goal'.*valid: layout, goal"):
        gymnasium.make(ENV_ID, layout=T_MAZE, goal="A", rgoal=1.0)
    with pytest.raises(ConfigError, match=r"speeed.*valid:.*max_steps"):
        GridMazeEnv(layout=T_MAZE, goal="A", speeed=1)


def test_world_errors_propagate():
    with pytest.raises(ConfigError, match="row 2, column 3: unknown character 'x'"):
        gymnasium.make(ENV_ID, layout="#####\n#Ax.#\n##S##\n#####", goal="A")
    with pytest.raises(ConfigError, match="unknown place 'Z'"):
        gymnasium.make(ENV_ID, layout=T_MAZE, goal="Z")
    with pytest.raises(ConfigError, match="r_obs: expected a number"):
        gymnasium.make(ENV_ID, layout=T_MAZE, goal="A", r_obs="a")
    with pytest.raises(ConfigError, match="goal: missing"):
        gymnasium.make(ENV_ID, layout=T_MAZE)
    with pytest.raises(ConfigError, match="context"):
        gymnasium.make(ENV_ID, layout=T_MAZE, goal="A", context=1)


def test_bad_reset_and_step_calls():
    env = GridMazeEnv(layout=T_MAZE, goal="A")
    with pytest.raises(gymnasium.error.ResetNeeded):
        env.step(N)
    env.reset(seed=0)
    with pytest.raises(ConfigError, match="gaol.*did you mean 'goal'"):
        env.reset(options={"gaol": "B"})
    with pytest.raises(ValueError, match="0..7"):
        env.step(-1)
    with pytest.raises(ValueError, match="0..7"):
        env.step(8)


# -- the adapter and the agents share one world step ----------------------------------------------

# A room with two places and a 2×2 block crossing between them and the start.
CROSSING = """\
#########
#A.....B#
#.......#
#.......#
#.......#
#...S...#
#########"""
CROSSING_MOVER = [{"size": [2, 2], "track": [[1, 2], [6, 2]], "speed": 0.5}]


@pytest.mark.parametrize("preset", ["vte-dyna-q", "no-sweep", "sarsa"])
@pytest.mark.parametrize("movers", [[], CROSSING_MOVER], ids=["static", "movers"])
def test_a_rats_recorded_trace_replays_exactly_through_gymnasium(movers, preset):
    from hcvstr import GridWorld, Rat

    rewards = {"max_steps": 40}
    world = GridWorld(CROSSING, rewards=rewards, movers=movers)
    rat = Rat(world, preset, rng=np.random.default_rng(5))
    n = 12
    hist = rat.run(["A"] * n, epsilons=[0.8] * n, terminals=[["B"]] * n, record=range(n))
    env = gymnasium.make(ENV_ID, layout=CROSSING, goal="A", terminals=["B"], movers=movers,
                         **rewards)
    ends = {world.places["A"], world.places["B"]}
    n_steps = n_collisions = 0
    for k in range(n):
        tr = hist.traces[k]
        steps = int(hist.episodes["steps"][k])
        end_cell = int(hist.episodes["end_cell"][k])
        obs, _ = env.reset(seed=0) if k == 0 else env.reset()    # the movers keep their clock
        assert obs == tr["state"][0]
        cells = np.append(tr["cell"][1:], end_cell)
        for t in range(steps):
            obs, r, terminated, truncated, info = env.step(int(tr["action"][t]))
            assert info["cell"] == cells[t] and obs == cells[t]
            assert r == tr["reward"][t]                                   # bit for bit
            assert info["collided"] == tr["collided"][t]
            last = t == steps - 1
            assert terminated == (last and end_cell in ends)
            assert truncated == (last and end_cell not in ends)
        n_steps += steps
        n_collisions += int(tr["collided"].sum())
    assert n_steps > 50                                        # the replay tested something
    assert n_collisions > 0 or preset == "vte-dyna-q"          # (certain sweeps never collide)


def test_documented_reward_defaults_are_the_parameters_defaults():
    from dataclasses import fields

    from hcvstr import RewardParams

    doc = GridMazeEnv.__doc__
    for f in fields(RewardParams):
        default = ("optional" if f.default is None else
                   f'default="{f.default}"' if isinstance(f.default, str) else
                   f"default={f.default!r}")
        assert f"    {f.name} : " in doc
        line = next(ln for ln in doc.splitlines() if ln.startswith(f"    {f.name} : "))
        assert line.endswith(default), line
        assert GridMazeEnv.__init__.__kwdefaults__[f.name] == f.default
    assert 'default="potential"' in doc and 'default="gaussian"' not in doc
