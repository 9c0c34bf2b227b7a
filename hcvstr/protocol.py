"""Protocol files: one TOML file states one rat experiment; this module reads and checks it.

A protocol names the maze, the agent, the phases of training, the groups (sham, lesion, other
algorithms) and the cohort; ``docs/protocols.md`` documents every key with examples. Files are
read with the standard library's :mod:`tomllib` and never evaluated. Every problem raises one
:class:`~hcvstr.params.ConfigError` whose message stands on its own line::

    tmaze.toml:14: phases[0].goal: expected a named place of the maze ('A', 'B'), got 'D'
    (e.g. goal = "A")

(on one line): the file, the line where the key is (found by searching the text), the key, what was
expected and a correct example; unknown keys come with a "did you mean" suggestion.

Examples
--------
>>> from hcvstr.protocol import load_protocol
>>> p = load_protocol("tmaze_reversal")                        # a shipped protocol, by name
>>> p.n_episodes, [g.name for g in p.groups]                   # doctest: +SKIP
(100, ['vte-dyna-q'])
"""

from __future__ import annotations

# basic
import dataclasses
import hashlib
import importlib.resources
import itertools
import math
import re
import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

# framework
import numpy as np

# standard library from Python 3.11 on (ruff's py310 target takes it for a third-party module)
try:
    import tomllib
except ModuleNotFoundError:  # Python 3.10
    import tomli as tomllib

# hcvstr
from .params import (
    REMOVED,
    AgentParams,
    ConfigError,
    RewardParams,
    UnreadParameterWarning,
    did_you_mean,
    from_mapping,
)
from .rat import PRESETS, Lesion
from .readers import readers_text, why_unread
from .worlds import (
    MOVES,
    GridWorld,
    Layout,
    Maze,
    Mover,
    _unreachable_hint,
    parse_layout,
    reachable_from,
    union_layout,
)

__all__ = [
    "SHIPPED_DIR",
    "Switch",
    "Phase",
    "Group",
    "Protocol",
    "seed_head",
    "axis_coordinate",
    "shipped_protocols",
    "resolve_protocol",
    "load_protocol",
    "parse_protocol",
]

#: Where the shipped protocols live: the package data of ``hcvstr.protocols`` (the
#: repository's top-level ``protocols/`` folder, installed under that name).
SHIPPED_DIR = Path(str(importlib.resources.files("hcvstr.protocols")))

_TABLES = ("protocol", "maze", "agent", "phases", "groups", "grids", "cohort", "record")
_PROTOCOL_KEYS = ("name", "description", "references")
_REWARD_KEYS = tuple(f.name for f in dataclasses.fields(RewardParams))
_MAZE_KEYS = ("layout", "moves", "movers") + _REWARD_KEYS
_AGENT_FIELDS = {f.name: f for f in dataclasses.fields(AgentParams)}
_AGENT_KEYS = ("algorithm",) + tuple(_AGENT_FIELDS)
_PHASE_KEYS = ("name", "episodes", "goal", "goals", "switch", "cued_goals", "start",
               "trial_ends", "layout") + _REWARD_KEYS
_SWITCH_KEYS = ("after_consecutive_correct", "every")
_GROUP_KEYS = ("name", "agent", "lesion", "lesion_from", "rewards", "seed_key")
_GRID_KEYS = ("name", "agent", "lesion", "lesion_from", "rewards", "axes")
_COHORT_KEYS = ("subjects", "seed")
_RECORD_KEYS = ("episodes",)
_MOVER_KEYS = ("size", "track", "speed")
_LESION_KEYS = ("hippocampus", "ventral_striatum", "dorsal_striatum")
TRIAL_ENDS = ("at-goal", "at-choice")
#: The keys a grid axis may vary: every ``[agent]`` key (``algorithm``: the preset), every reward
#: key of ``[maze]``, a lesioned area (``lesion.hippocampus``) and ``lesion_from``.
_AXIS_KEYS = (_AGENT_KEYS + _REWARD_KEYS + tuple(f"lesion.{a}" for a in _LESION_KEYS)
              + ("lesion_from",))


def _examples() -> dict[str, dict[str, str]]:
    """Every known key of every table, by table (as messages name it), with a correct line.

    The source of the wrong-table hint: a key written in a table that does not take it, but
    another does, is told where it belongs (``"moves is a [maze] key, not an [agent] key (e.g.
    [maze] moves = 4)"``). ``tests/test_protocol_keys.py`` checks that every key of every
    table is here.
    """
    agent = {"algorithm": '"vte-dyna-q"'}
    agent |= {f.name: f.metadata["example"] for f in dataclasses.fields(AgentParams)}
    rewards = {f.name: f.metadata["example"] for f in dataclasses.fields(RewardParams)}
    layout = '"""\\n#####\\n#A.B#\\n##S##\\n#####\\n"""'
    tables = {
        "[protocol]": {"name": '"tmaze"', "description": '"goal A, then goal B"',
                       "references": '["Huang, Zhang & Ruan 2024, Biomimetics 9:315"]'},
        "[maze]": {"layout": layout, "moves": "4",
                   "movers": "[{ size = [3, 3], track = [[4, 10], [14, 10]], speed = 0.5 }]",
                   **rewards},
        "[[maze.movers]]": {"size": "[3, 3]", "track": "[[4, 10], [14, 10]]", "speed": "0.5"},
        "[agent]": agent,
        "[[phases]]": {"name": '"goal-A"', "episodes": "50", "goal": '"A"', "goals": '["A", "B"]',
                       "switch": "{ after_consecutive_correct = 5 }",
                       "cued_goals": '["A", "B"]', "start": '"S"', "trial_ends": '"at-choice"',
                       "layout": layout, **rewards},
        "[[groups]]": {"name": '"sham"', "agent": '{ algorithm = "sarsa" }',
                       "lesion": "{ hippocampus = 1.0 }", "lesion_from": '"test"',
                       "rewards": "{ explore = { r_goal = 0.0 } }",
                       "seed_key": '"dose-hippocampus=0.5"'},
        "[[grids]]": {"name": '"dose"', "agent": '{ algorithm = "sarsa" }',
                      "lesion": "{ ventral_striatum = true }", "lesion_from": '"test"',
                      "rewards": "{ explore = { r_goal = 0.0 } }",
                      "axes": "{ lesion.hippocampus = [0.0, 0.5, 1.0] }"},
        "[cohort]": {"subjects": "10", "seed": "2024"},
        "[record]": {"episodes": "[0, -1]"},
    }
    return {table: {k: f"{table} {k} = {v}" for k, v in keys.items()}
            for table, keys in tables.items()}


#: Keys of the tables written inside another table's key, with the line that writes them.
_NESTED = {
    "a phase's switch": {"after_consecutive_correct":
                         "[[phases]] switch = { after_consecutive_correct = 5 }",
                         "every": "[[phases]] switch = { every = 20 }"},
    "a group's lesion": {"hippocampus": "[[groups]] lesion = { hippocampus = 1.0 }",
                         "ventral_striatum": "[[groups]] lesion = { ventral_striatum = true }",
                         "dorsal_striatum": "[[groups]] lesion = { dorsal_striatum = true }"},
}
KEY_HOMES: dict[str, dict[str, str]] = {**_examples(), **_NESTED}


def _a(label: str) -> str:
    """``"a [maze] key"``, ``"an [agent] key"``, ``"a key of a group's lesion table"``."""
    if not label.startswith("["):
        return f"a key of {label} table"
    return f"{'an' if label.strip('[')[0] in 'aeiou' else 'a'} {label} key"


def _here(path: Key) -> str:
    """The table ``path`` as the wrong-table hint names it (``"an [agent] key"``)."""
    if not path:
        return "a top-level key"
    if len(path) == 1:
        return _a(f"[{path[0]}]")
    if len(path) == 2 and isinstance(path[1], int):
        return _a(f"[[{path[0]}]]")
    if path[:2] == ("maze", "movers"):
        return _a("[[maze.movers]]")
    return f"a key of {_dotted(path)}"


