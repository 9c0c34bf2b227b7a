"""The per-cell loops world construction used before it was vectorised, kept as the reference.

tests/test_big_mazes.py builds worlds with :class:`hcvstr.worlds.GridWorld` and checks that every
array equals the one these loops make, cell by cell.
"""

from __future__ import annotations

import textwrap
from collections import deque
from collections.abc import Sequence

import numpy as np

from hcvstr.params import ConfigError
from hcvstr.worlds import (
    _PLACE_CHARS,
    DX,
    DY,
    Layout,
    _unreachable_hint,
    move_actions,
    resolve_move,
)


def _neighbours(free: np.ndarray, x: int, y: int, moves: int = 8):
    """Cells reachable in one choosable, collision-free move from (x, y)."""
    h, w = free.shape
    for a in move_actions(moves):
        nx, ny = x + int(DX[a]), y + int(DY[a])
        if not (0 <= nx < w and 0 <= ny < h) or not free[ny, nx]:
            continue
        if DX[a] != 0 and DY[a] != 0 and not (free[y, nx] and free[ny, x]):
            continue
        yield nx, ny


def reachable_from(free: np.ndarray, start: tuple[int, int], moves: int = 8) -> np.ndarray:
    """Boolean (height, width) mask of the cells reachable from ``start`` under the move rules."""
    seen = np.zeros_like(free, dtype=bool)
    seen[start[1], start[0]] = True
    queue = deque([start])
    while queue:
        x, y = queue.popleft()
        for nx, ny in _neighbours(free, x, y, moves):
            if not seen[ny, nx]:
                seen[ny, nx] = True
                queue.append((nx, ny))
    return seen


def shortest_path_length(free: np.ndarray, start: tuple[int, int], goal: tuple[int, int],
                         moves: int = 8) -> int:
    """Fewest moves from ``start`` to ``goal`` (breadth-first search); -1 if unreachable."""
    dist = {start: 0}
    queue = deque([start])
    while queue:
        cell = queue.popleft()
        if cell == goal:
            return dist[cell]
        for nxt in _neighbours(free, *cell, moves):
            if nxt not in dist:
                dist[nxt] = dist[cell] + 1
                queue.append(nxt)
    return -1


def parse_layout(text: str, *, source: str = "layout", moves: int = 8,
                 check_reachable: bool = True) -> Layout:
    """Parse an ASCII maze.

    Parameters
    ----------
    text : str
        Rows of ``#``, ``.``, ``S``, ``C`` and capital letters; rows are y (top first),
        columns x. Common indentation and blank lines before and after are ignored.
    source : str
        Named in error messages (a file and key, e.g. ``"tmaze.toml: maze.layout"``).
    moves : {8, 4}, default=8
        The move set under which every named place must be reachable from ``S``.
    check_reachable : bool, default=True
        Whether to require that (a phase's layout checks only its goals, in :mod:`hcvstr.protocol`).

    Raises
    ------
    ConfigError
        For a missing or repeated ``S``, a ragged row, an unknown character, a repeated place
        letter, or a named place that cannot be reached from ``S``; the message names the row and
        column (both counted from 1 at the top left).

    Examples
    --------
    >>> lay = parse_layout("#####\\n#A.B#\\n##S##\\n#####")
    >>> lay.start, lay.places
    ((2, 2), {'A': (1, 1), 'B': (3, 1)})
    """
    if not isinstance(text, str):
        raise ConfigError(f"{source}: expected the maze as a multi-line string, got {text!r}")
    lines = textwrap.dedent(text.expandtabs()).split("\n")
    lines = [ln.rstrip() for ln in lines]
    while lines and not lines[0]:
        lines.pop(0)
    while lines and not lines[-1]:
        lines.pop()
    if not lines:
        raise ConfigError(f"{source}: the layout is empty (e.g. \"#####\\n#A.B#\\n##S##\\n#####\")")
    width = len(lines[0])
    free = np.zeros((len(lines), width), dtype=bool)
    start = None
    places: dict[str, tuple[int, int]] = {}
    choice: list[tuple[int, int]] = []
    for y, line in enumerate(lines):
        if len(line) != width:
            raise ConfigError(
                f"{source}: row {y + 1} has {len(line)} columns, expected {width} like row 1 "
                "(every row of the maze must have the same length)")
        for x, ch in enumerate(line):
            where = f"{source}: row {y + 1}, column {x + 1}"
            if ch == "#":
                continue
            if ch == ".":
                pass
            elif ch == "S":
                if start is not None:
                    raise ConfigError(f"{where}: a second 'S'; the maze must have exactly one "
                                      f"start (the first is at row {start[1] + 1}, column "
                                      f"{start[0] + 1})")
                start = (x, y)
            elif ch == "C":
                choice.append((x, y))
            elif ch in _PLACE_CHARS:
                if ch in places:
                    px, py = places[ch]
                    raise ConfigError(f"{where}: place '{ch}' appears twice (also at row {py + 1}, "
                                      f"column {px + 1}); each letter names one cell")
                places[ch] = (x, y)
            else:
                raise ConfigError(f"{where}: unknown character {ch!r}; expected '#' (obstacle), "
                                  "'.' (free), 'S' (start), 'C' (choice point) or a capital letter "
                                  "(a named place)")
            free[y, x] = True
    if start is None:
        raise ConfigError(f"{source}: no 'S' in the layout; mark the start cell with 'S' "
                          "(e.g. \"#####\\n#A.B#\\n##S##\\n#####\")")
    seen = reachable_from(free, start, moves) if check_reachable else free
    for name, (x, y) in places.items():
        if not seen[y, x]:
            raise ConfigError(f"{source}: row {y + 1}, column {x + 1}: place '{name}' cannot be "
                              f"reached from S ({_unreachable_hint(moves)})")
    return Layout("\n".join(lines), free, start, places, tuple(choice))


