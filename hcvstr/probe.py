"""How long a protocol would run: a short probe run, scaled to the whole design.

``hcvstr validate`` prints the estimate for a protocol with ``[[grids]]`` (or with ``--probe``);
``hcvstr run`` refuses, without ``--yes``, a grid design that the estimate puts above
:data:`REFUSE_ABOVE` seconds. The probe runs one rat of a few groups (the first, the last and
one between: the ends of a dose-response axis) through the protocol shortened to
:data:`PROBE_EPISODES` episodes (every phase at least one), after compiling the model if its
cache is cold (the compilation is not timed); while a round takes less than
:data:`PROBE_SECONDS` and is shorter than the protocol, the next runs four times as many
episodes (so a probe takes a few seconds at most, and a fast one is not timer noise). The
estimate is the last round's mean time per episode × the design's episodes (groups × rats ×
episodes): an estimate only — a short probe's episodes are early ones, which are the longest
while the rats explore, and its ε schedule is the short run's, so a trained rat's episodes are
usually faster than the probe's.
"""

from __future__ import annotations

# basic
import time
from dataclasses import dataclass, replace

# hcvstr
from .protocol import Protocol

__all__ = ["PROBE_EPISODES", "PROBE_SECONDS", "PROBE_GROUPS", "REFUSE_ABOVE", "Probe", "probe",
           "duration"]

#: Episodes of each probe rat (the protocol shortened to about this many, every phase ≥ 1).
PROBE_EPISODES = 6
#: A probe round shorter than this (seconds) is followed by one of four times the episodes.
PROBE_SECONDS = 0.5
#: At most this many groups are probed (first, last, and evenly between).
PROBE_GROUPS = 3
#: ``hcvstr run`` refuses a grid design estimated above this many seconds without ``--yes``.
REFUSE_ABOVE = 86400.0


@dataclass(frozen=True)
class Probe:
    """What a probe ran and how long it took.

    Attributes
    ----------
    groups : tuple of str
        The probed groups (one rat each).
    episodes : int
        Episodes run in all (every probed rat's).
    seconds : float
        Wall time of those episodes (the compilation excluded).
    """

    groups: tuple[str, ...]
    episodes: int
    seconds: float

    def estimate(self, protocol: Protocol, jobs: int = 1) -> float:
        """Seconds the whole design would take at the probe's speed, on ``jobs`` processes."""
        per_episode = self.seconds / max(1, self.episodes)
        parallel = max(1, min(jobs, protocol.n_subjects))
        return per_episode * protocol.n_episodes * protocol.n_subjects / parallel


def _probed(n: int, k: int) -> list[int]:
    """``k`` indices among ``n`` groups: first, last, evenly between (all when ``n <= k``)."""
    if n <= k:
        return list(range(n))
    return sorted({round(i * (n - 1) / (k - 1)) for i in range(k)})


def probe(protocol: Protocol, *, episodes: int = PROBE_EPISODES,
          groups: int = PROBE_GROUPS, min_seconds: float = PROBE_SECONDS) -> Probe:
    """Run the probe (nothing is written; each rat's generator is its own, as in a run)."""
    from .cohort import warm_up
    from .task import run_subject

    picked = tuple(protocol.groups[i] for i in _probed(len(protocol.groups), groups))
    warm_up(replace(protocol, groups=picked))    # compiles (a cold cache): not timed
    while True:
        scale = min(1.0, episodes / protocol.n_episodes)
        short = replace(protocol.shortened(subjects=1, episodes_scale=scale), record=(),
                        groups=picked)
        start = time.perf_counter()
        for g in range(len(short.groups)):
            run_subject(short, g, 0)
        seconds = time.perf_counter() - start
        if seconds >= min_seconds or scale == 1.0:
            return Probe(tuple(g.name for g in picked), short.n_episodes * len(picked), seconds)
        episodes *= 4


def duration(seconds: float) -> str:
    """``"0.042 s"``, ``"4.2 s"``, ``"42 s"``, ``"3.5 min"``, ``"2.1 h"``, ``"3.4 days"``."""
    if seconds < 10:
        return f"{seconds:.2g} s"
    if seconds < 90:
        return f"{seconds:.0f} s"
    if seconds < 5400:
        return f"{seconds / 60:.1f} min"
    if seconds < 86400 * 1.5:
        return f"{seconds / 3600:.1f} h"
    return f"{seconds / 86400:.1f} days"
