"""The ``dyna-q`` and ``dyna-q-plus`` presets are Sutton & Barto's (2018, §8.2–8.3) by default.

An independent implementation of the book's rules (``tests/_textbook_dyna.py``, pure Python,
nothing imported from hcvstr) and hcvstr's ``dyna-q`` and ``dyna-q-plus`` presets at their own
defaults (no replay or model key given; Dyna-Q+ at κ = 1e-3) share a generator and a maze of
the book's kind (Fig. 8.2's Dyna maze: four moves, reward 1 at the goal and 0 otherwise,
γ = 0.95, α = 0.1, ε = 0.1 fixed): every episode's steps and the final values agree bit for
bit — through ``Rat`` and through a protocol whose walls change between phases (a block like
Fig. 8.4's), run by :func:`hcvstr.cohort.run_protocol`. The one reading the comparison cannot
check is shared by both: a planning step draws an observed (s, a) pair uniformly, where the
book's pseudocode draws a state, then an action taken there.
"""

from __future__ import annotations

import numpy as np
import pytest
from _textbook_dyna import TabularDynaQ, parse

from hcvstr import GridWorld, Rat
from hcvstr.cohort import run_protocol
from hcvstr.protocol import parse_protocol
from hcvstr.task import subject_rng

# Sutton & Barto (2018), Fig. 8.2: the Dyna maze, 9 × 6, S on the left, G top right
DYNA_MAZE = """\
###########
#.......#G#
#..#....#.#
#S.#....#.#
#..#......#
#.....#...#
#.........#
###########"""
BOOK = dict(alpha=0.1, gamma=0.95, epsilon=0.1, n=5)
BOOK_REWARDS = dict(r_goal=1.0, r_0=0.0, r_obs=0.0, lam=0.0)
ACTION = (0, 2, 4, 6)          # the reference's N, E, S, W as hcvstr's action indices


def _reference(layouts, episodes, rng, *, n=BOOK["n"], max_steps=2000, kappa=None):
    """The book's agent through consecutive phases (layout, episodes): its steps per episode."""
    agent = TabularDynaQ(alpha=BOOK["alpha"], gamma=BOOK["gamma"], epsilon=BOOK["epsilon"],
                         n=n, rng=rng, kappa=kappa)
    steps = []
    for layout, k in zip(layouts, episodes, strict=True):
        free, start, places = parse(layout)
        for _ in range(k):
            t, _reached = agent.episode(free, start, places["G"], r_goal=1.0, r_step=0.0,
                                        r_wall=0.0, max_steps=max_steps)
            steps.append(t)
    return agent, np.array(steps)


@pytest.mark.parametrize("kappa", [None, 1e-3], ids=["dyna-q", "dyna-q-plus"])
@pytest.mark.parametrize("seed", [0, 1])
def test_the_dyna_q_preset_is_the_books_tabular_dyna_q_bit_for_bit(seed, kappa):
    world = GridWorld(DYNA_MAZE, rewards={**BOOK_REWARDS, "max_steps": 2000}, moves=4)
    given = {"alpha": 0.1, "gamma": 0.95, "n_plan": 5}
    preset = "dyna-q" if kappa is None else "dyna-q-plus"
    if kappa is not None:
        given["kappa"] = kappa
    rat = Rat(world, preset, given, rng=np.random.default_rng(seed))
    hist = rat.run(["G"] * 30, epsilons=[0.1] * 30)
    agent, steps = _reference([DYNA_MAZE], [30], np.random.default_rng(seed), kappa=kappa)
    assert hist.episodes["steps"].tolist() == steps.tolist()
    assert steps[0] > 3 * steps[-5:].mean()          # it learned: not a vacuous comparison
    free, _, _ = parse(DYNA_MAZE)
    for (x, y) in free:
        s = world.state(world.cell((x, y)))
        for a in range(4):
            assert rat.Q[s, ACTION[a]] == agent.q((x, y), a), ((x, y), a)   # exactly


BLOCK_OPEN = """\
###########
#........G#
#.........#
#.........#
#########.#
#.........#
#...S.....#
###########"""
BLOCK_CLOSED = """\
###########
#........G#
#.........#
#.........#
#.#########
#.........#
#...S.....#
###########"""


def _blocking_protocol(algorithm: str, *, n_plan: int, kappa: float | None = None,
                       seed: int = 1, subjects: int = 1, episodes=(20, 30),
                       alpha: float = 0.1) -> str:
    bonus = f"kappa = {kappa}\n" if kappa is not None else ""
    return f'''
[protocol]
name = "blocking-maze"
description = "Sutton & Barto (2018) Fig. 8.4: the short way round the wall is blocked"
[maze]
layout = """
{BLOCK_OPEN}
"""
moves = 4
max_steps = 2000
r_goal = 1.0
r_0 = 0.0
r_obs = 0.0
lam = 0.0
[agent]
algorithm = "{algorithm}"
alpha = {alpha}
gamma = 0.95
epsilon_start = 0.1
epsilon_final = 0.1
n_plan = {n_plan}
{bonus}
[[phases]]
name = "open"
episodes = {episodes[0]}
goal = "G"
[[phases]]
name = "blocked"
episodes = {episodes[1]}
goal = "G"
layout = """
{BLOCK_CLOSED}
"""
[[groups]]
name = "{algorithm}"
[cohort]
subjects = {subjects}
seed = {seed}
'''


@pytest.mark.parametrize("kappa", [None, 1e-3], ids=["dyna-q", "dyna-q-plus"])
@pytest.mark.parametrize("seed", [1, 2])
def test_the_dyna_q_preset_follows_the_book_through_a_protocols_changing_walls(seed, kappa):
    """Through the protocol machinery (phase layouts, the subject's generator), a wall that
    moves mid-run included: the last-outcome model believes the block at the first bump."""
    preset = "dyna-q" if kappa is None else "dyna-q-plus"
    protocol = parse_protocol(_blocking_protocol(preset, n_plan=5, seed=seed, kappa=kappa),
                              source="blocking.toml")
    ds = run_protocol(protocol)
    _, steps = _reference([BLOCK_OPEN, BLOCK_CLOSED], [20, 30], subject_rng(seed, 0, 0),
                          kappa=kappa)
    assert ds["steps"].values[0].tolist() == steps.tolist()
    assert bool(ds["reached_goal"].values[0, -10:].all())
