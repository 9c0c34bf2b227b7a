"""World construction by whole-array operations: every array equals the per-cell loops' own.

The reference is the loops world construction used before (tests/_reference_world.py), applied
to the shipped protocols' mazes and phase layouts and to seeded random mazes with walls, a
moving obstacle, several goals and both move sets.
"""

from __future__ import annotations

import numpy as np
import pytest

from hcvstr import ConfigError, GridWorld
from hcvstr.protocol import load_protocol, shipped_protocols
from hcvstr.worlds import (
    Mover,
    parse_layout,
    reachable_from,
    shortest_path_length,
    union_layout,
)
from tests import _reference_world as ref

WORLD_ARRAYS = ("cell_x", "cell_y", "cell_of", "succ", "choosable", "choosable_cell",
                "choice_cells", "place_id", "track_cells")


def _same(a, b, what):
    a, b = np.asarray(a), np.asarray(b)
    assert a.dtype == b.dtype and a.shape == b.shape, what
    assert np.array_equal(a, b), what


def _same_layout(new, old):
    assert new.text == old.text
    _same(new.free, old.free, "free")
    assert new.start == old.start
    assert list(new.places.items()) == list(old.places.items())   # reading order too
    assert new.choice_points == old.choice_points


def _parse_both(text, moves, check_reachable=True):
    """Both parsers' layouts, or both their (identical) error messages."""
    try:
        old = ref.parse_layout(text, source="m.toml", moves=moves,
                               check_reachable=check_reachable)
    except ConfigError as err:
        with pytest.raises(ConfigError) as new_err:
            parse_layout(text, source="m.toml", moves=moves, check_reachable=check_reachable)
        assert str(new_err.value) == str(err)
        return None
    new = parse_layout(text, source="m.toml", moves=moves, check_reachable=check_reachable)
    _same_layout(new, old)
    return new


def _check_world(world, phase_frees=()):
    """Every array of ``world`` (and of its mazes for ``phase_frees``) against the loops'."""
    old = ref.ReferenceTables(world)
    for name in ("succ", "choosable", "choosable_cell", "choice_cells"):
        _same(getattr(world, name), getattr(old, name), name)
    for name, arr in zip(world.maze._fields, world.maze, strict=True):
        if isinstance(arr, np.ndarray):
            _same(arr, getattr(world, name), f"maze.{name}")
    nxt, col = world.transition_table()
    old_nxt, old_col = old.transition_table()
    _same(nxt, old_nxt, "transition_table next")
    _same(col, old_col, "transition_table collides")
    lay = world.layout
    ends = [lay.start, *lay.places.values()]
    for a in ends:
        _same(reachable_from(lay.free, a, world.moves),
              ref.reachable_from(lay.free, a, world.moves), f"reachable from {a}")
        for b in ends:
            assert shortest_path_length(lay.free, a, b, world.moves) == \
                ref.shortest_path_length(lay.free, a, b, world.moves), (a, b)
    for free in phase_frees:
        _same(world.maze_for(free).choosable_cell, old._choosable_cells(free),
              "a phase's choosable_cell")


def _raw_layouts(protocol):
    import tomllib

    data = tomllib.loads(protocol.text)
    return data["maze"]["layout"], [ph["layout"] for ph in data["phases"] if "layout" in ph]


@pytest.mark.parametrize("name", sorted(shipped_protocols()))
def test_shipped_worlds_equal_the_per_cell_loops(name):
    p = load_protocol(name)
    base_text, phase_texts = _raw_layouts(p)
    base = _parse_both(base_text, p.moves)
    phases = [_parse_both(t, p.moves, check_reachable=False) for t in phase_texts]
    if phases:
        _same_layout(union_layout(base, phases), ref.union_layout(base, phases))
        for free in (ph.free for ph in phases):
            _check_reachable_everywhere(free, base, p.moves)
    world = p.world()
    _check_world(world, [ph.free for ph in phases])
    for letter in world.place_names:           # the goal arrays read only the cells' coordinates
        phi, term = world.goal_arrays(letter)
        assert phi.shape == term.shape == (world.n_cells,)


def _check_reachable_everywhere(free, base, moves):
    for xy in [base.start, *base.places.values()]:
        _same(reachable_from(free, xy, moves), ref.reachable_from(free, xy, moves), "phase reach")


def _random_maze(rng, moves):
    """A seeded random maze: walls, S, 2-4 goals, a few C marks, one 2×2 mover's corridor."""
    h, w = rng.integers(8, 30, size=2)
    grid = np.where(rng.random((h, w)) < rng.uniform(0.1, 0.45), "#", ".").astype("<U1")
    grid[0, :] = grid[-1, :] = "#"
    grid[:, 0] = grid[:, -1] = "#"
    ty = int(rng.integers(1, h - 3))
    grid[ty:ty + 2, 1:w - 1] = "."                 # the mover's corridor (rows ty, ty + 1)
    free = [(int(x), int(y)) for y, x in zip(*np.nonzero(grid == "."), strict=True)
            if not ty <= y < ty + 2]
    picks = rng.choice(len(free), size=min(len(free), 6), replace=False)
    letters = ["S", *rng.choice(list("ABGDEF"), size=3, replace=False)]
    marks = letters + (["C", "C"] if rng.random() < 0.5 else [])
    for (x, y), ch in zip([free[i] for i in picks], marks, strict=False):
        grid[y, x] = ch
    text = "\n".join("".join(row) for row in grid)
    mover = Mover((2, 2), ((1, ty), (w - 3, ty)), 0.5)
    return text, mover


