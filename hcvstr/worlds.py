"""Grid worlds: ASCII layouts, the eight (or four) moves and the corner rule, rewards, movers.

A world is built from an ASCII layout (rows are y, columns x, origin top-left)::

    #########
    #A.....B#
    ####C####
    ####.####
    ####S####
    #########

``#`` obstacle, ``.`` free, ``S`` start, ``C`` a marked choice point, any other capital letter a
named place (goal candidate, arm end). Every free cell is one place cell of the hippocampus and
one state per cue context: ``state = context * n_cells + cell``.

Moves (Huang et al. 2024, Figure 8): N, NE, E, SE, S, SW, W, NW, one cell per step. A diagonal is
*not choosable* when either orthogonal cell it passes is blocked (masked for every agent alike). An
orthogonal move (or a choosable diagonal) into an obstacle or the edge is a collision: reward
``r_obs`` and the robot stays. With ``moves=4`` (the von Neumann grid: N, E, S, W) the diagonals
are never choosable; the action arrays keep their eight slots (action indices 0, 2, 4, 6), so the
compiled code is the same for both.

A world may also change its walls between phases of a protocol (:meth:`GridWorld.maze_for`): the
world's cells are then the cells open in any phase, and a cell closed in a phase is an obstacle
there.

Moving obstacles (:class:`Mover`) are k×k blocks that go back and forth along a straight track. The
order within a step is fixed: the obstacles move (never onto the robot: a blocked obstacle waits),
then the robot's move is resolved against the new occupancy, then the reward is given.

The step functions here are compiled with numba and shared by the agents' compiled episode loop
(:mod:`hcvstr.rat`) and by the Python-level :meth:`GridWorld.step` used by the Gymnasium adapter.
"""

from __future__ import annotations

# basic
import textwrap
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import NamedTuple

# framework
import numpy as np
from numba import njit

# hcvstr
from .params import AgentParams, ConfigError, RewardParams, from_mapping
from .portable_math import exp_array

__all__ = [
    "ACTIONS",
    "DX",
    "DY",
    "REVERSE",
    "ACTION_SLOT",
    "STAY_SLOT",
    "MOVES",
    "move_actions",
    "union_layout",
    "Layout",
    "parse_layout",
    "Mover",
    "GridWorld",
    "Maze",
    "Movers",
    "Rewards",
    "world_step",
    "blocked_step",
]

#: Action names in index order.
ACTIONS = ("N", "NE", "E", "SE", "S", "SW", "W", "NW")
#: Column displacement of each action (x grows to the east).
DX = np.array([0, 1, 1, 1, 0, -1, -1, -1], dtype=np.int64)
#: Row displacement of each action (y grows to the south: N is ``dy = -1``).
DY = np.array([-1, -1, 0, 1, 1, 1, 0, -1], dtype=np.int64)
#: The opposite action of each action.
REVERSE = (np.arange(8, dtype=np.int64) + 4) % 8
#: Displacement slot of each action; slot ``k = (dy + 1) * 3 + (dx + 1)`` indexes the 3×3
#: neighbourhood, so a transition model over slots needs O(states × actions) memory.
ACTION_SLOT = (DY + 1) * 3 + (DX + 1)
#: The slot of staying in place (a collision).
STAY_SLOT = 4
#: The move sets a maze may have (``[maze] moves``): 8 (Moore, the paper's) or 4 (von Neumann).
MOVES = (8, 4)


def move_actions(moves: int = 8) -> tuple[int, ...]:
    """The action indices of a move set: all eight, or N, E, S, W = (0, 2, 4, 6) for ``moves=4``.

    Examples
    --------
    >>> [ACTIONS[a] for a in move_actions(4)]
    ['N', 'E', 'S', 'W']
    """
    if moves not in MOVES:
        raise ConfigError(f"moves: expected 4 or 8, got {moves!r} (e.g. moves = 4)")
    return tuple(range(8)) if moves == 8 else (0, 2, 4, 6)

_PLACE_CHARS = set("ABDEFGHIJKLMNOPQRTUVWXYZ")  # capitals except S (start) and C (choice point)


@dataclass(frozen=True)
class Layout:
    """A parsed ASCII maze.

    Attributes
    ----------
    text : str
        The layout as given (dedented, blank edge lines removed).
    free : ndarray of bool, shape (height, width)
        True where a cell is free.
    start : tuple of int
        ``(x, y)`` of ``S``.
    places : dict of str to tuple of int
        Named places ``{letter: (x, y)}``.
    choice_points : tuple of tuple of int
        ``(x, y)`` of every ``C``.
    """

    text: str
    free: np.ndarray
    start: tuple[int, int]
    places: dict[str, tuple[int, int]]
    choice_points: tuple[tuple[int, int], ...]

    @property
    def width(self) -> int:
        """Number of columns."""
        return int(self.free.shape[1])

    @property
    def height(self) -> int:
        """Number of rows."""
        return int(self.free.shape[0])


def _open_moves(free: np.ndarray, moves: int = 8) -> list[tuple[int, np.ndarray]]:
    """For each action of the move set, where it is a choosable, collision-free move.

    Returns ``[(a, mask), ...]`` with ``mask`` (height, width) True at the free cells from which
    action ``a`` enters a free cell (a diagonal: with both orthogonal cells it passes free), for
    the whole grid at once.
    """
    h, w = free.shape
    fp = np.zeros((h + 2, w + 2), dtype=bool)
    fp[1:-1, 1:-1] = free

    def shifted(dx: int, dy: int) -> np.ndarray:
        return fp[1 + dy:1 + dy + h, 1 + dx:1 + dx + w]

    out = []
    for a in move_actions(moves):
        dx, dy = int(DX[a]), int(DY[a])
        mask = free & shifted(dx, dy)
        if dx != 0 and dy != 0:
            mask &= shifted(dx, 0) & shifted(0, dy)
        out.append((a, mask))
    return out


