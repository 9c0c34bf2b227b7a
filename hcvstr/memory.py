"""How much memory a protocol's rats need, and the check that refuses one that would not fit.

A rat's memory is its arrays, and nearly all of them are per state (``n_cells × n_contexts``)
and per action (8): the hippocampal model (:class:`~hcvstr.hippocampus.Hippocampus`: outcome
counts, rewards and terminal flags over the 9 displacement slots of each (s, a), the most
probable outcome, the experience store, the volatility clocks, the replay's compact copy), the
values (Q; r̂ is the model's), the world's tables (:class:`~hcvstr.worlds.GridWorld`: cell
coordinates, ``cell_of``, ``succ``, the corner rule) and the per-episode goal tables; the
step recorder and event buffer are per step of ``max_steps``. :func:`rat_memory` adds them up
from the maze's size alone, before any array is allocated (``tests/test_big_mazes.py`` checks
it against the arrays a rat and its world do allocate: equal, byte for byte).

The estimate is of the arrays; each process also holds the interpreter, numpy and the compiled
model (about 200–300 MB, the same for any maze), which the check leaves out.

:func:`check_fits` is the refusal ``hcvstr validate`` and ``hcvstr run`` apply before any
work: the rats that run at once (``--jobs`` local workers, else one) times one rat's memory
must not exceed the memory available (:func:`available_memory`).
"""

from __future__ import annotations

# basic
import os
from dataclasses import dataclass
from pathlib import Path

# hcvstr
from .params import ConfigError

__all__ = ["RatMemory", "rat_memory", "protocol_rat_memory", "available_memory", "check_fits",
           "LIMIT_ENV", "format_bytes"]

#: Environment variable that caps the memory the check allows (bytes, or with a suffix K, M, G,
#: T: ``HCVSTR_MEMORY_LIMIT=8G``), for a machine shared with other work; the smaller of it and
#: the memory available is the limit.
LIMIT_ENV = "HCVSTR_MEMORY_LIMIT"

#: Bytes per state of the hippocampal model's arrays (:class:`~hcvstr.hippocampus.Hippocampus`):
#: counts (8 × 9 int32), total (8 int32), best_slot (8 int64), multi (8 bool), reward (8 × 9
#: float64), done (8 × 9 bool), r_hat (8 float64), exp_pair (8 int64), last_seen (8 float64),
#: pred_next (8 int64), pred_reward (8 float64).
MODEL_BYTES_PER_STATE = 8 * 9 * 4 + 8 * 4 + 8 * 8 + 8 + 8 * 9 * 8 + 8 * 9 + 8 * 8 * 5
#: Bytes per state of prioritised replay's queue and scratch, allocated only for a rat with
#: ``replay_order = "prioritised"``: pq_pair, pq_key, pq_raw, pq_pos (8 × 8 bytes each), near
#: (float64) and bfs (int64).
QUEUE_BYTES_PER_STATE = 4 * 8 * 8 + 8 + 8
#: Bytes per state of the world's per-state tables: succ (9 int64) and the action mask (8 bool).
WORLD_BYTES_PER_STATE = 9 * 8 + 8
#: Bytes per cell of the world's per-cell arrays: cell_x, cell_y, place_id (int64), the corner
#: rule (8 bool), choice_cells, track_cells (bool).
CELL_BYTES = 3 * 8 + 8 + 2
#: Bytes per grid square (height × width): cell_of and the movers' occupancy (int64), free (bool).
GRID_BYTES = 8 + 8 + 1


@dataclass(frozen=True)
class RatMemory:
    """One rat's arrays, in bytes, by part (:func:`rat_memory`)."""

    states: int
    hippocampus: int        #: the hippocampal model
    values: int             #: Q, the ventral striatum's running scales, the lesion mask
    recorder: int           #: the step record and the event buffer
    world: int              #: the world's tables (and each phase's walls)
    goals: int              #: the per-episode goal tables (phi, terminal_r)

    @property
    def total(self) -> int:
        """All parts."""
        return self.hippocampus + self.values + self.recorder + self.world + self.goals

    def describe(self) -> str:
        """``"1.42 GB (996004 states × 8 actions: hippocampus 1.35 GB, ...)"``."""
        parts = ", ".join(f"{name} {format_bytes(getattr(self, name))}"
                          for name in ("hippocampus", "values", "world", "goals", "recorder"))
        return f"{format_bytes(self.total)} ({self.states} states × 8 actions: {parts})"