def misplaced_hint(key: str, path: Key) -> str | None:
    """Where ``key`` belongs, when the table at ``path`` does not take it but another does.

    ``"moves is a [maze] key, not an [agent] key (e.g. [maze] moves = 4)"``; None for a key
    no table takes. In a ``[[groups]]`` table an ``[agent]`` key, a lesion area and a reward
    key are also shown as that group's own ``agent``, ``lesion`` or ``rewards`` entry.
    """
    homes = [label for label, keys in KEY_HOMES.items() if key in keys]
    if not homes:
        return None
    examples = [KEY_HOMES[label][key] for label in homes]
    if len(path) == 2 and path[0] == "groups":          # the group's own entry, too
        value = examples[0].split(" = ", 1)[1]
        if "[agent]" in homes:
            examples.append(f"for this group alone agent = {{ {key} = {value} }}")
        elif "[maze]" in homes:
            examples.append(f"for this group alone rewards = {{ <phase> = {{ {key} = {value} }} }}")
        elif "a group's lesion" in homes:
            examples = [e.removeprefix("[[groups]] ") for e in examples]
    if len(path) == 2 and path[0] == "grids" and (key in _AXIS_KEYS or key in _LESION_KEYS):
        axis = f"lesion.{key}" if key in _LESION_KEYS else key
        value = _axis_example(axis)
        examples.append(f"as an axis of this grid axes.{axis} = [{value}, ...]")
    return (f"{key} is {' or '.join(_a(h) for h in homes)}, not {_here(path)} "
            f"(e.g. {', or '.join(examples)})")


@dataclass(frozen=True)
class Switch:
    """When a serial reversal moves the reward to the next place of ``goals``.

    Attributes
    ----------
    rule : {"after_consecutive_correct", "every"}
        After ``n`` correct trials in a row, or every ``n`` trials.
    n : int
        The criterion or the block length.
    """

    rule: str
    n: int


@dataclass(frozen=True)
class Phase:
    """One phase of training: consecutive episodes under one task rule.

    Attributes
    ----------
    name : str
        Shown in the dataset's ``phase`` coordinate.
    episodes : int
        Number of trials.
    goals : tuple of str
        The rewarded place (one entry), the serial-reversal sequence, or the cued places.
    cued : bool
        Whether a cue drawn per trial picks the goal among ``goals`` (cue-guided discrimination).
    switch : Switch or None
        The serial-reversal rule (only with several ``goals`` and no cue).
    starts : tuple of str
        Start places; with more than one, each trial's start is drawn uniformly.
    trial_ends : {"at-goal", "at-choice"}
        Whether a trial runs until the goal (or ``max_steps``), or ends at the first named place
        entered (rewarded only if it is the goal).
    layout : Layout or None
        The phase's own maze (its ``layout`` key): same size, ``S`` and named places as
        ``[maze] layout``, other walls. None: ``[maze] layout``.
    rewards : RewardParams or None
        The reward parameters with the phase's overrides (e.g. ``r_goal = 0.0``). None: the
        ``[maze]`` table's.
    """

    name: str
    episodes: int
    goals: tuple[str, ...]
    cued: bool = False
    switch: Switch | None = None
    starts: tuple[str, ...] = ("S",)
    trial_ends: str = "at-goal"
    layout: Layout | None = None
    rewards: RewardParams | None = None


@dataclass(frozen=True)
class Group:
    """One group of subjects: an algorithm, its parameters and its lesion.

    ``params`` are the values the group's rats run with: the keys written in ``[agent]`` and
    the group's ``agent = {...}``, else the preset's own defaults, else the
    :class:`~hcvstr.params.AgentParams` defaults (:func:`~hcvstr.params.effective_params`).
    ``lesion_from`` names the phase from whose first trial on the lesion acts (a post-training
    lesion); None: from the first trial of the run. ``rewards`` maps a phase name to this
    group's overrides of reward keys in that phase (``rewards = { <phase> = { r_goal = 0.0 } }``,
    values checked and converted), applied over :meth:`Protocol.phase_rewards` by
    :meth:`Protocol.group_rewards`. ``seed_key`` (a grid point's name, or a hand-written
    group's ``seed_key``) makes the subjects' seeds depend on that text instead of the group's
    position (:meth:`spawn_head`). A point of a ``[[grids]]`` table has its ``grid``'s name and
    its ``point``: the value of each axis (protocol key to converted value, in axis order).
    """

    name: str
    algorithm: str
    params: AgentParams
    lesion: Lesion
    lesion_from: str | None = None
    rewards: Mapping[str, Mapping[str, Any]] = dataclasses.field(default_factory=dict)
    seed_key: str | None = None
    grid: str | None = None
    point: Mapping[str, Any] = dataclasses.field(default_factory=dict)

    def lesion_phase(self, phases: Sequence[Phase]) -> int:
        """Index of the phase at which the lesion begins (0 without ``lesion_from``)."""
        if self.lesion_from is None:
            return 0
        return [p.name for p in phases].index(self.lesion_from)

    def spawn_head(self, index: int) -> int:
        """The first entry of this group's subjects' ``SeedSequence`` spawn key.

        The group's position ``index`` in the protocol (as every group before grids), or, for a
        group with a ``seed_key`` (every grid point has one: its name), :func:`seed_head` of
        that key, which depends on nothing else: so a grid's points keep their runs when the
        grid grows.
        """
        return index if self.seed_key is None else seed_head(self.seed_key)


def seed_head(seed_key: str) -> int:
    """The spawn-key head of a group's ``seed_key``: a stable 64-bit hash of the text.

    The first 8 bytes of the SHA-256 digest of the key's UTF-8 bytes, read as a little-endian
    unsigned integer, with bit 63 set: numpy's :class:`~numpy.random.SeedSequence` then reads
    it as two 32-bit words, so the spawn key ``(head, subject)`` is three words long and never
    equals a position-based key ``(group, subject)`` (two words). Python's ``hash`` is salted
    per process and is never used.

    Examples
    --------
    >>> seed_head("dose-hippocampus=0.5") == seed_head("dose-hippocampus=0.5") >= 2 ** 63
    True
    """
    digest = hashlib.sha256(seed_key.encode("utf-8")).digest()
    return int.from_bytes(digest[:8], "little") | (1 << 63)


def axis_coordinate(key: str) -> str:
    """The dataset coordinate of a grid axis: the key without ``lesion.`` (``hippocampus``)."""
    return key.removeprefix("lesion.")