def union_layout(base: Layout, layouts: Sequence[Layout]) -> Layout:
    """The layout whose free cells are those free in any of ``layouts``.

    ``S``, the named places and the ``C`` marks are ``base``'s (the layouts of a protocol's
    phases keep them where ``[maze] layout`` has them). The state space of a protocol whose
    phases change the walls: a cell is a state if it is open in any phase. ``base`` itself when
    the union is its free cells (or ``layouts`` is empty).
    """
    if not layouts:
        return base
    free = np.zeros_like(base.free)
    for lay in layouts:
        free |= lay.free
    if np.array_equal(free, base.free):
        return base
    rows = [["." if ok else "#" for ok in row] for row in free]
    for x, y in base.choice_points:
        rows[y][x] = "C"
    for name, (x, y) in base.places.items():
        rows[y][x] = name
    rows[base.start[1]][base.start[0]] = "S"
    return Layout("\n".join("".join(r) for r in rows), free, base.start, dict(base.places),
                  base.choice_points)



class ReferenceTables:
    """The arrays the old GridWorld built by loops, from a (new) world's cells and layout."""

    def __init__(self, world, choice_points="auto"):
        self.layout = world.layout
        self.moves = world.moves
        self.n_contexts = world.n_contexts
        self.n_cells = world.n_cells
        self.n_states = world.n_states
        self.cell_x = world.cell_x
        self.cell_y = world.cell_y
        self.cell_of = world.cell_of
        self.occ = np.zeros_like(world.occ)
        lay = self.layout
        self._build_tables()
        self.choice_cells = np.zeros(self.n_cells, dtype=bool)
        if choice_points == "auto":
            if lay.choice_points:
                for x, y in lay.choice_points:
                    self.choice_cells[self.cell_of[y, x]] = True
            else:
                open_nb = np.array([sum(1 for _ in _neighbours(lay.free, int(x), int(y),
                                                               self.moves))
                                    for x, y in zip(self.cell_x, self.cell_y, strict=True)])
                self.choice_cells[:] = open_nb > 2

    def _build_tables(self):
        h, w = self.cell_of.shape
        nc = self.n_cells
        succ_cell = np.full((nc, 9), -1, dtype=np.int64)
        for c in range(nc):
            x, y = int(self.cell_x[c]), int(self.cell_y[c])
            for k in range(9):
                dx, dy = k % 3 - 1, k // 3 - 1
                nx, ny = x + dx, y + dy
                if 0 <= nx < w and 0 <= ny < h:
                    succ_cell[c, k] = self.cell_of[ny, nx]
        choosable = self._choosable_cells(self.layout.free)
        offs = (np.arange(self.n_contexts, dtype=np.int64) * nc)[:, None, None]
        succ = np.where(succ_cell[None] >= 0, succ_cell[None] + offs, -1)
        self.succ = np.ascontiguousarray(succ.reshape(self.n_states, 9))
        self.choosable = np.ascontiguousarray(np.tile(choosable, (self.n_contexts, 1)))
        self.choosable_cell = choosable

    def _choosable_cells(self, free: np.ndarray) -> np.ndarray:
        """The static action mask (n_cells, 8) of this world's cells with ``free`` the open cells.

        Orthogonal moves are always choosable; a diagonal is when both orthogonal cells it
        passes are open (the corner rule) and the move set has diagonals.
        """
        h, w = free.shape
        choosable = np.zeros((self.n_cells, 8), dtype=bool)
        for c in range(self.n_cells):
            x, y = int(self.cell_x[c]), int(self.cell_y[c])
            for a in range(8):
                dx, dy = int(DX[a]), int(DY[a])
                if dx != 0 and dy != 0:
                    ok = (self.moves == 8 and 0 <= x + dx < w and 0 <= y + dy < h
                          and free[y, x + dx] and free[y + dy, x])
                else:
                    ok = True
                choosable[c, a] = ok
        return choosable

    def transition_table(self) -> tuple[np.ndarray, np.ndarray]:
        """The true transition table of the static world (moving obstacles absent).

        Returns
        -------
        next_state : ndarray of int64, shape (n_states, 8)
            The state each action leads to (the same state on a collision); -1 where the action
            is not choosable.
        collides : ndarray of bool, shape (n_states, 8)
            Whether the action is a collision.
        """
        nxt = np.full((self.n_states, 8), -1, dtype=np.int64)
        col = np.zeros((self.n_states, 8), dtype=bool)
        empty = np.zeros_like(self.occ)
        for s in range(self.n_states):
            c = s % self.n_cells
            off = s - c
            for a in range(8):
                if not self.choosable[s, a]:
                    continue
                c2, hit = resolve_move(c, a, self.cell_x, self.cell_y, self.cell_of, empty)
                nxt[s, a] = off + c2
                col[s, a] = hit
        return nxt, col