def rat_memory(height: int, width: int, n_cells: int, n_contexts: int = 1, *,
               max_steps: int = 500, max_depth: int = 1, n_goal_tables: int = 1,
               n_phase_mazes: int = 0, replay_queue: bool = False) -> RatMemory:
    """The arrays one rat and its world allocate, from the maze's size (nothing is allocated).

    Parameters
    ----------
    height, width : int
        The maze's grid.
    n_cells : int
        Its free cells (of any phase).
    n_contexts : int, default=1
        Cue contexts (``1 + len(protocol.cues)``); states are ``n_cells × n_contexts``.
    max_steps : int, default=500
        The longest episode (the step recorder's length).
    max_depth : int, default=1
        The sweep depth (the recorder's branch traces).
    n_goal_tables : int, default=1
        Distinct goal tables the rat's episodes use (a goal under one set of rewards).
    n_phase_mazes : int, default=0
        Phases with walls of their own (each a ``cell_of`` and a corner rule).
    replay_queue : bool, default=False
        Prioritised replay's queue and nearness scratch (``replay_order = "prioritised"``):
        :data:`QUEUE_BYTES_PER_STATE` more.

    Returns
    -------
    RatMemory

    Examples
    --------
    >>> m = rat_memory(1000, 1000, 998 * 998)
    >>> round(m.total / 1e9, 2)
    1.59
    """
    ns = n_cells * n_contexts
    hippocampus = MODEL_BYTES_PER_STATE * ns + n_cells + 8 + 3 * 8   # + alive_cell, n_exp, vol
    # prioritised replay's heap (pair, key, priority, place: 8 slots a state) and nearness
    # scratch (near, bfs), else one element each; pq_n
    hippocampus += (QUEUE_BYTES_PER_STATE * ns if replay_queue else 4 * 8 + 2 * 8) + 8
    values = 8 * 8 * ns + 2 * 8 + 3 * 8 + n_cells       # Q, scale, outcome, the lesion mask
    steps, depth = max_steps, max(1, max_depth)
    cap = max(4 * steps, 1 << 16)
    recorder = steps * (6 * 8 + 1 + 8 * depth * 8) + cap * (6 * 8 + 1)
    world = (WORLD_BYTES_PER_STATE * ns + CELL_BYTES * n_cells + GRID_BYTES * height * width
             + n_phase_mazes * (8 * height * width + 8 * n_cells))
    goals = 2 * 2 * 8 * n_cells * n_goal_tables          # the cache and the run's tables
    return RatMemory(ns, hippocampus, values, recorder, world, goals)


def protocol_rat_memory(protocol) -> RatMemory:
    """:func:`rat_memory` of the largest rat of a :class:`~hcvstr.protocol.Protocol`.

    Read from the protocol alone (no world is built): the cells open in any phase, its cue
    contexts, the longest ``max_steps`` of any group in any phase, the deepest sweep of any
    group, the distinct goals per reward setting, the phases with walls of their own.
    """
    lay = protocol.state_layout
    n_cells = int(lay.free.sum())
    steps = max(protocol.group_rewards(g, ph).max_steps
                for g in range(len(protocol.groups)) for ph in range(len(protocol.phases)))
    depth = max(g.params.max_depth for g in protocol.groups)
    goal_tables = {(goal, i if ph.rewards is not None else -1)
                   for i, ph in enumerate(protocol.phases) for goal in ph.goals}
    return rat_memory(lay.height, lay.width, n_cells, 1 + len(protocol.cues), max_steps=steps,
                      max_depth=depth, n_goal_tables=len(goal_tables),
                      n_phase_mazes=sum(ph.layout is not None for ph in protocol.phases),
                      replay_queue=any(g.params.replay_order == "prioritised"
                                       for g in protocol.groups))


def _parse_size(text: str) -> int:
    """``"8G"`` → 8 × 2**30 bytes (also K, M, T; a plain number is bytes)."""
    t = text.strip().upper().removesuffix("B")
    scale = {"K": 1 << 10, "M": 1 << 20, "G": 1 << 30, "T": 1 << 40}.get(t[-1:], 1)
    number = t[:-1] if scale > 1 else t
    value = float(number)
    if not value > 0:
        raise ValueError(text)
    return int(value * scale)