@dataclass(frozen=True)
class Protocol:
    """A validated protocol.

    Attributes
    ----------
    name, description : str
        From the ``[protocol]`` table.
    references : tuple of str
        Literature the protocol reproduces.
    source : str
        The file as named in messages.
    text : str
        The file's text, verbatim (stored in every dataset).
    layout : Layout
        The parsed maze.
    rewards : RewardParams
        Reward parameters and ``max_steps``.
    movers : tuple of Mover
        Moving obstacles.
    agent : AgentParams
        The ``[agent]`` table's parameters (before group overrides), over the defaults of its
        ``algorithm``'s preset (:func:`~hcvstr.params.effective_params`).
    phases : tuple of Phase
    groups : tuple of Group
    subjects : int
        Subjects per group.
    seed : int
        Root seed of the cohort.
    record : tuple of int
        Episode indices (across phases, sorted) whose trajectories are recorded.
    cues : tuple of str
        Every cued place of the protocol in order of first appearance; cue ``cues[i]`` is
        context ``i + 1`` of the state (context 0: no cue).
    episodes_scale : float
        Factor applied to every phase's length by :meth:`shortened` (1.0 as written).
    moves : {8, 4}
        The maze's move set (``[maze] moves``).
    """

    name: str
    description: str
    references: tuple[str, ...]
    source: str
    text: str
    layout: Layout
    rewards: RewardParams
    movers: tuple[Mover, ...]
    agent: AgentParams
    phases: tuple[Phase, ...]
    groups: tuple[Group, ...]
    subjects: int
    seed: int
    record: tuple[int, ...] = ()
    cues: tuple[str, ...] = ()
    episodes_scale: float = 1.0
    moves: int = 8

    @property
    def axes(self) -> tuple[str, ...]:
        """The grid axes of the protocol (protocol keys, ``lesion.hippocampus``), in order.

        Every axis of every ``[[grids]]`` table, in the order written (an axis of two grids
        once); empty without grids.
        """
        return tuple(dict.fromkeys(k for g in self.groups for k in g.point))

    @property
    def n_episodes(self) -> int:
        """Episodes of the whole run (all phases)."""
        return sum(p.episodes for p in self.phases)

    @property
    def n_subjects(self) -> int:
        """Subjects of all groups."""
        return self.subjects * len(self.groups)

    @property
    def phase_offsets(self) -> tuple[int, ...]:
        """Index of the first episode of each phase."""
        out, k = [], 0
        for p in self.phases:
            out.append(k)
            k += p.episodes
        return tuple(out)

    @property
    def sweep_depth(self) -> int:
        """Length of the recorded sweep branches: the deepest sweep of any group (at least 1)."""
        return max(max(1, g.params.max_depth) for g in self.groups)

    def subject(self, index: int) -> tuple[int, int]:
        """``(group index, index within the group)`` of a subject (groups in protocol order)."""
        return divmod(index, self.subjects)

    @property
    def state_layout(self) -> Layout:
        """The layout of the state space: the cells open in any phase.

        ``[maze] layout`` itself when no phase has a layout of its own; otherwise the union of
        the phases' layouts, with ``[maze] layout``'s ``S``, places and ``C`` marks.
        """
        if all(p.layout is None for p in self.phases):
            return self.layout
        return union_layout(self.layout, [p.layout or self.layout for p in self.phases])

    def world(self) -> GridWorld:
        """A fresh world for one subject (its moving obstacles at the start of their tracks).

        Its cells are those of :attr:`state_layout`; :meth:`phase_maze` gives each phase's walls.
        """
        return GridWorld(self.state_layout, rewards=self.rewards, movers=self.movers,
                         n_contexts=1 + len(self.cues), source=self.source, moves=self.moves)

    def phase_maze(self, world: GridWorld, phase: int) -> Maze:
        """The maze the compiled loop reads in phase ``phase`` (index) of a :meth:`world`.

        The phase's own ``layout``, or ``[maze] layout`` for a phase without one: not the
        world's cells (:attr:`state_layout`, open in *any* phase), which would open a later
        phase's shortcut from the first trial.
        """
        layout = self.phases[phase].layout or self.layout
        return world.maze_for(layout.free)

    def group_rewards(self, group: int, phase: int) -> RewardParams:
        """The reward parameters of group ``group`` in phase ``phase`` (indices).

        :meth:`phase_rewards` with the group's ``rewards`` overrides for that phase.
        """
        base = self.phase_rewards(phase)
        override = self.groups[group].rewards.get(self.phases[phase].name)
        return dataclasses.replace(base, **override) if override else base

    def phase_rewards(self, phase: int) -> RewardParams:
        """The reward parameters of phase ``phase`` (index): ``[maze]``'s and its overrides."""
        rewards = self.phases[phase].rewards
        return self.rewards if rewards is None else rewards

    def shortened(self, *, subjects: int | None = None, episodes_scale: float | None = None,
                  seed: int | None = None) -> Protocol:
        """The same experiment with fewer subjects, shorter phases, or another seed.

        Parameters
        ----------
        subjects : int, optional
            Subjects per group.
        episodes_scale : float, optional
            Each phase keeps ``max(1, round(episodes_scale × episodes))`` trials and each
            ``switch.every`` block ``max(1, round(episodes_scale × every))``; a recorded episode
            keeps its relative position within its phase.
        seed : int, optional
            Root seed.
        """
        out = self
        if subjects is not None:
            out = dataclasses.replace(out, subjects=subjects)
        if seed is not None:
            out = dataclasses.replace(out, seed=seed)
        if episodes_scale is not None and episodes_scale != 1.0:
            phases = []
            for p in self.phases:
                sw = p.switch
                if sw is not None and sw.rule == "every":
                    sw = Switch("every", max(1, round(episodes_scale * sw.n)))
                phases.append(dataclasses.replace(
                    p, episodes=max(1, round(episodes_scale * p.episodes)), switch=sw))
            record = set()
            for k in self.record:
                i = max(i for i, o in enumerate(self.phase_offsets) if o <= k)
                rel = (k - self.phase_offsets[i]) / self.phases[i].episodes
                new_offset = sum(q.episodes for q in phases[:i])
                record.add(new_offset + min(phases[i].episodes - 1,
                                            math.floor(rel * phases[i].episodes)))
            out = dataclasses.replace(out, phases=tuple(phases), record=tuple(sorted(record)),
                                      episodes_scale=self.episodes_scale * episodes_scale)
        return out


# ----------------------------------------------------------------------------------------------
# Finding files
# ----------------------------------------------------------------------------------------------

def shipped_protocols() -> dict[str, Path]:
    """The shipped protocols by name (file stem), sorted."""
    return {p.stem: p for p in sorted(SHIPPED_DIR.glob("*.toml"))}


def resolve_protocol(name_or_path: str | Path) -> Path:
    """The file of a protocol given as a path or as a shipped protocol's name.

    Raises
    ------
    ConfigError
        If neither a file of that path nor a shipped protocol of that name exists.
    """
    path = Path(name_or_path)
    if path.is_file():
        return path
    shipped = shipped_protocols()
    stem = path.name[:-5] if path.name.endswith(".toml") else path.name
    if path.parent == Path(".") and stem in shipped:
        return shipped[stem]
    msg = (f"{name_or_path}: no such protocol file or shipped protocol"
           f"{did_you_mean(stem, shipped)}; shipped: {', '.join(shipped) or 'none'}")
    raise ConfigError(msg)


def load_protocol(name_or_path: str | Path, *, strict: bool = False) -> Protocol:
    """Read and validate a protocol file (a path or a shipped protocol's name).

    ``strict``: an agent key that no preset using it reads is an error, not an
    :class:`~hcvstr.params.UnreadParameterWarning` (see :func:`parse_protocol`).

    Raises
    ------
    ConfigError
        For a missing or unreadable file or any problem in its content.
    """
    path = resolve_protocol(name_or_path)
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as err:
        raise ConfigError(f"{path}: cannot read the protocol ({err})") from None
    return parse_protocol(text, source=str(path), strict=strict)


# ----------------------------------------------------------------------------------------------
# Validation
# ----------------------------------------------------------------------------------------------

Key = tuple[str | int, ...]


def _dotted(path: Key) -> str:
    """``("phases", 1, "goal")`` → ``"phases[1].goal"``."""
    out = ""
    for part in path:
        out += f"[{part}]" if isinstance(part, int) else (f".{part}" if out else part)
    return out