@pytest.mark.parametrize("seed", range(12))
def test_random_worlds_equal_the_per_cell_loops(seed):
    rng = np.random.default_rng(seed)
    moves = (8, 4)[seed % 2]
    text, mover = _random_maze(rng, moves)
    lay = _parse_both(text, moves, check_reachable=False)
    _parse_both(text, moves)                       # unreachable places: the same message
    world = GridWorld(lay, movers=[mover], moves=moves, n_contexts=1 + seed % 3)
    closed = lay.free & (rng.random(lay.free.shape) < 0.8)
    closed[lay.start[1], lay.start[0]] = True
    _check_world(world, [closed])
    assert world.track_cells.sum() > 0


@pytest.mark.parametrize("text", [
    "#####\n#S.A#\n####",            # a ragged row
    "#####\n#S.a#\n#####",           # an unknown character
    "#####\n#S.é#\n#####",           # one beyond ASCII
    "#####\n#S.S#\n#####",           # a second start
    "######\n#SA.A#\n######",        # a repeated place
    "#####\n#A.B#\n#####",           # no start
    "#####\n#S#A#\n#####",           # a place that cannot be reached
])
def test_malformed_layouts_give_the_per_cell_loops_message(text):
    _parse_both(text, 8)


def test_an_open_maze_world_equals_the_loops_at_a_few_thousand_cells():
    n = 60
    rows = ["#" * n] + ["#" + "." * (n - 2) + "#"] * (n - 2) + ["#" * n]
    rows[1] = "#S" + "." * (n - 4) + "G#"
    world = GridWorld("\n".join(rows))
    _check_world(world)
    assert world.choice_cells.sum() == (n - 2) ** 2       # every open cell has > 2 neighbours


# -- memory: the estimate before any work, and the refusal ------------------------------------

def _world_bytes(world, phase_mazes):
    arrays = [world.cell_x, world.cell_y, world.cell_of, world.succ, world.choosable,
              world.choosable_cell, world.choice_cells, world.place_id, world.track_cells,
              world.occ, world.layout.free]
    arrays += [a for m in phase_mazes for a in (m.cell_of, m.choosable_cell)]
    return sum(a.nbytes for a in arrays)


@pytest.mark.parametrize("name", ["tmaze_reversal", "bett2012_visual_discrimination",
                                  "huang2024_dynamic", "tolman1930_detour"])
def test_the_memory_estimate_is_the_arrays_a_rat_and_its_world_allocate(name):
    from hcvstr.memory import protocol_rat_memory, rat_memory
    from hcvstr.rat import Rat

    p = load_protocol(name)
    est = protocol_rat_memory(p)            # from the protocol alone, before any world
    world = p.world()
    mazes = [p.phase_maze(world, i) for i, ph in enumerate(p.phases) if ph.layout is not None]
    group = max(p.groups, key=lambda g: g.params.max_depth)
    rat = Rat(world, group.algorithm, group.params, rng=np.random.default_rng(0))
    steps = max(p.group_rewards(g, i).max_steps
                for g in range(len(p.groups)) for i in range(len(p.phases)))
    rat._allocate(steps)                    # as the run does for its longest episodes
    assert est.states == world.n_states
    assert est.hippocampus == sum(a.nbytes for a in rat.hippocampus.model)
    assert est.values == (rat.Q.nbytes + rat.scale.nbytes + rat.outcome.nbytes
                          + rat._silenced.nbytes)
    assert est.recorder == sum(a.nbytes for a in rat._recorder)
    assert est.world == _world_bytes(world, mazes)
    one_goal = sum(a.nbytes for a in world.goal_arrays(p.phases[0].goals[0]))
    assert est.goals % (2 * one_goal) == 0          # the cache and the run's table per goal
    assert est.total == rat_memory(world.height, world.width, world.n_cells, world.n_contexts,
                                   max_steps=steps, max_depth=group.params.max_depth,
                                   n_goal_tables=est.goals // (2 * one_goal),
                                   n_phase_mazes=len(mazes)).total


def test_validate_prints_the_estimate_per_rat(mini, capsys, monkeypatch):
    from hcvstr.cli import main

    monkeypatch.delenv("HCVSTR_MEMORY_LIMIT", raising=False)
    assert main(["validate", str(mini)]) == 0
    out = capsys.readouterr().out
    line = next(ln for ln in out.splitlines() if ln.startswith("  memory: one rat about "))
    assert "states × 8 actions: hippocampus" in line and "at once fit (--jobs)" in line