@njit(cache=True)
def _bfs(free, sx, sy, diagonals, dist):
    """Breadth-first search from (sx, sy) over the choosable, collision-free moves; O(cells).

    Fills ``dist`` (height, width; -1 on entry) with the fewest moves from the start, -1 where
    no sequence of moves reaches. The start is searched from even on an obstacle.
    """
    h, w = free.shape
    queue = np.empty(h * w + 1, dtype=np.int64)
    dist[sy, sx] = 0
    queue[0] = sy * w + sx
    head, tail = 0, 1
    while head < tail:
        y, x = divmod(queue[head], w)
        head += 1
        d = dist[y, x] + 1
        for a in range(8):
            dx, dy = DX[a], DY[a]
            if dx != 0 and dy != 0 and not diagonals:
                continue
            nx, ny = x + dx, y + dy
            if nx < 0 or ny < 0 or nx >= w or ny >= h or not free[ny, nx] or dist[ny, nx] >= 0:
                continue
            if dx != 0 and dy != 0 and not (free[y, nx] and free[ny, x]):
                continue
            dist[ny, nx] = d
            queue[tail] = ny * w + nx
            tail += 1


@njit(cache=True)
def _succ_cells(cell_of, cell_x, cell_y, out):
    """Fill ``out[c, k]`` with the cell through displacement slot ``k`` of cell ``c``; O(cells).

    -1 for an obstacle or off the grid; ``k = (dy + 1) * 3 + (dx + 1)``.
    """
    h, w = cell_of.shape
    for c in range(cell_x.shape[0]):
        x = cell_x[c]
        y = cell_y[c]
        for k in range(9):
            nx = x + k % 3 - 1
            ny = y + k // 3 - 1
            out[c, k] = cell_of[ny, nx] if 0 <= nx < w and 0 <= ny < h else -1


def _distances(free: np.ndarray, start: tuple[int, int], moves: int) -> np.ndarray:
    """(height, width) int32 fewest moves from ``start`` (:func:`_bfs`), -1 where unreachable."""
    move_actions(moves)                                   # a bad move set: its message
    free = np.ascontiguousarray(free, dtype=np.bool_)
    dist = np.full(free.shape, -1, dtype=np.int32)
    _bfs(free, int(start[0]), int(start[1]), moves == 8, dist)
    return dist


def reachable_from(free: np.ndarray, start: tuple[int, int], moves: int = 8) -> np.ndarray:
    """Boolean (height, width) mask of the cells reachable from ``start`` under the move rules."""
    return _distances(free, start, moves) >= 0


def shortest_path_length(free: np.ndarray, start: tuple[int, int], goal: tuple[int, int],
                         moves: int = 8) -> int:
    """Fewest moves from ``start`` to ``goal`` (breadth-first search); -1 if unreachable."""
    return int(_distances(free, start, moves)[goal[1], goal[0]])


def _unreachable_hint(moves: int) -> str:
    """How the move rules are stated in a message about an unreachable place."""
    return ("moves = 4: orthogonal moves only" if moves == 4
            else "diagonals may not cut a corner of an obstacle")


def _scan_grid(lines: list[str], source: str):
    """Parse the rows cell by cell, raising ConfigError at the first malformed cell or row.

    The reference of :func:`_parse_grid` (which returns the same for a well-formed layout)
    and the path that names the first error of a malformed one, in reading order.
    """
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
    return free, start, places, choice


_CODE_FREE = np.zeros(128, dtype=bool)
_CODE_FREE[[ord(ch) for ch in "." + "S" + "C" + "".join(sorted(_PLACE_CHARS))]] = True
_CODE_PLACE = np.zeros(128, dtype=bool)
_CODE_PLACE[[ord(ch) for ch in _PLACE_CHARS]] = True


def _parse_grid(lines: list[str]):
    """Parse well-formed rows with whole-array operations; None if anything is malformed.

    Returns ``(free, start, places, choice)`` as :func:`_scan_grid` does (places and choice
    points in reading order), or None for a ragged row, an unknown character, a start that is
    missing or repeated, or a repeated place letter (:func:`_scan_grid` then names it).
    """
    width = len(lines[0])
    if any(len(line) != width for line in lines):
        return None
    codes = np.frombuffer("".join(lines).encode("utf-32-le"), dtype="<u4")
    codes = codes.reshape(len(lines), width)
    if codes.size and int(codes.max()) >= 128:
        return None
    free = _CODE_FREE[codes]
    if not (free | (codes == ord("#"))).all():
        return None
    sy, sx = np.nonzero(codes == ord("S"))
    if sx.size != 1:
        return None
    py, px = np.nonzero(_CODE_PLACE[codes])
    letters = [chr(c) for c in codes[py, px]]
    if len(set(letters)) != len(letters):
        return None
    places = {ch: (int(x), int(y)) for ch, x, y in zip(letters, px, py, strict=True)}
    cy, cx = np.nonzero(codes == ord("C"))
    choice = [(int(x), int(y)) for x, y in zip(cx, cy, strict=True)]
    return free, (int(sx[0]), int(sy[0])), places, choice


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
    parsed = _parse_grid(lines)
    if parsed is None:                 # a malformed layout: the scan that names the first error
        parsed = _scan_grid(lines, source)
    free, start, places, choice = parsed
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
    chars = np.where(free, np.uint8(ord(".")), np.uint8(ord("#")))
    for x, y in base.choice_points:
        chars[y, x] = ord("C")
    for name, (x, y) in base.places.items():
        chars[y, x] = ord(name)
    chars[base.start[1], base.start[0]] = ord("S")
    text = b"\n".join(row.tobytes() for row in chars).decode("ascii")
    return Layout(text, free, base.start, dict(base.places), base.choice_points)