def _fmt(value: Any) -> str:
    """A value as it would look in TOML, for messages."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return repr(value)
    if isinstance(value, Mapping):
        return "a table"
    return repr(value)


class _Locator:
    """Line numbers of tables and keys, found by searching the TOML text."""

    _HEADER = re.compile(r"^\s*(\[\[?)\s*([A-Za-z0-9_.\- \"']+?)\s*\]\]?\s*(#.*)?$")

    def __init__(self, text: str):
        self.sections: dict[tuple[str, int], tuple[int, int]] = {}   # (table, n) → (first, end)
        lines = text.splitlines()
        self.lines = lines
        counts: dict[str, int] = {}
        current, first = ("", 0), 0
        for i, line in enumerate(lines):
            m = self._HEADER.match(line)
            if not m:
                continue
            self.sections[current] = (first, i)
            name = m.group(2).replace(" ", "")
            n = counts.get(name, 0) if m.group(1) == "[[" else 0
            counts[name] = n + 1
            current, first = (name, n), i
        self.sections[current] = (first, len(lines))

    def line(self, path: Key) -> int | None:
        """1-based line of ``path`` (a table, an array-of-tables entry or a key), if found."""
        section, rest = ("", 0), [p for p in path if isinstance(p, str)]
        for cut in range(len(path), 0, -1):    # the longest prefix that names a table header
            head, n = path[:cut], 0
            if isinstance(head[-1], int):
                head, n = head[:-1], head[-1]
            if any(isinstance(p, int) for p in head):
                continue
            if (".".join(head), n) in self.sections:
                section = (".".join(head), n)
                rest = [p for p in path[cut:] if isinstance(p, str)]
                break
        first, end = self.sections[section]
        if not rest:
            return first + 1 if section[0] else None
        pattern = re.compile(rf"^\s*[\"']?{re.escape(rest[0])}[\"']?\s*[=.]")
        for i in range(first, end):
            if pattern.match(self.lines[i]):
                return i + 1
        return None


class _Checker:
    """Builds one-line messages for one file, with the line of each key."""

    def __init__(self, source: str, text: str):
        self.source = source
        self.locate = _Locator(text)

    def where(self, path: Key) -> str:
        """``"file:line"`` (or just the file when the line is not found)."""
        line = self.locate.line(path)
        return f"{self.source}:{line}" if line else self.source

    def error(self, path: Key, what: str) -> ConfigError:
        """The error for ``path``: ``file:line: key: what``."""
        key = f"{_dotted(path)}: " if path else ""
        return ConfigError(f"{self.where(path)}: {key}{what}")

    def expect(self, path: Key, expected: str, value: Any, example: str) -> ConfigError:
        """The error for a wrong value."""
        return self.error(path, f"expected {expected}, got {_fmt(value)} (e.g. {example})")

    def table(self, data: Mapping, path: Key, allowed: Sequence[str], example: str,
              required: Mapping[str, str] | None = None) -> Mapping:
        """Check that ``data`` is a table with known keys only and the required ones.

        ``required`` maps each required key to an example of it.
        """
        if not isinstance(data, Mapping):
            raise self.expect(path, "a table", data, example)
        for key in data:
            if key not in allowed:
                if key in REMOVED and "alpha" in allowed:          # an [agent] table
                    raise self.error(path + (key,), REMOVED[key])
                hint = misplaced_hint(key, path)
                if hint is not None:
                    raise self.error(path + (key,), hint)
                raise self.error(path + (key,), f"unknown key{did_you_mean(key, allowed)}; "
                                                f"expected one of {', '.join(allowed)}")
        for key, key_example in (required or {}).items():
            if key not in data:
                raise self.error(path, f"missing key '{key}' (e.g. {key_example})")
        return data

    def integer(self, value: Any, path: Key, minimum: int, example: str) -> int:
        """An integer ≥ ``minimum`` (a negative count is rejected here)."""
        if isinstance(value, bool) or not isinstance(value, int) or value < minimum:
            raise self.expect(path, f"an integer >= {minimum}", value, example)
        return value

    def string(self, value: Any, path: Key, example: str) -> str:
        """A non-empty string."""
        if not isinstance(value, str) or not value.strip():
            raise self.expect(path, "a non-empty string", value, example)
        return value

    def strings(self, value: Any, path: Key, example: str, min_len: int = 0) -> tuple[str, ...]:
        """A list of non-empty strings."""
        ok = (isinstance(value, list) and len(value) >= min_len
              and all(isinstance(v, str) and v for v in value))
        if not ok:
            what = "a list of strings" if min_len <= 1 else f"a list of at least {min_len} places"
            raise self.expect(path, what, value, example)
        return tuple(value)

    def places(self, value: Any, path: Key, layout: Layout, example: str, *, min_len: int = 1,
               allow_start: bool = False) -> tuple[str, ...]:
        """Named places of the layout, given as one string or a list."""
        names = value if isinstance(value, list) else [value]
        known = sorted(layout.places) + (["S"] if allow_start else [])
        if isinstance(value, list):
            self.strings(value, path, example, min_len=min_len)
        for name in names:
            if not isinstance(name, str) or name not in known:
                listing = ", ".join(repr(k) for k in known) or "none"
                kind = "a named place of the maze or 'S'" if allow_start else \
                    "a named place of the maze"
                raise self.expect(path, f"{kind} ({listing})", name, example)
        return tuple(names)


def parse_protocol(text: str, *, source: str = "protocol",
                   overrides: Mapping[str, Mapping[str, Any]] | None = None,
                   strict: bool = False) -> Protocol:
    """Validate a protocol's TOML text.

    Parameters
    ----------
    text : str
        The file's content.
    source : str
        The file as it should be named in messages.
    overrides : mapping of str to mapping, optional
        Values set over the file's, by table: ``{"agent": {"gamma": 0.95}, "maze": {...}}``
        (as if written at the end of that table; the tuning search varies values this way).
    strict : bool, default=False
        Make a parameter that the preset of every group using it never reads an error, not a
        warning (``hcvstr run --strict``).

    Warns
    -----
    UnreadParameterWarning
        One per agent key that no preset using it reads (:mod:`hcvstr.readers`): the file,
        line, key, preset and the presets that do read it, on one line.

    Raises
    ------
    ConfigError
        One line naming the file, the line, the key, what was expected and an example.
    """
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        m = re.search(r" \(at line (\d+), column (\d+)\)", str(err))
        if m is None:
            raise ConfigError(f"{source}: not valid TOML: {err}") from None
        what = str(err).replace(m.group(0), f" (column {m.group(2)})")
        raise ConfigError(f"{source}:{m.group(1)}: not valid TOML: {what}") from None
    for table, values in (overrides or {}).items():
        data[table] = {**data.get(table, {}), **values}
    ck = _Checker(source, text)
    ck.table(data, (), _TABLES, '[protocol] name = "tmaze"',
             required={"protocol": '[protocol] name = "tmaze"',
                       "maze": '[maze] layout = """..."""',
                       "phases": '[[phases]] name = "goal-A", episodes = 50, goal = "A"',
                       "cohort": "[cohort] subjects = 10, seed = 2024"})
    if "groups" not in data and "grids" not in data:
        raise ck.error((), "missing key 'groups' (e.g. [[groups]] name = \"sham\", or a "
                           '[[grids]] table: [[grids]] name = "dose", '
                           "axes.lesion.hippocampus = [0.0, 0.5, 1.0])")

    meta = data["protocol"]
    ck.table(meta, ("protocol",), _PROTOCOL_KEYS, 'name = "tmaze-reversal"',
             required={"name": 'name = "tmaze-reversal"'})
    name = ck.string(meta["name"], ("protocol", "name"), 'name = "tmaze-reversal"')
    description = ck.string(meta.get("description", name), ("protocol", "description"),
                            'description = "goal A, then goal B"')
    references = ck.strings(meta.get("references", []), ("protocol", "references"),
                            'references = ["Huang, Zhang & Ruan 2024, Biomimetics 9:315"]')

    layout, rewards, movers, moves = _maze(ck, data["maze"])
    agent_table = dict(ck.table(data.get("agent", {}), ("agent",), _AGENT_KEYS,
                                'algorithm = "vte-dyna-q"'))
    algorithm = _algorithm(ck, agent_table.pop("algorithm", "vte-dyna-q"), ("agent", "algorithm"))
    agent = PRESETS[algorithm].params(_params(ck, agent_table, ("agent",)))
    maze_rewards = {k: v for k, v in data["maze"].items() if k in _REWARD_KEYS}
    phases, cues = _phases(ck, data["phases"], layout, _MazeSpec(maze_rewards, movers, moves))
    groups: list[Group] = []
    sources: list[dict[str, tuple[Key, Any]]] = []
    if "groups" in data:
        groups, sources = _groups(ck, data["groups"], algorithm, agent_table, phases)
    if "grids" in data:                 # after the hand-written groups: their seeds stay
        taken = {g.name: ("groups", i) for i, g in enumerate(groups)}
        points, point_sources = _grids(ck, data["grids"], data["phases"], algorithm,
                                       agent_table, phases, taken)
        groups, sources = groups + points, sources + point_sources
    groups = tuple(groups)
    _unread(ck, agent_table, sources, groups, strict=strict)
    cohort = data["cohort"]
    ck.table(cohort, ("cohort",), _COHORT_KEYS, "subjects = 10",
             required={"subjects": "subjects = 10", "seed": "seed = 2024"})
    subjects = ck.integer(cohort["subjects"], ("cohort", "subjects"), 1, "subjects = 10")
    seed = ck.integer(cohort["seed"], ("cohort", "seed"), 0, "seed = 2024")
    record = _record(ck, data.get("record", {}), sum(p.episodes for p in phases))
    return Protocol(name=name, description=description, references=references, source=source,
                    text=text, layout=layout, rewards=rewards, movers=movers, agent=agent,
                    phases=phases, groups=groups, subjects=subjects, seed=seed, record=record,
                    cues=cues, moves=moves)


def _maze(ck: _Checker, maze: Mapping
          ) -> tuple[Layout, RewardParams, tuple[Mover, ...], int]:
    """The ``[maze]`` table: layout, rewards, movers (checked by building a world), moves."""
    example = 'layout = """\\n#####\\n#A.B#\\n##S##\\n#####\\n"""'
    ck.table(maze, ("maze",), _MAZE_KEYS, example, required={"layout": example})
    moves = maze.get("moves", 8)
    if isinstance(moves, bool) or moves not in MOVES:
        raise ck.expect(("maze", "moves"), "4 (N, E, S, W) or 8 (with the diagonals)", moves,
                        "moves = 4")
    layout = parse_layout(maze["layout"], source=f"{ck.where(('maze', 'layout'))}: maze.layout",
                          moves=moves)
    reward_values = {k: v for k, v in maze.items() if k in _REWARD_KEYS}
    for key, value in reward_values.items():
        from_mapping(RewardParams, {key: value}, source=ck.where(("maze", key)), prefix="maze.")
    rewards = from_mapping(RewardParams, reward_values, source=ck.source, prefix="maze.")
    raw = maze.get("movers", [])
    mover_example = "[[maze.movers]] size = [3, 3], track = [[4, 10], [14, 10]], speed = 0.5"
    if not isinstance(raw, list):
        raise ck.expect(("maze", "movers"), "an array of tables", raw, mover_example)
    for i, m in enumerate(raw):
        _misplaced_in(ck, m, ("maze", "movers", i), _MOVER_KEYS)
    movers = tuple(Mover.from_mapping(m, source=f"{ck.where(('maze', 'movers', i))}: "
                                                f"maze.movers[{i}]")
                   for i, m in enumerate(raw))
    try:                # the movers' tracks are checked by building a world (with none: no need)
        if movers:
            GridWorld(layout, rewards=rewards, movers=movers, source=ck.source, moves=moves)
    except ConfigError as err:                  # name the mover's line as well
        msg = str(err)
        m = re.search(r"maze\.movers\[(\d+)\]", msg)
        if m:
            prefix = f"{ck.source}: "
            msg = msg.replace(prefix, f"{ck.where(('maze', 'movers', int(m.group(1))))}: ", 1)
        raise ConfigError(msg) from None
    return layout, rewards, movers, int(moves)


