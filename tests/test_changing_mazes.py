"""Sutton & Barto's changing mazes (2018, §8.3, Figs. 8.4 and 8.5) through the protocol machinery.

The textbook presets at their own defaults (``dyna-q``, ``dyna-q-plus``: a last-outcome model,
sampled one-step replay at α), in the book's mazes and units: 9 × 6 cells, four moves, reward 1
at the goal and 0 otherwise (no step cost, no collision cost), γ = 0.95, ε = 0.1 fixed, n = 10
planning steps, α = 1 (a deterministic world: each update writes its target; at α = 0.1 both
agents take several thousand steps to get round a block), κ = 1e-3. Each maze is one protocol
whose second phase changes the walls (``[[phases]] layout``), 8 rats a group, run by
:func:`hcvstr.cohort.run_protocol`; the book's runs are measured in steps, these in trials.

- **Blocking maze** (Fig. 8.4): 20 trials with the short way open on the right, 30 with it
  blocked and a longer way open on the left. Dyna-Q+ recovers first: its planning bonus sends
  it to try what it has not tried for long, while Dyna-Q, whose values behind the barrier decay
  only as it replays them, keeps returning to the blocked gap.
- **Shortcut maze** (Fig. 8.5): 40 trials on the long way round the left end of the wall, then
  100 with a shortcut open at the right end as well. Dyna-Q keeps the old path (its model holds
  no news of the gap, and ε alone does not carry it there); Dyna-Q+ finds the new one.

The numbers behind each assertion (per rat) are in the assertion messages. Measured at seed
2018: steps to the first 10 goals after the block, Dyna-Q 361, 758, 521, 2508, 3775, 9643, 1362,
8045 (mean 3372), Dyna-Q+ 461, 733, 755, 917, 593, 764, 566, 670 (mean 682); shortest of the
last 10 shortcut-maze trials, Dyna-Q 16 in 8 of 8 rats, Dyna-Q+ 10 in 8 of 8 (mean path 10.2–14.0).
The assertions hold at seeds 1, 2, 3, 7 and 11 too (Dyna-Q+'s mean 532–627 against Dyna-Q's
2156–6712; 3–6 Dyna-Q rats above 2000 steps; 8 of 8 in the shortcut maze each way).
"""

from __future__ import annotations

import numpy as np
import pytest

from hcvstr.cohort import run_protocol
from hcvstr.protocol import parse_protocol

WALL_RIGHT_GAP = "#########.#"
WALL_LEFT_GAP = "#.#########"
WALL_BOTH_GAPS = "#.#######.#"


def _maze(wall: str) -> str:
    return "\n".join(["###########", "#........G#", "#.........#", "#.........#", wall,
                      "#.........#", "#...S.....#", "###########"])


def _protocol(name: str, first: str, second: str, episodes: tuple[int, int]) -> str:
    return f'''
[protocol]
name = "{name}"
description = "Sutton & Barto (2018) changing maze: the walls change between the phases"
[maze]
layout = """
{_maze(first)}
"""
moves = 4
max_steps = 2000
r_goal = 1.0
r_0 = 0.0
r_obs = 0.0
lam = 0.0
[agent]
algorithm = "dyna-q"
alpha = 1.0
gamma = 0.95
epsilon_start = 0.1
epsilon_final = 0.1
n_plan = 10
[[phases]]
name = "before"
episodes = {episodes[0]}
goal = "G"
[[phases]]
name = "after"
episodes = {episodes[1]}
goal = "G"
layout = """
{_maze(second)}
"""
[[groups]]
name = "dyna-q"
[[groups]]
name = "dyna-q-plus"
agent = {{ algorithm = "dyna-q-plus", kappa = 0.001 }}
[cohort]
subjects = 8
seed = 2018
'''


def _run(name, first, second, episodes):
    protocol = parse_protocol(_protocol(name, first, second, episodes), source=f"{name}.toml")
    ds = run_protocol(protocol)
    groups = ds["group"].values
    out = {}
    for g in ("dyna-q", "dyna-q-plus"):
        rows = groups == g
        out[g] = {k: ds[k].values[rows] for k in ("steps", "path_length", "reached_goal")}
    return protocol, out


@pytest.fixture(scope="module")
def blocking():
    return _run("blocking-maze", WALL_RIGHT_GAP, WALL_LEFT_GAP, (20, 30))


@pytest.fixture(scope="module")
def shortcut():
    return _run("shortcut-maze", WALL_LEFT_GAP, WALL_BOTH_GAPS, (40, 100))


def test_the_textbook_presets_run_with_the_books_model(blocking):
    protocol, _ = blocking
    for g in protocol.groups:
        p = g.params
        assert (p.model_memory, p.replay_backup, p.replay_alpha, p.volatility_tau) == \
            (1, "sample", None, 0.0), g.name


def test_blocking_maze_dyna_q_plus_recovers_first(blocking):
    _, runs = blocking
    q, plus = runs["dyna-q"], runs["dyna-q-plus"]
    for name, r in runs.items():       # both learned the short way (10 steps) before the block
        before = r["steps"][:, 15:20].mean(axis=1)
        assert (before < 25).all(), (name, before.round(1).tolist())
    # steps to the first 10 goals after the block (each trial is cut at 2000 steps)
    q10, plus10 = q["steps"][:, 20:30].sum(axis=1), plus["steps"][:, 20:30].sum(axis=1)
    msg = f"dyna-q {q10.tolist()}, dyna-q-plus {plus10.tolist()}"
    assert plus10.mean() < 0.5 * q10.mean(), msg
    assert (plus10 < 2000).all(), msg                  # every Dyna-Q+ rat recovers quickly
    assert (q10 > 2000).sum() >= 3, msg                # Dyna-Q: several are stuck behind the wall
    for name, r in runs.items():       # both find the longer way in the end (16 steps)
        assert r["reached_goal"][:, -5:].all(), name
        last = r["path_length"][:, -5:].mean(axis=1)
        assert (last < 25).all(), (name, last.round(1).tolist())


def test_shortcut_maze_dyna_q_keeps_the_old_path_dyna_q_plus_finds_the_new_one(shortcut):
    protocol, runs = shortcut
    world = protocol.world()
    gap = world.cell((9, 4))
    assert protocol.phase_maze(world, 0).cell_of[4, 9] == -1       # closed before the change
    assert protocol.phase_maze(world, 1).cell_of[4, 9] == gap      # open after it
    for name, r in runs.items():       # the long way only (16 steps), in [maze] layout's walls
        assert (r["path_length"][:, :40] >= 16).all(), name
        assert r["reached_goal"][:, 30:40].all(), name
    q_best = runs["dyna-q"]["path_length"][:, -10:].min(axis=1)
    plus_best = runs["dyna-q-plus"]["path_length"][:, -10:].min(axis=1)
    plus_mean = runs["dyna-q-plus"]["path_length"][:, -10:].mean(axis=1)
    msg = (f"shortest of the last 10 trials: dyna-q {q_best.tolist()}, dyna-q-plus "
           f"{plus_best.tolist()}; dyna-q-plus mean {plus_mean.round(1).tolist()}")
    assert (q_best >= 16).sum() >= 7, msg              # Dyna-Q: the old path (16), 7 of 8 at least
    assert (plus_best == 10).sum() >= 7, msg           # Dyna-Q+: the shortcut (10)
    assert np.median(plus_mean) < 14, msg