@dataclass(frozen=True)
class Mover:
    """A k×k obstacle moving back and forth along a straight track.

    Parameters
    ----------
    size : tuple of int
        ``(width, height)`` of the block in cells (the paper: 3 × 3).
    track : tuple of tuple of int
        ``((x0, y0), (x1, y1))``: the block's top-left cell at the two ends of its track. The track
        is horizontal, vertical or at 45°.
    speed : float, default=0.5
        Cells per step (the paper: half the robot's speed, i.e. one cell every two steps).
    """

    size: tuple[int, int]
    track: tuple[tuple[int, int], tuple[int, int]]
    speed: float = 0.5

    @classmethod
    def from_mapping(cls, m: Mapping, *, source: str = "maze.movers") -> Mover:
        """Build from ``{"size": [3, 3], "track": [[4, 10], [14, 10]], "speed": 0.5}``."""
        example = "{ size = [3, 3], track = [[4, 10], [14, 10]], speed = 0.5 }"
        if not isinstance(m, Mapping):
            raise ConfigError(f"{source}: expected a table, got {m!r} (e.g. {example})")
        unknown = set(m) - {"size", "track", "speed"}
        if unknown:
            raise ConfigError(f"{source}: unknown key '{sorted(unknown)[0]}'; a mover has size, "
                              f"track and speed (e.g. {example})")

        def pair(v, key):
            ok = (isinstance(v, Sequence) and len(v) == 2
                  and all(isinstance(i, int) and not isinstance(i, bool) for i in v))
            if not ok:
                raise ConfigError(f"{source}.{key}: expected two integers, got {v!r} "
                                  f"(e.g. {example})")
            return int(v[0]), int(v[1])

        if "size" not in m or "track" not in m:
            raise ConfigError(f"{source}: a mover needs size and track (e.g. {example})")
        size = pair(m["size"], "size")
        tr = m["track"]
        if not (isinstance(tr, Sequence) and len(tr) == 2):
            raise ConfigError(f"{source}.track: expected two [x, y] end points, got {tr!r} "
                              f"(e.g. {example})")
        track = (pair(tr[0], "track"), pair(tr[1], "track"))
        speed = m.get("speed", 0.5)
        if isinstance(speed, bool) or not isinstance(speed, (int, float)) or not 0 < speed <= 1:
            raise ConfigError(f"{source}.speed: expected a number in (0, 1] cells per step, got "
                              f"{speed!r} (e.g. {example})")
        return cls(size, track, float(speed))


# ----------------------------------------------------------------------------------------------
# The world as the compiled code reads it
# ----------------------------------------------------------------------------------------------

class Maze(NamedTuple):
    """The static maze, as compiled code reads it (see :class:`GridWorld` for each field)."""

    cell_x: np.ndarray           #: (n_cells,) int64
    cell_y: np.ndarray           #: (n_cells,) int64
    cell_of: np.ndarray          #: (height, width) int64, -1 for obstacles
    choosable_cell: np.ndarray   #: (n_cells, 8) bool, the static corner rule
    succ: np.ndarray             #: (n_states, 9) int64, state through each displacement slot
    n_cells: int
    place_id: np.ndarray         #: (n_cells,) int64, index into place_names or -1
    choice_cells: np.ndarray     #: (n_cells,) bool, cells whose decisions are events


class Movers(NamedTuple):
    """The moving obstacles: their tracks and their state (mutated by :func:`advance_movers`)."""

    origin: np.ndarray   #: (m, 2) int64, top-left cell at the track's start
    unit: np.ndarray     #: (m, 2) int64, unit step along the track
    length: np.ndarray   #: (m,) int64, track length in cells
    size: np.ndarray     #: (m, 2) int64, block width and height
    speed: np.ndarray    #: (m,) float64, cells per step
    off: np.ndarray      #: (m,) int64, current offset along the track
    dir: np.ndarray      #: (m,) int64, current direction (+1 or -1)
    acc: np.ndarray      #: (m,) float64, accumulated fractional motion
    occ: np.ndarray      #: (height, width) int64, how many blocks cover each cell


class Rewards(NamedTuple):
    """The reward parameters (:class:`~hcvstr.params.RewardParams`) as compiled code reads them.

    Scalars only; the per-goal tables (``phi``, ``terminal_r``, from :meth:`GridWorld.goal_arrays`)
    are passed beside it.
    """

    r_obs: float
    r_0: float
    potential: bool          #: reward_form == "potential"
    shaping_gamma: float
    max_steps: int


# ----------------------------------------------------------------------------------------------
# Compiled step functions (shared by the agents' episode loop and GridWorld.step)
# ----------------------------------------------------------------------------------------------