@dataclass(frozen=True)
class _MazeSpec:
    """What a phase's layout and reward overrides are checked against."""

    rewards: Mapping[str, Any]       # the [maze] table's reward keys as written
    movers: tuple[Mover, ...]
    moves: int


def _misplaced_in(ck: _Checker, table: Any, path: Key, allowed: Sequence[str]) -> None:
    """The wrong-table hint for a table whose other errors its own parser reports."""
    if isinstance(table, Mapping):
        for key in table:
            hint = misplaced_hint(key, path) if key not in allowed else None
            if hint is not None:
                raise ck.error(path + (key,), hint)


def _unread(ck: _Checker, agent: Mapping, sources: Sequence[Mapping[str, tuple[Key, Any]]],
            groups: Sequence[Group], *, strict: bool) -> None:
    """Warn (or, ``strict``, raise) for every agent key that no preset using it reads.

    A key of a group's ``agent`` table (or a grid's ``agent`` table or axis) is checked against
    that group's preset; a key of ``[agent]``, shared by the groups, against the presets of the
    groups that take it from there (not overriding it): it is unread only when none of them
    reads it. ``sources``: per group, where each key of its own agent table is written (and
    its value). A
    grid's key is reported once, for its first point that does not read it.
    """
    found, seen = [], set()
    for key, value in agent.items():
        users = [g for g, src in zip(groups, sources, strict=True) if key not in src]
        why = [why_unread(key, PRESETS[g.algorithm], g.algorithm, g.params) for g in users]
        if users and all(why):
            found.append((("agent", key), value, why))
    for g, src in zip(groups, sources, strict=True):
        for key, (path, value) in src.items():
            why = why_unread(key, PRESETS[g.algorithm], g.algorithm, g.params) \
                if key != "algorithm" else None
            if why and path not in seen:
                seen.add(path)
                found.append((path, value, [why]))
    for path, value, why in found:
        key = path[-1]
        presets = [w.removeprefix("by preset ") for w in why if w.startswith("by preset ")]
        phrases = [f"by preset{'s' if len(set(presets)) > 1 else ''} "
                   f"{' and '.join(dict.fromkeys(presets))}"] if presets else []
        phrases += list(dict.fromkeys(w for w in why if not w.startswith("by preset ")))
        read_by = readers_text(key, PRESETS)
        remedy = "choose a preset that reads it" if presets else \
            "set " + " and ".join(f"{k} = {_fmt_toml(v)}" for k, v in
                                  _AGENT_FIELDS[key].metadata["read_when"].items())
        if strict:
            raise ck.error(path, f"expected a parameter that is read, got {key} = "
                                 f"{_fmt_toml(value)}, which is not read {' or '.join(phrases)} "
                                 f"(read by {read_by}); remove the key or {remedy} (--strict)")
        warnings.warn(UnreadParameterWarning(
            f"{ck.where(path)}: {_dotted(path)}: not read {' or '.join(phrases)}, so {key} = "
            f"{_fmt_toml(value)} has no effect (read by {read_by})"), stacklevel=4)


def _fmt_toml(value: Any) -> str:
    """A value as TOML writes it (``"q-sum"`` with double quotes, ``true``)."""
    if isinstance(value, bool):
        return "true" if value else "false"
    return f'"{value}"' if isinstance(value, str) else repr(value)


def _algorithm(ck: _Checker, value: Any, path: Key) -> str:
    """An agent preset name."""
    if not isinstance(value, str) or value not in PRESETS:
        hint = did_you_mean(value, PRESETS) if isinstance(value, str) else ""
        raise ck.error(path, f"expected one of {', '.join(PRESETS)}, got {_fmt(value)}{hint} "
                             f'(e.g. algorithm = "vte-dyna-q")')
    return value


def _params(ck: _Checker, values: Mapping, path: Key) -> AgentParams:
    """Agent parameters, each key checked where it is written."""
    prefix = _dotted(path) + "."
    for key, value in values.items():
        from_mapping(AgentParams, {key: value}, source=ck.where(path + (key,)), prefix=prefix)
    return from_mapping(AgentParams, values, source=ck.source, prefix=prefix)