def _meminfo_available(meminfo: Path) -> int | None:
    try:
        for line in meminfo.read_text().splitlines():
            if line.startswith("MemAvailable:"):
                return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    return None


def _cgroup_available(cgroup: Path) -> int | None:
    """What the cgroup (v2) of this process may still allocate, or None without a limit."""
    try:
        limit = (cgroup / "memory.max").read_text().strip()
        if limit == "max":
            return None
        return max(0, int(limit) - int((cgroup / "memory.current").read_text()))
    except (OSError, ValueError):
        return None


def available_memory(*, meminfo: Path = Path("/proc/meminfo"),
                     cgroup: Path = Path("/sys/fs/cgroup")) -> tuple[int, str] | None:
    """The memory this machine can give new work now, and where the figure comes from.

    The smallest of: ``MemAvailable`` in ``/proc/meminfo`` (Linux: free memory plus what the
    kernel can reclaim without swapping), else ``os.sysconf`` free pages × page size; what the
    process's cgroup (v2 ``memory.max`` − ``memory.current``: a container's limit) still allows;
    and ``$HCVSTR_MEMORY_LIMIT`` (:data:`LIMIT_ENV`). None when none of them is known (then
    nothing is refused).

    Raises
    ------
    ConfigError
        For a ``HCVSTR_MEMORY_LIMIT`` that is not a size.
    """
    found = []
    avail = _meminfo_available(meminfo)
    if avail is not None:
        found.append((avail, "available (MemAvailable)"))
    else:
        try:
            found.append((os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE"),
                          "free (sysconf)"))
        except (ValueError, OSError, AttributeError):
            pass
    group = _cgroup_available(cgroup)
    if group is not None:
        found.append((group, "left to this cgroup (memory.max)"))
    env = os.environ.get(LIMIT_ENV)
    if env:
        try:
            found.append((_parse_size(env), f"allowed by {LIMIT_ENV}"))
        except ValueError:
            raise ConfigError(f"{LIMIT_ENV}: expected a size such as 8G or 512M, got "
                              f"{env!r}") from None
    return min(found) if found else None


def format_bytes(n: float) -> str:
    """``1.5 GB``, ``320 MB``, ``12 kB`` (powers of 1000)."""
    for unit, size in (("TB", 1e12), ("GB", 1e9), ("MB", 1e6), ("kB", 1e3)):
        if n >= size:
            return f"{n / size:.3g} {unit}"
    return f"{int(n)} B"


def check_fits(protocol, *, jobs: int = 1, limit: tuple[int, str] | None = None,
               memory: RatMemory | None = None) -> RatMemory:
    """Refuse a protocol whose rats running at once would not fit in memory.

    Parameters
    ----------
    protocol : Protocol
        The protocol (as it will run: after ``--subjects``).
    jobs : int, default=1
        Local worker processes, each running one rat at a time; at most one per subject.
    limit : (int, str), optional
        The memory allowed and what it is (tests pass a small one); default
        :func:`available_memory`.
    memory : RatMemory, optional
        One rat's memory, if already estimated (:func:`protocol_rat_memory`).

    Returns
    -------
    RatMemory
        One rat's estimate.

    Raises
    ------
    ConfigError
        One line naming the protocol file, the estimate and the limit.
    """
    memory = protocol_rat_memory(protocol) if memory is None else memory
    limit = available_memory() if limit is None else limit
    at_once = max(1, min(int(jobs), protocol.n_subjects))
    need = at_once * memory.total
    if limit is not None and need > limit[0]:
        many = (f"{at_once} rats at once (--jobs {jobs}) need {format_bytes(need)}, "
                if at_once > 1 else "")
        fewer = "run fewer jobs at once (--jobs 1) or use" if at_once > 1 else "use"
        raise ConfigError(f"{protocol.source}: one rat's model needs about {memory.describe()};"
                          f" {many}more than the {format_bytes(limit[0])} of memory "
                          f"{limit[1]}; {fewer} a smaller maze or a machine with more memory")
    return memory