@njit(cache=True, inline="always")
def choosable_now(cell, static_choosable, cell_x, cell_y, occ, out):
    """Fill ``out[8]`` with the actions choosable now at ``cell`` (corner rule with movers).

    The static mask already applies the corner rule to walls; with moving obstacles a diagonal is
    also masked when an obstacle now stands on one of the two orthogonal cells it passes.
    Orthogonal moves are always choosable. Returns the number of choosable actions.
    """
    x = cell_x[cell]
    y = cell_y[cell]
    n = 0
    for a in range(8):
        ok = static_choosable[cell, a]
        if ok and DX[a] != 0 and DY[a] != 0:
            if occ[y, x + DX[a]] > 0 or occ[y + DY[a], x] > 0:
                ok = False
        out[a] = ok
        if ok:
            n += 1
    return n


@njit(cache=True, inline="always")
def _footprint_has(px, py, w, h, x, y):
    """Whether cell (x, y) lies in the w×h block with top-left (px, py)."""
    return px <= x < px + w and py <= y < py + h


@njit(cache=True, inline="always")
def _paint(occ, px, py, w, h, delta):
    for yy in range(py, py + h):
        for xx in range(px, px + w):
            occ[yy, xx] += delta


@njit(cache=True, inline="always")
def advance_movers(mv_origin, mv_unit, mv_len, mv_size, mv_speed, mv_off, mv_dir, mv_acc, occ,
                   robot_x, robot_y):
    """Advance every moving obstacle by one time step; the robot's cell is never entered.

    Each obstacle accumulates ``speed`` per step and moves one cell along its track per whole
    unit, turning round at the track's ends. If its next footprint would cover the robot it waits
    (its accumulator is set so that it moves one cell on the next step, if it can then).
    """
    for m in range(mv_origin.shape[0]):
        if mv_len[m] == 0:
            continue
        mv_acc[m] += mv_speed[m]
        while mv_acc[m] >= 1.0 - 1e-9:        # tolerance: ten steps of 0.1 make one cell
            new = mv_off[m] + mv_dir[m]
            d = mv_dir[m]
            if new > mv_len[m] or new < 0:
                d = -d
                new = mv_off[m] + d
            w = mv_size[m, 0]
            h = mv_size[m, 1]
            nx = mv_origin[m, 0] + new * mv_unit[m, 0]
            ny = mv_origin[m, 1] + new * mv_unit[m, 1]
            if _footprint_has(nx, ny, w, h, robot_x, robot_y):
                mv_acc[m] = 1.0 - mv_speed[m]   # wait; move on the next step it can
                break
            ox = mv_origin[m, 0] + mv_off[m] * mv_unit[m, 0]
            oy = mv_origin[m, 1] + mv_off[m] * mv_unit[m, 1]
            _paint(occ, ox, oy, w, h, -1)
            _paint(occ, nx, ny, w, h, 1)
            mv_off[m] = new
            mv_dir[m] = d
            mv_acc[m] -= 1.0


@njit(cache=True, inline="always")
def resolve_move(cell, a, cell_x, cell_y, cell_of, occ):
    """Resolve action ``a`` from ``cell`` against walls and the current obstacle occupancy.

    Returns ``(new_cell, collided)``. A move into an obstacle or off the grid, or a diagonal that
    would cut the corner of an obstacle, is a collision: the robot stays.
    """
    x = cell_x[cell]
    y = cell_y[cell]
    nx = x + DX[a]
    ny = y + DY[a]
    h, w = cell_of.shape
    if nx < 0 or ny < 0 or nx >= w or ny >= h:
        return cell, True
    target = cell_of[ny, nx]
    if target < 0 or occ[ny, nx] > 0:
        return cell, True
    if DX[a] != 0 and DY[a] != 0:
        if cell_of[y, nx] < 0 or cell_of[ny, x] < 0 or occ[y, nx] > 0 or occ[ny, x] > 0:
            return cell, True
    return target, False


@njit(cache=True, inline="always")
def step_reward(cell, new_cell, collided, phi, terminal_r, rewards):
    """Reward of one move and whether it ends the episode: ``(r, done)``.

    ``terminal_r[c]`` is the reward for entering a terminal cell (NaN elsewhere); ``phi`` is the
    Gaussian goal-distance term λ·exp(−d²/2σ²) per cell; ``rewards`` a :class:`Rewards`.
    """
    if collided:
        return rewards.r_obs, False
    tr = terminal_r[new_cell]
    if not np.isnan(tr):
        return tr, True
    if rewards.potential:
        return rewards.r_0 + rewards.shaping_gamma * phi[new_cell] - phi[cell], False
    return rewards.r_0 + phi[new_cell], False


@njit(cache=True, inline="always")
def world_step(cell, a, cell_x, cell_y, cell_of, mv_origin, mv_unit, mv_len, mv_size, mv_speed,
               mv_off, mv_dir, mv_acc, occ, phi, terminal_r, rewards):
    """One time step of the world: the movers move, the robot's move is resolved, the reward.

    The one step function of the package: the agents' compiled episode loop and
    :meth:`GridWorld.step` (the Gymnasium adapter) both call it. The arrays are the fields of
    :class:`Maze` and :class:`Movers` (passed one by one: in numba's hot loop a tuple of arrays
    costs reference counting per call), ``phi`` and ``terminal_r`` one goal's rows of
    :meth:`GridWorld.goal_arrays`, ``rewards`` a :class:`Rewards`.

    ``a`` was choosable at decision time (before the movers moved), as the agents' actions always
    are; :func:`blocked_step` is the step of an action that was not. (No branch on it here: in
    numba's hot loop every branch of an inlined helper that takes arrays costs reference counting.)

    Returns ``(new_cell, collided, r, done)``.
    """
    advance_movers(mv_origin, mv_unit, mv_len, mv_size, mv_speed, mv_off, mv_dir, mv_acc, occ,
                   cell_x[cell], cell_y[cell])
    new_cell, hit = resolve_move(cell, a, cell_x, cell_y, cell_of, occ)
    r, done = step_reward(cell, new_cell, hit, phi, terminal_r, rewards)
    return new_cell, hit, r, done


