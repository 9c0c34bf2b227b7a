"""One subject's run through a protocol's phases: trial schedules, reversals, cues, records.

Each subject has one generator, derived from the protocol's root seed and its (group, subject)
position with :class:`numpy.random.SeedSequence` (:func:`subject_rng`); for a grid point (a group
with a ``seed_key``) the group's position is replaced by the hash of its seed key
(:meth:`hcvstr.protocol.Group.spawn_head`), so that a growing grid keeps its points' runs. The
rat draws everything from it — its lesion's silenced cells first, then, phase by phase, the trial
draws of the task (cues, then start places, for the whole phase) followed by the phase's
episodes. So a subject's run depends on the protocol and the seed only, never on which process
or machine runs it.

A phase runs as few compiled blocks as it can (:meth:`hcvstr.Rat.run`): the whole phase, or in
serial reversals with ``after_consecutive_correct = n`` the episodes up to the next possible
switch (after a streak of c correct trials no switch can come within the next n − c trials).
Long phases are cut into blocks of at most :data:`BLOCK` episodes so that progress can be shown;
the rat's state carries over between blocks, so the cut changes nothing in the results.

Each phase runs in its own walls (its ``layout``, over the protocol's one state space:
:meth:`~hcvstr.protocol.Protocol.phase_maze`) and with its own reward parameters; a group's
``lesion_from`` lesion begins before the first episode of the named phase
(:meth:`hcvstr.Rat.activate_lesion`). The subject's record of which areas were silenced in each
episode is :attr:`SubjectRun.silenced`.
"""

from __future__ import annotations

# basic
from collections.abc import Callable
from dataclasses import dataclass, field

# framework
import numpy as np

# hcvstr
from .dorsal_striatum import epsilon_at
from .protocol import Phase, Protocol
from .rat import SUMMARY_FIELDS, Rat
from .worlds import GridWorld, Maze

__all__ = ["AREAS", "BLOCK", "SubjectRun", "subject_rng", "run_subject"]

#: Longest block of episodes run in one call (progress is reported between blocks).
BLOCK = 100
#: The lesionable areas, in the order of the dataset's ``area`` coordinate.
AREAS = ("hippocampus", "ventral_striatum", "dorsal_striatum")


@dataclass
class SubjectRun:
    """Everything one subject produced, indexed by episode of the whole run.

    Attributes
    ----------
    group, subject_in_group : int
        The subject's position in the cohort.
    episodes : dict of str to ndarray
        Per episode: the :data:`~hcvstr.rat.SUMMARY_FIELDS`, plus ``goal``, ``choice`` (``""``
        when no named place was entered), ``start`` (str) and ``context`` (int).
    events : dict of str to ndarray
        Choice-point decisions, one row each (``episode`` counts across phases).
    traces : dict of int to dict
        Per-step traces of the recorded episodes, by episode index.
    silenced : dict of str to ndarray
        Per lesionable area (:data:`AREAS`), a bool per episode: whether it was silenced then.
    world : GridWorld, optional
        The subject's world (its cells' coordinates place the traces), as the run left it.
    """

    group: int
    subject_in_group: int
    episodes: dict[str, np.ndarray]
    events: dict[str, np.ndarray]
    traces: dict[int, dict[str, np.ndarray]] = field(default_factory=dict)
    silenced: dict[str, np.ndarray] = field(default_factory=dict)
    world: GridWorld | None = None


def subject_rng(root_seed: int, group: int, subject_in_group: int) -> np.random.Generator:
    """The subject's generator: ``SeedSequence(root_seed, spawn_key=(group, subject))``.

    ``group`` is the group's spawn-key head (:meth:`~hcvstr.protocol.Group.spawn_head`): its
    position, or the hash of its ``seed_key``.
    """
    return np.random.default_rng(np.random.SeedSequence(root_seed,
                                                        spawn_key=(group, subject_in_group)))


@dataclass
class _Trials:
    """The task side of a run: what each trial asks, and what the rat did."""

    goals: list[str] = field(default_factory=list)
    starts: list[str] = field(default_factory=list)
    contexts: list[int] = field(default_factory=list)
    histories: list = field(default_factory=list)
    offsets: list[int] = field(default_factory=list)
    silenced: list[tuple[str, ...]] = field(default_factory=list)