def _phases(ck: _Checker, raw: Any, layout: Layout, spec: _MazeSpec
            ) -> tuple[tuple[Phase, ...], tuple[str, ...]]:
    """The ``[[phases]]`` array and the protocol's cue list."""
    example = '[[phases]] name = "goal-A", episodes = 50, goal = "A"'
    if not isinstance(raw, list) or not raw:
        raise ck.expect(("phases",), "at least one [[phases]] table", raw, example)
    phases, cues, names = [], [], set()
    for i, table in enumerate(raw):
        path: Key = ("phases", i)
        ck.table(table, path, _PHASE_KEYS, example,
                 required={"name": 'name = "goal-A"', "episodes": "episodes = 50"})
        name = ck.string(table["name"], path + ("name",), 'name = "goal-A"')
        if name in names:
            raise ck.error(path + ("name",), f"phase name {name!r} used twice; each phase needs "
                                             'its own name (e.g. name = "goal-B")')
        names.add(name)
        episodes = ck.integer(table["episodes"], path + ("episodes",), 1, "episodes = 50")
        given = [k for k in ("goal", "goals", "cued_goals") if k in table]
        if len(given) != 1:
            raise ck.error(path, "expected exactly one of goal, goals or cued_goals, got "
                                 f"{', '.join(given) or 'none'} (e.g. goal = \"A\")")
        kind = given[0]
        if kind == "goal":
            if isinstance(table["goal"], list):
                raise ck.expect(path + ("goal",), "one named place (a list belongs in goals or "
                                                  "cued_goals)", table["goal"], 'goal = "A"')
            goals = ck.places(table["goal"], path + ("goal",), layout, 'goal = "A"')
        else:
            example_list = f'{kind} = ["A", "B"]'
            if not isinstance(table[kind], list):
                raise ck.expect(path + (kind,), "a list of at least 2 places", table[kind],
                                example_list)
            goals = ck.places(table[kind], path + (kind,), layout, example_list, min_len=2)
            if kind == "cued_goals" and len(set(goals)) != len(goals):
                raise ck.expect(path + (kind,), "distinct places", table[kind], example_list)
        switch = _switch(ck, table, path, kind)
        starts = ck.places(table.get("start", "S"), path + ("start",), layout,
                           'start = "S" or start = ["S", "D"]', allow_start=True)
        clash = sorted(set(starts) & set(goals))
        if clash:
            raise ck.error(path + ("start",), f"expected starts that are never the goal, got "
                                              f"{clash[0]!r}, also in {kind} (e.g. start = \"S\")")
        ends = table.get("trial_ends", "at-goal")
        if ends not in TRIAL_ENDS:
            raise ck.expect(path + ("trial_ends",), 'one of "at-goal", "at-choice"', ends,
                            'trial_ends = "at-choice"')
        if kind == "cued_goals":
            cues.extend(g for g in goals if g not in cues)
        phase_layout = None
        if "layout" in table:
            phase_layout = _phase_layout(ck, table["layout"], path + ("layout",), layout, spec)
            _check_reachable(ck, phase_layout, path + ("layout",), starts, goals, spec.moves)
        overrides = {k: v for k, v in table.items() if k in _REWARD_KEYS}
        rewards = None
        if overrides:
            prefix = _dotted(path) + "."
            for key, value in overrides.items():
                from_mapping(RewardParams, {key: value}, source=ck.where(path + (key,)),
                             prefix=prefix)
            rewards = from_mapping(RewardParams, {**spec.rewards, **overrides},
                                   source=ck.source, prefix=prefix)
        phases.append(Phase(name, episodes, goals, kind == "cued_goals", switch, starts, ends,
                            phase_layout, rewards))
    return tuple(phases), tuple(cues)


def _rc(xy: tuple[int, int]) -> str:
    """``(x, y)`` as the messages count: ``"row y+1, column x+1"``."""
    return f"row {xy[1] + 1}, column {xy[0] + 1}"


def _phase_layout(ck: _Checker, text: Any, path: Key, base: Layout, spec: _MazeSpec) -> Layout:
    """A phase's ``layout``, checked against ``[maze] layout`` and the movers.

    The same size, ``S``, places and (at most) ``C`` marks as ``[maze] layout``, and free cells
    under every mover's track.
    """
    where = f"{ck.where(path)}: {_dotted(path)}"
    lay = parse_layout(text, source=where, moves=spec.moves, check_reachable=False)
    keep = "S and the named places stay where maze.layout has them in every phase"
    if (lay.width, lay.height) != (base.width, base.height):
        raise ConfigError(f"{where}: expected a layout of {base.width} × {base.height} cells (the "
                          f"size of maze.layout), got {lay.width} × {lay.height}; walls may "
                          "change between phases, the maze's size may not")
    if lay.start != base.start:
        raise ConfigError(f"{where}: {_rc(lay.start)}: 'S' is at {_rc(base.start)} in "
                          f"maze.layout; {keep}")
    for name, xy in sorted(base.places.items()):
        if name not in lay.places:
            raise ConfigError(f"{where}: {_rc(xy)}: place '{name}' of maze.layout is missing; "
                              f"{keep} (write '{name}' there)")
        if lay.places[name] != xy:
            raise ConfigError(f"{where}: {_rc(lay.places[name])}: place '{name}' is at "
                              f"{_rc(xy)} in maze.layout; {keep}")
    for name, xy in sorted(lay.places.items()):
        if name not in base.places:
            raise ConfigError(f"{where}: {_rc(xy)}: place '{name}' is not in maze.layout; "
                              f"named places are maze.layout's in every phase")
    extra = sorted(set(lay.choice_points) - set(base.choice_points), key=lambda c: c[::-1])
    if extra:
        raise ConfigError(f"{where}: {_rc(extra[0])}: a 'C' that maze.layout does not mark; the "
                          "choice points are maze.layout's in every phase (write '.' here, or "
                          "mark the cell 'C' in maze.layout)")
    for i, mv in enumerate(spec.movers):
        (x0, y0), (x1, y1) = mv.track
        length = max(abs(x1 - x0), abs(y1 - y0))
        ux, uy = int(np.sign(x1 - x0)), int(np.sign(y1 - y0))
        for o in range(length + 1):
            px, py = x0 + o * ux, y0 + o * uy
            for yy in range(py, py + mv.size[1]):
                for xx in range(px, px + mv.size[0]):
                    if not lay.free[yy, xx]:
                        raise ConfigError(f"{where}: {_rc((xx, yy))}: closes a cell of the track "
                                          f"of maze.movers[{i}]; moving obstacles keep their "
                                          "tracks in every phase (open the cell)")
    return lay


def _check_reachable(ck: _Checker, lay: Layout, path: Key, starts: Sequence[str],
                     goals: Sequence[str], moves: int) -> None:
    """Every goal of a phase must be reachable from each of its starts in its layout."""
    where = f"{ck.where(path)}: {_dotted(path)}"
    for start in dict.fromkeys(starts):
        xy = lay.start if start == "S" else lay.places[start]
        seen = reachable_from(lay.free, xy, moves)
        for goal in dict.fromkeys(goals):
            gx, gy = lay.places[goal]
            if not seen[gy, gx]:
                raise ConfigError(f"{where}: {_rc((gx, gy))}: goal '{goal}' cannot be reached "
                                  f"from '{start}' in this layout ({_unreachable_hint(moves)}); "
                                  "expected every goal of the phase reachable from each of its "
                                  "starts")


def _switch(ck: _Checker, table: Mapping, path: Key, kind: str) -> Switch | None:
    """The serial-reversal rule of a phase with ``goals``."""
    example = "switch = { after_consecutive_correct = 5 }"
    if kind != "goals":
        if "switch" in table:
            raise ck.error(path + ("switch",), f"a switch needs goals = [...], not {kind} "
                                               f'(e.g. goals = ["A", "B"], {example})')
        return None
    if "switch" not in table:
        raise ck.error(path, f"goals = [...] needs a switch rule (e.g. {example} or "
                             "switch = { every = 20 })")
    sw = table["switch"]
    ck.table(sw, path + ("switch",), _SWITCH_KEYS, example)
    if len(sw) != 1:
        raise ck.error(path + ("switch",), "expected exactly one of after_consecutive_correct "
                                           f"or every (e.g. {example})")
    (rule, n), = sw.items()
    rule_example = {"every": "every = 20", "after_consecutive_correct":
                    "after_consecutive_correct = 5"}[rule]
    return Switch(rule, ck.integer(n, path + ("switch", rule), 1, rule_example))


def _groups(ck: _Checker, raw: Any, algorithm: str, agent: Mapping,
            phases: Sequence[Phase]) -> tuple[list[Group], list[dict[str, tuple[Key, Any]]]]:
    """The ``[[groups]]`` array: names, algorithm and parameter overrides, lesions.

    Also, per group, where each key of its ``agent`` table is written and its value (for
    :func:`_unread`).
    """
    example = '[[groups]] name = "lesion", lesion = { hippocampus = 1.0 }'
    if not isinstance(raw, list) or not raw:
        raise ck.expect(("groups",), "at least one [[groups]] table", raw, example)
    groups, names, sources = [], set(), []
    for i, table in enumerate(raw):
        path: Key = ("groups", i)
        ck.table(table, path, _GROUP_KEYS, example, required={"name": 'name = "sham"'})
        name = ck.string(table["name"], path + ("name",), 'name = "sham"')
        if name in names:
            raise ck.error(path + ("name",), f"group name {name!r} used twice; each group needs "
                                             'its own name (e.g. name = "lesion")')
        names.add(name)
        seed_key = None
        if "seed_key" in table:
            seed_key = ck.string(table["seed_key"], path + ("seed_key",),
                                 'seed_key = "dose-hippocampus=0.5"')
        groups.append(_group(ck, table, path, algorithm, agent, phases, name=name,
                             seed_key=seed_key))
        own = table.get("agent", {})
        sources.append({k: (path + ("agent", k), v) for k, v in own.items()})
    return groups, sources