@njit(cache=True)
def blocked_step(cell, cell_x, cell_y, mv_origin, mv_unit, mv_len, mv_size, mv_speed, mv_off,
                 mv_dir, mv_acc, occ, phi, terminal_r, rewards):
    """:func:`world_step` of an action that was not choosable: the movers move, the robot collides.

    Returns ``(r, done)`` (the robot stays in ``cell``).
    """
    advance_movers(mv_origin, mv_unit, mv_len, mv_size, mv_speed, mv_off, mv_dir, mv_acc, occ,
                   cell_x[cell], cell_y[cell])
    return step_reward(cell, cell, True, phi, terminal_r, rewards)


# ----------------------------------------------------------------------------------------------
# The world object
# ----------------------------------------------------------------------------------------------

class GridWorld:
    """A grid maze with optional moving obstacles and cue contexts.

    Parameters
    ----------
    layout : str or Layout
        The ASCII maze (see the module docstring).
    rewards : RewardParams or mapping, optional
        Reward parameters and ``max_steps``; defaults documented in :class:`RewardParams`.
    movers : sequence of Mover or mapping, optional
        Moving obstacles. Their tracks must stay on free cells, must not overlap one another, and
        must not cover ``S`` or a named place.
    n_contexts : int, default=1
        Number of cue contexts; the state is ``context * n_cells + cell``.
    choice_points : "auto" or None, default="auto"
        Cells where decisions are logged as events: the ``C`` cells, or (when the layout marks
        none) every free cell with more than two open neighbours.
    source : str
        Named in error messages.
    moves : {8, 4}, default=8
        The move set: 8 (N, NE, E, SE, S, SW, W, NW; the paper's) or 4 (N, E, S, W). With 4,
        the diagonal actions are never choosable (:attr:`choosable` is False there), so every
        agent's choices, sweeps, ties and certainty run over the four moves.

    Attributes
    ----------
    n_cells : int
        Free cells (= place cells).
    n_states : int
        ``n_cells * n_contexts``.
    cell_x, cell_y : ndarray of int64, shape (n_cells,)
        Coordinates of each cell.
    cell_of : ndarray of int64, shape (height, width)
        Cell index at (y, x), -1 for obstacles.
    succ : ndarray of int64, shape (n_states, 9)
        State reached through each displacement slot (-1 for an obstacle); slot 4 is "stay".
    choosable : ndarray of bool, shape (n_states, 8)
        The static action mask (corner rule against walls; no diagonals with ``moves=4``).
    actions : tuple of int
        The action indices of the move set (:func:`move_actions`).
    places : dict of str to int
        Named places by letter, as cell indices.
    choice_cells : ndarray of bool, shape (n_cells,)
        Cells whose decisions are logged as choice-point events.

    Examples
    --------
    >>> w = GridWorld("#####\\n#A.B#\\n##S##\\n#####")
    >>> w.n_cells, w.places
    (4, {'A': 0, 'B': 2})
    """

    def __init__(self, layout: str | Layout, *, rewards: RewardParams | Mapping | None = None,
                 movers: Sequence[Mover | Mapping] = (), n_contexts: int = 1,
                 choice_points: str | None = "auto", source: str = "layout", moves: int = 8):
        if isinstance(moves, bool) or moves not in MOVES:
            raise ConfigError(f"{source}: moves: expected 4 or 8, got {moves!r} (e.g. moves = 4)")
        self.moves = int(moves)
        self.actions = move_actions(self.moves)
        self.layout = layout if isinstance(layout, Layout) else parse_layout(layout, source=source,
                                                                             moves=self.moves)
        if rewards is None or isinstance(rewards, Mapping):
            rewards = from_mapping(RewardParams, rewards, source=source)
        self.rewards: RewardParams = rewards
        if isinstance(n_contexts, bool) or not isinstance(n_contexts, int) or n_contexts < 1:
            raise ConfigError(f"{source}: n_contexts: expected an integer >= 1, got {n_contexts!r}")
        self.n_contexts = n_contexts
        lay = self.layout
        ys, xs = np.nonzero(lay.free)
        self.n_cells = int(xs.size)
        self.n_states = self.n_cells * n_contexts
        self.cell_x = xs.astype(np.int64)
        self.cell_y = ys.astype(np.int64)
        self.cell_of = np.full(lay.free.shape, -1, dtype=np.int64)
        self.cell_of[ys, xs] = np.arange(self.n_cells)
        self.start_cell = int(self.cell_of[lay.start[1], lay.start[0]])
        self.places = {k: int(self.cell_of[y, x]) for k, (x, y) in sorted(lay.places.items())}
        self._build_tables()
        self.choice_cells = np.zeros(self.n_cells, dtype=bool)
        if choice_points == "auto":
            if lay.choice_points:
                cx, cy = np.array(lay.choice_points, dtype=np.int64).T
                self.choice_cells[self.cell_of[cy, cx]] = True
            else:
                open_nb = np.zeros(lay.free.shape, dtype=np.int8)
                for _, mask in _open_moves(lay.free, self.moves):
                    open_nb += mask
                self.choice_cells[:] = open_nb[lay.free] > 2
        self.place_id = np.full(self.n_cells, -1, dtype=np.int64)
        self.place_names = tuple(self.places)
        for i, name in enumerate(self.place_names):
            self.place_id[self.places[name]] = i
        self._init_movers([m if isinstance(m, Mover) else
                           Mover.from_mapping(m, source=f"{source}: maze.movers[{i}]")
                           for i, m in enumerate(movers)], source)
        self.maze = Maze(self.cell_x, self.cell_y, self.cell_of, self.choosable_cell, self.succ,
                         self.n_cells, self.place_id, self.choice_cells)
        self._robot_cell = self.start_cell
        self._context = 0
        self._goal_arrays: tuple[np.ndarray, np.ndarray] | None = None
        self._t = 0

    # -- construction ---------------------------------------------------------------------------
    def _build_tables(self):
        nc = self.n_cells
        succ_cell = np.empty((nc, 9), dtype=np.int64)
        _succ_cells(self.cell_of, self.cell_x, self.cell_y, succ_cell)
        choosable = self._choosable_cells(self.layout.free)
        if self.n_contexts == 1:
            self.succ = succ_cell
        else:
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
        fp = np.zeros((h + 2, w + 2), dtype=bool)     # closed off the grid
        fp[1:-1, 1:-1] = free
        cells = self.layout.free                      # the world's cells, in cell order
        choosable = np.ones((self.n_cells, 8), dtype=bool)
        for a in range(8):
            dx, dy = int(DX[a]), int(DY[a])
            if dx != 0 and dy != 0:
                if self.moves != 8:
                    choosable[:, a] = False
                    continue
                both = fp[1:-1, 1 + dx:1 + dx + w] & fp[1 + dy:1 + dy + h, 1:-1]
                choosable[:, a] = both[cells]
        return choosable

    def maze_for(self, free: np.ndarray | None = None) -> Maze:
        """The maze the compiled loop reads when only the cells of ``free`` are open.

        For a phase of a protocol whose layout changes the walls: the world's cells (and so its
        states, its :attr:`succ` and every array indexed by them) stay; a cell of the world that
        is closed in ``free`` is an obstacle (``cell_of`` is -1 there, so a move into it is a
        collision), and the corner rule is applied to ``free``'s walls. ``free`` must be a
        subset of the world's free cells; None (or the world's own) gives :attr:`maze`.
        """
        if free is None:
            return self.maze
        free = np.asarray(free, dtype=bool)
        if free.shape != self.layout.free.shape or (free & ~self.layout.free).any():
            raise ValueError("free: expected a (height, width) subset of the world's free cells")
        if np.array_equal(free, self.layout.free):
            return self.maze
        cell_of = np.where(free, self.cell_of, -1)
        return self.maze._replace(cell_of=np.ascontiguousarray(cell_of),
                                  choosable_cell=self._choosable_cells(free))

    def _init_movers(self, movers: list[Mover], source: str):
        lay = self.layout
        h, w = lay.free.shape
        m = len(movers)
        self.movers = tuple(movers)
        self.mv_origin = np.zeros((m, 2), dtype=np.int64)
        self.mv_unit = np.zeros((m, 2), dtype=np.int64)
        self.mv_len = np.zeros(m, dtype=np.int64)
        self.mv_size = np.zeros((m, 2), dtype=np.int64)
        self.mv_speed = np.zeros(m, dtype=np.float64)
        swept = np.zeros((h, w), dtype=np.int64)
        self.track_cells = np.zeros(self.n_cells, dtype=bool)
        protected = {lay.start: "S", **{xy: k for k, xy in lay.places.items()}}
        for i, mv in enumerate(movers):
            where = f"{source}: maze.movers[{i}]"
            (x0, y0), (x1, y1) = mv.track
            dx, dy = x1 - x0, y1 - y0
            if not (dx == 0 or dy == 0 or abs(dx) == abs(dy)):
                raise ConfigError(f"{where}.track: expected a horizontal, vertical or 45° track, "
                                  f"got {list(mv.track)} (e.g. track = [[4, 10], [14, 10]])")
            if mv.size[0] < 1 or mv.size[1] < 1:
                raise ConfigError(f"{where}.size: expected positive sizes, got {list(mv.size)} "
                                  "(e.g. size = [3, 3])")
            length = max(abs(dx), abs(dy))
            unit = (int(np.sign(dx)), int(np.sign(dy)))
            for o in range(length + 1):
                px, py = x0 + o * unit[0], y0 + o * unit[1]
                for yy in range(py, py + mv.size[1]):
                    for xx in range(px, px + mv.size[0]):
                        if not (0 <= xx < w and 0 <= yy < h) or not lay.free[yy, xx]:
                            raise ConfigError(
                                f"{where}.track: the block covers row {yy + 1}, column {xx + 1}, "
                                "which is an obstacle or off the maze; a track must run over "
                                "free cells only")
                        if (xx, yy) in protected:
                            raise ConfigError(
                                f"{where}.track: the block passes over '{protected[(xx, yy)]}' "
                                f"at row {yy + 1}, column {xx + 1}; keep tracks off the start "
                                "and the named places")
                        if swept[yy, xx] and swept[yy, xx] != i + 1:
                            raise ConfigError(
                                f"{where}.track: crosses the track of maze.movers"
                                f"[{swept[yy, xx] - 1}] at row {yy + 1}, column {xx + 1}; "
                                "tracks must not overlap")
                        swept[yy, xx] = i + 1
            self.track_cells[self.cell_of[swept == i + 1]] = True
            self.mv_origin[i] = (x0, y0)
            self.mv_unit[i] = unit
            self.mv_len[i] = length
            self.mv_size[i] = mv.size
            self.mv_speed[i] = mv.speed
        self.reset_movers()

    # -- moving obstacles -------------------------------------------------------------------------
    def reset_movers(self) -> None:
        """Put every moving obstacle back at the start of its track (clock zero)."""
        m = len(self.movers)
        self.mv_off = np.zeros(m, dtype=np.int64)
        self.mv_dir = np.ones(m, dtype=np.int64)
        self.mv_acc = np.zeros(m, dtype=np.float64)
        self.occ = np.zeros(self.layout.free.shape, dtype=np.int64)
        for i in range(m):
            x, y = self.mv_origin[i]
            w, h = self.mv_size[i]
            self.occ[y:y + h, x:x + w] += 1

    def mover_state(self) -> Movers:
        """The moving obstacles' tracks and current state, as the compiled step reads them.

        The arrays are the world's own: stepping with them advances the world's movers.
        """
        return Movers(self.mv_origin, self.mv_unit, self.mv_len, self.mv_size, self.mv_speed,
                      self.mv_off, self.mv_dir, self.mv_acc, self.occ)

    def mover_positions(self) -> np.ndarray:
        """Top-left ``(x, y)`` of each moving obstacle now, shape (n_movers, 2)."""
        return self.mv_origin + self.mv_off[:, None] * self.mv_unit

    # -- places, states and goals ---------------------------------------------------------------
    def cell(self, where: str | int | tuple[int, int] | list[int]) -> int:
        """Cell index of a named place, ``"S"``, an ``(x, y)`` pair, or a cell index."""
        if isinstance(where, str):
            if where == "S":
                return self.start_cell
            if where not in self.places:
                msg = (f"unknown place {where!r}; the layout names "
                       f"{', '.join(repr(p) for p in self.places) or 'no places'} (and 'S')")
                raise ConfigError(msg)
            return self.places[where]
        if isinstance(where, (tuple, list)):
            if len(where) != 2:
                raise ConfigError(f"expected a place name or [x, y], got {where!r}")
            x, y = where
            c = int(self.cell_of[y, x]) if 0 <= y < self.height and 0 <= x < self.width else -1
            if c < 0:
                raise ConfigError(f"({x}, {y}) is not a free cell of the maze")
            return c
        c = int(where)
        if not 0 <= c < self.n_cells:
            raise ConfigError(f"cell index {c} outside 0..{self.n_cells - 1}")
        return c

    @property
    def width(self) -> int:
        """Number of columns."""
        return self.layout.width

    @property
    def height(self) -> int:
        """Number of rows."""
        return self.layout.height

    def state(self, cell: int, context: int = 0) -> int:
        """State index of a cell in a cue context."""
        return context * self.n_cells + cell

    def goal_arrays(self, goal: str | int, terminals: Sequence[str | int] | None = None, *,
                    rewards: RewardParams | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Per-cell reward arrays for one episode: ``(phi, terminal_r)``.

        Parameters
        ----------
        goal : place name or cell
            The rewarded place: entering it gives ``r_goal`` and ends the episode.
        terminals : sequence of place names or cells, optional
            Further places that end the episode unrewarded (``r_wrong``), as in single-choice
            trials.
        rewards : RewardParams, optional
            The reward parameters to use instead of the world's (a phase's overrides).

        Returns
        -------
        phi : ndarray, shape (n_cells,)
            λ·exp(−d²/(2σ²)) with d the Euclidean distance from each cell to the goal.
        terminal_r : ndarray, shape (n_cells,)
            Reward on entering a terminal cell; NaN for every other cell.
        """
        rp = self.rewards if rewards is None else rewards
        g = self.cell(goal)
        d2 = (self.cell_x - self.cell_x[g]) ** 2 + (self.cell_y - self.cell_y[g]) ** 2
        sigma = rp.sigma_for(self.width, self.height)
        phi = rp.lam * exp_array(-d2 / (2.0 * sigma * sigma))   # the same bits everywhere
        terminal_r = np.full(self.n_cells, np.nan)
        for t in terminals or ():
            terminal_r[self.cell(t)] = rp.r_wrong
        terminal_r[g] = rp.r_goal
        return phi, terminal_r

    def reward_rule(self, gamma: float | None = None, *,
                    rewards: RewardParams | None = None) -> Rewards:
        """The reward parameters as the compiled step reads them (:class:`Rewards`).

        ``gamma`` is the discount of the agent moving here: the potential-based form's γ_Φ
        follows it unless ``shaping_gamma`` is set (default: the default agent's γ).
        ``rewards`` replaces the world's reward parameters (a phase's overrides).
        """
        rp = self.rewards if rewards is None else rewards
        g = AgentParams().gamma if gamma is None else gamma
        return Rewards(float(rp.r_obs), float(rp.r_0), rp.reward_form == "potential",
                       rp.shaping_gamma_for(g), int(rp.max_steps))

    def check_episode(self, goal: str | int, start: str | int = "S", context: int = 0,
                      terminals: Sequence[str | int] | None = None, *, where: str = ""
                      ) -> tuple[int, int, tuple[int, ...]]:
        """Validate one episode's goal, start, context and terminals; return their cells.

        The one validation routine of episode set-up (:meth:`reset`, :meth:`Rat.run
        <hcvstr.rat.Rat.run>`, the Gymnasium adapter).

        Parameters
        ----------
        goal, start : place name, cell or (x, y)
            The rewarded place and the start.
        context : int
            Cue context, in ``0 .. n_contexts - 1``.
        terminals : sequence of places, optional
            Further places that end the episode unrewarded.
        where : str
            Prefix of error messages (e.g. ``"episode 3: "``).

        Returns
        -------
        goal_cell, start_cell : int
        terminal_cells : tuple of int

        Raises
        ------
        ConfigError
            For an unknown place, a context out of range, a start that is the goal, or a start
            on a moving obstacle's track.
        """
        if isinstance(context, bool) or not isinstance(context, (int, np.integer)) \
                or not 0 <= context < self.n_contexts:
            raise ConfigError(f"{where}context: expected an integer in 0..{self.n_contexts - 1},"
                              f" got {context!r}")
        try:
            g = self.cell(goal)
            c = self.cell(start)
            terms = tuple(self.cell(t) for t in terminals or ())
        except ConfigError as err:
            raise ConfigError(f"{where}{err}") from None
        if c == g:
            raise ConfigError(f"{where}start {start!r} is the goal {goal!r}; the goal is "
                              "rewarded on entering it, so it cannot be the start")
        if self.track_cells[c]:
            raise ConfigError(f"{where}start {start!r} lies on a moving obstacle's track; start "
                              "episodes off the tracks")
        return g, c, terms

    # -- the true model ----------------------------------------------------------------------------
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
        nc = self.n_cells
        cell_next = np.empty((nc, 8), dtype=np.int64)
        cell_hit = np.empty((nc, 8), dtype=bool)
        succ = self.succ[:nc]                   # context 0: the cells themselves
        for a in range(8):                      # resolve_move against walls only
            dx, dy = int(DX[a]), int(DY[a])
            target = succ[:, ACTION_SLOT[a]]
            hit = target < 0
            if dx != 0 and dy != 0:
                hit |= (succ[:, (dx + 1) + 3] < 0) | (succ[:, 3 * (dy + 1) + 1] < 0)
            cell_hit[:, a] = hit
            cell_next[:, a] = np.where(hit, np.arange(nc), target)
        offs = np.repeat(np.arange(self.n_contexts, dtype=np.int64) * nc, nc)[:, None]
        nxt = np.where(self.choosable, np.tile(cell_next, (self.n_contexts, 1)) + offs, -1)
        col = self.choosable & np.tile(cell_hit, (self.n_contexts, 1))
        return nxt, col

    # -- Python-level stepping (Gymnasium adapter, tests) ------------------------------------------
    def reset(self, *, goal: str | int, start: str | int = "S", context: int = 0,
              terminals: Sequence[str | int] | None = None) -> int:
        """Place the robot for a new episode and return its state (movers keep their clock).

        Raises ConfigError as :meth:`check_episode` does.
        """
        g, c, terms = self.check_episode(goal, start, context, terminals)
        self._goal_arrays = self.goal_arrays(g, terms)
        self._robot_cell = c
        self._context = int(context)
        self._t = 0
        return self.state(c, self._context)

    @property
    def robot_cell(self) -> int:
        """The robot's cell in the Python-level stepping API (:meth:`reset`, :meth:`step`)."""
        return self._robot_cell

    def action_mask(self) -> np.ndarray:
        """Actions choosable now (uint8, shape (8,)), the corner rule applied with the movers."""
        out = np.zeros(8, dtype=np.bool_)
        choosable_now(self._robot_cell, self.choosable_cell, self.cell_x, self.cell_y, self.occ,
                      out)
        return out.astype(np.uint8)

    def step(self, action: int) -> tuple[int, float, bool, bool, dict]:
        """One time step: movers move, the robot's move is resolved, the reward is given.

        Returns ``(state, reward, terminated, truncated, info)`` as Gymnasium does; ``info`` has
        ``collided``, ``cell``, ``xy`` and ``action_mask`` (for the next decision). An action that
        is not choosable is treated as a collision.
        """
        if self._goal_arrays is None:
            raise RuntimeError("call reset() before step()")
        a = int(action)
        if not 0 <= a < 8:
            raise ValueError(f"action {action!r} outside 0..7 ({', '.join(ACTIONS)})")
        allowed = bool(self.action_mask()[a])
        phi, terminal_r = self._goal_arrays
        args = (self.cell_x, self.cell_y, self.cell_of, self.mv_origin, self.mv_unit,
                self.mv_len, self.mv_size, self.mv_speed, self.mv_off, self.mv_dir, self.mv_acc,
                self.occ, phi, terminal_r, self.reward_rule())
        if allowed:
            new, hit, r, done = world_step(self._robot_cell, a, *args)
        else:
            new, hit = self._robot_cell, True
            r, done = blocked_step(self._robot_cell, *args[:2], *args[3:])
        self._robot_cell = int(new)
        self._t += 1
        truncated = (not done) and self._t >= self.rewards.max_steps
        info = {"collided": bool(hit), "cell": int(new),
                "xy": (int(self.cell_x[new]), int(self.cell_y[new])),
                "action_mask": self.action_mask()}
        return self.state(int(new), self._context), float(r), bool(done), truncated, info