def run_subject(protocol: Protocol, group: int, subject_in_group: int, *,
                progress: Callable[[int], object] | None = None) -> SubjectRun:
    """Run one subject through every phase of the protocol.

    Parameters
    ----------
    protocol : Protocol
        The validated experiment.
    group, subject_in_group : int
        Which subject (its generator derives from these and ``protocol.seed``).
    progress : callable, optional
        Called with the number of episodes just completed, after each block.

    Returns
    -------
    SubjectRun
    """
    spec = protocol.groups[group]
    rng = subject_rng(protocol.seed, spec.spawn_head(group), subject_in_group)
    world = protocol.world()
    lesion_phase = spec.lesion_phase(protocol.phases)
    rat = Rat(world, spec.algorithm, spec.params, spec.lesion, rng=rng,
              lesion_active=lesion_phase == 0, warn_unread=False)   # checked by the protocol
    p = spec.params
    n_total = protocol.n_episodes
    epsilons = [epsilon_at(k, n_total, p.epsilon_start, p.epsilon_final) for k in range(n_total)]
    trials = _Trials()
    mazes: dict[int, Maze] = {}               # one maze per distinct phase layout
    for i, (phase, first) in enumerate(zip(protocol.phases, protocol.phase_offsets,
                                           strict=True)):
        if i == lesion_phase:
            rat.activate_lesion()
        key = id(phase.layout)
        if key not in mazes:
            mazes[key] = protocol.phase_maze(world, i)
        maze, rewards = mazes[key], protocol.group_rewards(group, i)
        trials.silenced += [rat.silenced_areas] * phase.episodes
        cued = _draw(rng, phase.goals, phase.episodes) if phase.cued else None
        starts = _draw(rng, phase.starts, phase.episodes)
        goal_index, streak, k = 0, 0, 0
        while k < phase.episodes:
            n = _block_length(phase, k, streak)
            if phase.cued:
                goals = cued[k:k + n]
                contexts = [1 + protocol.cues.index(g) for g in goals]
            else:
                goals = [_serial_goal(phase, k + i, goal_index) for i in range(n)]
                contexts = [0] * n
            block_starts = starts[k:k + n]
            terminals = [_terminals(phase, world.place_names, g, s)
                         for g, s in zip(goals, block_starts, strict=True)]
            at = first + k
            record = [e - at for e in protocol.record if at <= e < at + n]
            hist = rat.run(goals, epsilons=epsilons[at:at + n], starts=block_starts,
                           contexts=contexts, terminals=terminals, record=record, maze=maze,
                           rewards=rewards)
            trials.goals += goals
            trials.starts += block_starts
            trials.contexts += contexts
            trials.histories.append(hist)
            trials.offsets.append(at)
            if phase.switch is not None and phase.switch.rule == "after_consecutive_correct":
                for choice, goal in zip(hist.choices, goals, strict=True):
                    streak = streak + 1 if choice == goal else 0
                    if streak == phase.switch.n:
                        goal_index, streak = goal_index + 1, 0
            k += n
            if progress is not None:
                progress(n)
    return _collect(trials, group, subject_in_group, world)


def _draw(rng: np.random.Generator, options: tuple[str, ...], n: int) -> list[str]:
    """``n`` draws, uniform over ``options`` (no draw when there is only one option)."""
    if len(options) == 1:
        return [options[0]] * n
    return [options[i] for i in rng.integers(len(options), size=n)]


def _block_length(phase: Phase, k: int, streak: int) -> int:
    """Episodes to run next from phase episode ``k``: up to the next possible switch."""
    n = min(BLOCK, phase.episodes - k)
    if phase.switch is not None and phase.switch.rule == "after_consecutive_correct":
        n = min(n, phase.switch.n - streak)
    return n


def _serial_goal(phase: Phase, k: int, goal_index: int) -> str:
    """The goal of phase episode ``k``: fixed, every-n blocks, or after the criterion."""
    if phase.switch is not None and phase.switch.rule == "every":
        goal_index = k // phase.switch.n
    return phase.goals[goal_index % len(phase.goals)]


def _terminals(phase: Phase, places: tuple[str, ...], goal: str, start: str) -> tuple[str, ...]:
    """Places other than the goal that end the trial: every other named place at-choice."""
    if phase.trial_ends != "at-choice":
        return ()
    return tuple(p for p in places if p not in (goal, start))


def _collect(trials: _Trials, group: int, subject_in_group: int,
             world: GridWorld) -> SubjectRun:
    """Join the blocks' histories into whole-run columns."""
    hs = trials.histories
    episodes = {k: np.concatenate([h.episodes[k] for h in hs]) for k in SUMMARY_FIELDS}
    episodes["goal"] = np.array(trials.goals, dtype=str)
    episodes["choice"] = np.array([c or "" for h in hs for c in h.choices], dtype=str)
    episodes["start"] = np.array(trials.starts, dtype=str)
    episodes["context"] = np.array(trials.contexts, dtype=np.int64)
    events = {k: np.concatenate([h.events[k] for h in hs]) for k in hs[0].events}
    events["episode"] = np.concatenate([h.events["episode"] + at
                                        for h, at in zip(hs, trials.offsets, strict=True)])
    traces = {at + e: tr for h, at in zip(hs, trials.offsets, strict=True)
              for e, tr in h.traces.items()}
    silenced = {area: np.array([area in s for s in trials.silenced], dtype=bool)
                for area in AREAS}
    return SubjectRun(group, subject_in_group, episodes, events, traces, silenced, world)