def _group(ck: _Checker, table: Mapping, path: Key, algorithm: str, agent: Mapping,
           phases: Sequence[Phase], *, name: str, seed_key: str | None = None,
           grid: str | None = None, point: Mapping[str, Any] | None = None) -> Group:
    """One group from its table (a ``[[groups]]`` entry, or a grid point's, at ``path``)."""
    override = table.get("agent", {})
    ck.table(override, path + ("agent",), _AGENT_KEYS, 'agent = { algorithm = "sarsa" }')
    override = dict(override)
    group_algorithm = _algorithm(ck, override.pop("algorithm", algorithm),
                                 path + ("agent", "algorithm"))
    _params(ck, override, path + ("agent",))
    # the keys written ([agent] and this group's) < the preset's own defaults < AgentParams'
    params = PRESETS[group_algorithm].params({**agent, **override}, source=ck.source)
    _misplaced_in(ck, table.get("lesion"), path + ("lesion",), _LESION_KEYS)
    lesion = Lesion.from_mapping(table.get("lesion"),
                                 source=f"{ck.where(path + ('lesion',))}: "
                                        f"{_dotted(path + ('lesion',))}")
    lesion_from = table.get("lesion_from")
    if lesion_from is not None:
        # not the group names seen so far nor the groups' example
        phase_names = [p.name for p in phases]
        listing = ", ".join(repr(n) for n in phase_names)
        from_example = f'lesion_from = "{phase_names[-1]}"'
        if not isinstance(lesion_from, str) or lesion_from not in phase_names:
            hint = (did_you_mean(lesion_from, phase_names) if isinstance(lesion_from, str)
                    else "")
            raise ck.error(path + ("lesion_from",),
                           f"expected the name of a phase ({listing}), got "
                           f"{_fmt(lesion_from)}{hint} (e.g. {from_example})")
        if lesion == Lesion():
            raise ck.error(path + ("lesion_from",),
                           "a lesion_from needs a lesion to begin (e.g. lesion = "
                           f"{{ hippocampus = 1.0 }}, {from_example})")
    rewards = _group_rewards(ck, table.get("rewards"), path + ("rewards",), phases)
    return Group(name, group_algorithm, params, lesion, lesion_from, rewards, seed_key, grid,
                 dict(point or {}))


def _axis_example(key: str) -> str:
    """A value of the axis ``key`` as TOML writes it (``0.5``, ``"sarsa"``, ``true``)."""
    if key == "lesion.hippocampus":
        return "0.5"
    if key.startswith("lesion."):
        return "true"
    if key == "lesion_from":
        return '"test"'
    if key == "algorithm":
        return '"sarsa"'
    table = "[agent]" if key in _AGENT_KEYS else "[maze]"
    return KEY_HOMES[table][key].split(" = ", 1)[1]


def _label(value: Any) -> str:
    """An axis value in a group name: ``0.25``, ``3``, ``true``, ``sarsa``."""
    if isinstance(value, bool):
        return "true" if value else "false"
    return value if isinstance(value, str) else repr(value)


def _axis_value(key: str, value: Any, phase_names: Sequence[str]) -> Any:
    """One value of an axis, checked by the key's own check and converted (ConfigError)."""
    if key == "algorithm":
        if not isinstance(value, str) or value not in PRESETS:
            hint = did_you_mean(value, PRESETS) if isinstance(value, str) else ""
            raise ConfigError(f"expected one of {', '.join(PRESETS)}, got {_fmt(value)}{hint}")
        return value
    if key == "lesion_from":
        if not isinstance(value, str) or value not in phase_names:
            hint = did_you_mean(value, phase_names) if isinstance(value, str) else ""
            raise ConfigError(f"expected the name of a phase "
                              f"({', '.join(repr(n) for n in phase_names)}), got "
                              f"{_fmt(value)}{hint}")
        return value
    if key.startswith("lesion."):
        area = key.removeprefix("lesion.")
        return getattr(Lesion.from_mapping({area: value}), area)
    cls = AgentParams if key in _AGENT_FIELDS else RewardParams
    return getattr(from_mapping(cls, {key: value}), key)


def _axis_error(ck: _Checker, grid: int, key: str, what: str) -> ConfigError:
    """``file:line: grids[j].axes.<key>: what``, the line being that of the axis."""
    lines = ck.locate.lines
    first = ck.locate.sections.get(("grids", grid), (None, None))[0]
    line = None
    if first is not None:
        last = key.rsplit(".", 1)[-1]
        pattern = re.compile(rf'(?<![\w-]){re.escape(last)}(?![\w-])["\']?\s*=')
        for i in range(first + 1, len(lines)):
            text = lines[i].split("#", 1)[0]
            header = _Locator._HEADER.match(lines[i])
            if header and (header.group(1) == "[[" or not header.group(2).startswith("grids")):
                break
            if not header and pattern.search(text):
                line = i + 1
                break
    where = f"{ck.source}:{line}" if line else ck.where(("grids", grid, "axes"))
    return ConfigError(f"{where}: {_dotted(('grids', grid, 'axes', key))}: {what}")


def _unknown_axis(key: str, path: Key) -> str:
    """Why ``key`` is no axis, and what is."""
    axes = ("any [agent] key (algorithm: the preset), a reward key of [maze] "
            f"({', '.join(_REWARD_KEYS)}), lesion.hippocampus, lesion.ventral_striatum, "
            "lesion.dorsal_striatum or lesion_from")
    table, _, rest = key.partition(".")
    if table in ("agent", "maze") and rest in _AXIS_KEYS:
        return (f"unknown axis; an axis names an [agent] or [maze] key without its table "
                f"(e.g. axes.{rest} = [{_axis_example(rest)}, ...])")
    if key in _LESION_KEYS:
        return (f"unknown axis; a lesioned area is the axis lesion.{key} "
                f"(e.g. axes.lesion.{key} = [{_axis_example('lesion.' + key)}, ...])")
    hint = misplaced_hint(key, path)
    if hint is not None:
        return f"not a key a grid can vary ({hint}); a grid axis is {axes}"
    return f"unknown axis{did_you_mean(key, _AXIS_KEYS)}; a grid axis is {axes}"


def _axes(ck: _Checker, raw: Any, grid: int, phase_names: Sequence[str]
          ) -> dict[str, list[tuple[Any, Any]]]:
    """A grid's ``axes``: per axis key, its values as written and converted."""
    path: Key = ("grids", grid, "axes")
    example = "axes.lesion.hippocampus = [0.0, 0.5, 1.0]"
    if not isinstance(raw, Mapping) or not raw:
        raise ck.expect(path, "a table of at least one axis, each a key and its list of values",
                        raw, example)
    flat: dict[str, Any] = {}
    for key, values in raw.items():
        if key in ("lesion", "agent", "maze") and isinstance(values, Mapping):
            flat |= {f"{key}.{k}": v for k, v in values.items()}
        else:
            flat[key] = values
    out = {}
    for key, values in flat.items():
        if key not in _AXIS_KEYS:
            raise _axis_error(ck, grid, key, _unknown_axis(key, path))
        value_example = f'"{phase_names[-1]}"' if key == "lesion_from" else _axis_example(key)
        axis_example = f"axes.{key} = [{value_example}, ...]"
        if not isinstance(values, list) or not values:
            raise _axis_error(ck, grid, key, f"expected a non-empty list of values (each value "
                                             f"one point of the grid), got {_fmt(values)} "
                                             f"(e.g. {axis_example})")
        seen: list[tuple[Any, Any]] = []
        for n, value in enumerate(values):
            try:
                converted = _axis_value(key, value, phase_names)
            except ConfigError as err:
                msg = str(err)
                reason = msg[msg.index("expected"):] if "expected" in msg else msg
                reason = re.sub(r" \(e\.g\. [^()]*(\([^()]*\)[^()]*)*\)$", "", reason)
                raise _axis_error(ck, grid, key, f"value {n + 1} of the axis, {_fmt(value)}: "
                                                 f"{reason} (e.g. {axis_example})") from None
            same = [m for m, (_, c) in enumerate(seen)
                    if type(c) is type(converted) and c == converted]
            if same:
                raise _axis_error(ck, grid, key, f"value {n + 1} of the axis, {_fmt(value)}, is "
                                                 f"value {same[0] + 1} again; each value of an "
                                                 f"axis is one point (e.g. {axis_example})")
            seen.append((value, converted))
        out[key] = seen
    return out