def _estimate(path):
    from hcvstr.memory import protocol_rat_memory

    return protocol_rat_memory(load_protocol(path)).total


def test_validate_refuses_a_rat_larger_than_the_memory_limit(mini, capsys, monkeypatch):
    from hcvstr.cli import main

    monkeypatch.setenv("HCVSTR_MEMORY_LIMIT", str(_estimate(mini) - 1))
    assert main(["validate", str(mini)]) == 2
    out, err = capsys.readouterr()
    assert out == ""
    lines = err.splitlines()
    assert len(lines) == 1
    assert lines[0].startswith(f"{mini}: one rat's model needs about ")
    assert "allowed by HCVSTR_MEMORY_LIMIT" in lines[0] and "smaller maze" in lines[0]


def test_run_refuses_jobs_whose_rats_exceed_the_limit_and_writes_nothing(tmp_path, mini, capsys,
                                                                       monkeypatch):
    from hcvstr.cli import main
    from hcvstr.memory import format_bytes

    one = _estimate(mini)
    monkeypatch.setenv("HCVSTR_MEMORY_LIMIT", str(int(1.5 * one)))  # one rat fits, two do not
    out = tmp_path / "out.nc"
    assert main(["run", str(mini), "-o", str(out), "--jobs", "2", "--quiet"]) == 2
    std, err = capsys.readouterr()
    assert std == "" and len(err.splitlines()) == 1
    assert f"2 rats at once (--jobs 2) need {format_bytes(2 * one)}" in err
    assert f"more than the {format_bytes(int(1.5 * one))} of memory allowed by" in err
    assert "--jobs 1" in err
    assert not out.exists() and not (tmp_path / "out.nc.parts").exists()


def test_check_fits_counts_at_most_one_rat_per_subject(mini):
    from hcvstr.memory import check_fits, protocol_rat_memory

    p = load_protocol(mini)                     # 2 groups × 2 subjects
    one = protocol_rat_memory(p).total
    check_fits(p, jobs=8, limit=(p.n_subjects * one, "fake"))          # 4 at once fit
    with pytest.raises(ConfigError, match="4 rats at once"):
        check_fits(p, jobs=8, limit=(p.n_subjects * one - 1, "fake"))
    with pytest.raises(ConfigError, match="of memory fake;"):
        check_fits(p, jobs=1, limit=(one - 1, "fake"))


def test_available_memory_is_the_smallest_known_limit(tmp_path, monkeypatch):
    from hcvstr.memory import available_memory

    meminfo = tmp_path / "meminfo"
    meminfo.write_text("MemTotal: 8000000 kB\nMemAvailable:    4000000 kB\n")
    group = tmp_path / "cgroup"
    group.mkdir()
    monkeypatch.delenv("HCVSTR_MEMORY_LIMIT", raising=False)
    assert available_memory(meminfo=meminfo, cgroup=group) == (4000000 * 1024,
                                                              "available (MemAvailable)")
    (group / "memory.max").write_text("3000000000\n")
    (group / "memory.current").write_text("1000000000\n")
    assert available_memory(meminfo=meminfo, cgroup=group) == (
        2000000000, "left to this cgroup (memory.max)")
    monkeypatch.setenv("HCVSTR_MEMORY_LIMIT", "1.5G")
    assert available_memory(meminfo=meminfo, cgroup=group) == (
        int(1.5 * 2**30), "allowed by HCVSTR_MEMORY_LIMIT")
    monkeypatch.setenv("HCVSTR_MEMORY_LIMIT", "lots")
    with pytest.raises(ConfigError, match="HCVSTR_MEMORY_LIMIT: expected a size"):
        available_memory(meminfo=meminfo, cgroup=group)


@pytest.mark.parametrize("order", ["uniform", "prioritised"])
def test_only_a_prioritised_rat_carries_the_replay_queue(order):
    """The queue and the nearness scratch (272 bytes a state) only where replay_order reads
    them; the estimate counts what is allocated."""
    from dataclasses import replace

    from hcvstr.memory import QUEUE_BYTES_PER_STATE, rat_memory
    from hcvstr.params import AgentParams
    from hcvstr.rat import Rat

    world = load_protocol("tmaze_reversal").world()
    rat = Rat(world, "vte-dyna-q", replace(AgentParams(), replay_order=order),
              rng=np.random.default_rng(0))
    hc = rat.hippocampus
    queue = hc.pq_pair.size + hc.pq_key.size + hc.pq_raw.size + hc.pq_pos.size
    assert queue == (4 * 8 * world.n_states if order == "prioritised" else 4)
    est = rat_memory(world.height, world.width, world.n_cells, world.n_contexts,
                     replay_queue=order == "prioritised")
    assert est.hippocampus == sum(a.nbytes for a in hc.model)
    assert (rat_memory(world.height, world.width, world.n_cells, replay_queue=True).hippocampus
            - rat_memory(world.height, world.width, world.n_cells).hippocampus
            == QUEUE_BYTES_PER_STATE * world.n_states - 48)