def _grids(ck: _Checker, raw: Any, raw_phases: Sequence[Mapping], algorithm: str,
           agent: Mapping, phases: Sequence[Phase], taken: Mapping[str, Key]
           ) -> tuple[list[Group], list[dict[str, tuple[Key, Any]]]]:
    """The ``[[grids]]`` array, expanded: one group per point of each grid's axes' product.

    A point is the group the grid's own keys (``agent``, ``lesion``, ``lesion_from``,
    ``rewards``, as a ``[[groups]]`` table's) give with each axis's value set: an ``[agent]``
    key in its ``agent``, ``lesion.<area>`` in its ``lesion``, ``lesion_from``, and a reward key
    as ``[maze]``'s value would be: in every phase that does not write the key itself, through
    the point's ``rewards`` (the grid's own ``rewards`` still win). A point without a lesion
    drops ``lesion_from``. It is named ``<grid>-<axis>=<value>`` per axis (axes in the order
    written, the coordinate name of each: ``dose-hippocampus=0.25``) and its seed key is its
    name. ``taken``: the hand-written groups' names, with their paths.
    """
    example = '[[grids]] name = "dose", axes.lesion.hippocampus = [0.0, 0.5, 1.0]'
    if not isinstance(raw, list) or not raw:
        raise ck.expect(("grids",), "at least one [[grids]] table", raw, example)
    phase_names = [p.name for p in phases]
    names: dict[str, Key] = dict(taken)
    grids: dict[str, Key] = {}
    groups, sources = [], []
    for j, table in enumerate(raw):
        path: Key = ("grids", j)
        ck.table(table, path, _GRID_KEYS, example,
                 required={"name": 'name = "dose"',
                           "axes": "axes.lesion.hippocampus = [0.0, 0.5, 1.0]"})
        name = ck.string(table["name"], path + ("name",), 'name = "dose"')
        if name in grids:
            raise ck.error(path + ("name",), f"grid name {name!r} used twice; each grid needs "
                                             f'its own name (e.g. name = "{name}-2")')
        if name in taken:
            raise ck.error(path + ("name",), f"grid name {name!r} is also the name of "
                                             f"{_dotted(taken[name])}; a grid needs a name of "
                                             f'its own (e.g. name = "{name}-grid")')
        grids[name] = path
        axes = _axes(ck, table["axes"], j, phase_names)
        base = {k: v for k, v in table.items() if k not in ("name", "axes")}
        for combo in itertools.product(*[[(k, w) for w in values]
                                         for k, values in axes.items()]):
            point = {k: converted for k, (_, converted) in combo}
            written = {k: value for k, (value, _) in combo}
            label = name + "".join(f"-{axis_coordinate(k)}={_label(v)}"
                                   for k, v in point.items())
            if label in names:
                raise ck.error(path + ("name",), f"point {label!r} of this grid has the name of "
                                                 f"{_dotted(names[label])}; group names must be "
                                                 "unique once the grids expand (rename one, e.g. "
                                                 f'name = "{name}-2")')
            names[label] = path
            groups.append(_group(ck, _point_table(base, written, raw_phases), path, algorithm,
                                 agent, phases, name=label, seed_key=label, grid=name,
                                 point=point))
            own = base.get("agent", {})
            src = {k: (path + ("agent", k), v)
                   for k, v in (own.items() if isinstance(own, Mapping) else ())}
            src |= {k: (path + ("axes", k), v) for k, v in written.items() if k in _AGENT_KEYS}
            sources.append(src)
    return groups, sources


def _point_table(base: Mapping, written: Mapping[str, Any], raw_phases: Sequence[Mapping]
                 ) -> dict[str, Any]:
    """The ``[[groups]]`` table of one grid point: the grid's own keys with the axes' values."""
    table = dict(base)
    agent = {k: v for k, v in written.items() if k in _AGENT_KEYS}
    if agent and isinstance(base.get("agent", {}), Mapping):
        table["agent"] = {**base.get("agent", {}), **agent}
    lesion = {k.removeprefix("lesion."): v for k, v in written.items()
              if k.startswith("lesion.")}
    if lesion and isinstance(base.get("lesion", {}), Mapping):
        table["lesion"] = {**base.get("lesion", {}), **lesion}
    if "lesion_from" in written:
        table["lesion_from"] = written["lesion_from"]
    if "lesion_from" in table and isinstance(table.get("lesion", {}), Mapping):
        try:
            if Lesion.from_mapping(table.get("lesion", {})) == Lesion():
                del table["lesion_from"]             # a point without a lesion (f = 0)
        except ConfigError:
            pass                                     # the group's check names it
    rewards = {k: v for k, v in written.items() if k in _REWARD_KEYS}
    given = base.get("rewards", {})
    if rewards and isinstance(given, Mapping) and all(isinstance(t, Mapping)
                                                      for t in given.values()):
        out = {phase: dict(t) for phase, t in given.items()}
        for phase in raw_phases:
            own = {k: v for k, v in rewards.items() if k not in phase}
            if own and isinstance(phase.get("name"), str):
                out[phase["name"]] = {**own, **out.get(phase["name"], {})}
        if out:
            table["rewards"] = out
    return table


def _group_rewards(ck: _Checker, raw: Any, path: Key, phases: Sequence[Phase]
                   ) -> dict[str, RewardParams]:
    """A group's ``rewards``: per phase name, the reward keys that override the phase's."""
    if raw is None:
        return {}
    phase_names = [p.name for p in phases]
    example = f'rewards = {{ {_bare(phase_names[0])} = {{ r_goal = 0.0 }} }}'
    if not isinstance(raw, Mapping) or not raw:
        raise ck.expect(path, "a table of phase names, each a table of reward keys", raw,
                        example)
    out = {}
    for phase_name, table in raw.items():
        if phase_name not in phase_names:
            raise ck.error(path + (phase_name,),
                           f"unknown phase{did_you_mean(phase_name, phase_names)}; expected "
                           f"one of {', '.join(repr(n) for n in phase_names)} (e.g. {example})")
        ck.table(table, path + (phase_name,), _REWARD_KEYS, example)
        prefix = _dotted(path + (phase_name,)) + "."
        for key, value in table.items():
            from_mapping(RewardParams, {key: value}, source=ck.where(path + (phase_name, key)),
                         prefix=prefix)
        out[phase_name] = {key: getattr(from_mapping(RewardParams, {key: value}), key)
                           for key, value in table.items()}
    return out


def _bare(name: str) -> str:
    """A phase name as a TOML key (quoted unless it is a bare key)."""
    return name if re.fullmatch(r"[A-Za-z0-9_-]+", name) else f'"{name}"'


def _record(ck: _Checker, table: Mapping, n_episodes: int) -> tuple[int, ...]:
    """The ``[record]`` table: episode indices (negative counts from the end)."""
    example = "episodes = [0, 49, 50, -1]"
    ck.table(table, ("record",), _RECORD_KEYS, example)
    episodes = table.get("episodes", [])
    ok = isinstance(episodes, list) and all(
        isinstance(k, int) and not isinstance(k, bool) and -n_episodes <= k < n_episodes
        for k in episodes)
    if not ok:
        raise ck.expect(("record", "episodes"),
                        f"a list of episode indices in -{n_episodes} … {n_episodes - 1}",
                        episodes, example)
    return tuple(sorted({k % n_episodes for k in episodes}))
