"""Anomalies a reader must be told about before trusting a run's numbers.

:func:`find_anomalies` reads a dataset (``docs/datasets.md``) and returns :class:`Anomaly`
records, in words, that ``report.md`` (its "Warnings" section) and ``hcvstr info`` print. The
rules are deliberately simple and each is applied per group and phase on the **late window**,
the last :data:`LATE_FRACTION` of the phase's trials (at least one):

``never_reached``
    Rats that did not reach the goal once in the late window (e.g. 4 of 10 in
    ``tmaze_reversal``'s second phase).
``at_chance``
    A group whose late accuracy (mean over rats of each rat's share of correct trials) is at or
    below chance, 1 / (number of places the rats entered first in that phase), in phases with
    at least two such places (choice tasks).
``never_learned``
    A group that is at chance (choice tasks) or reaches the goal in under half of the late trials
    (navigation) in the late window of every phase: every comparison with it, as a baseline or
    otherwise, is won by default.
``split``
    Rats of one group splitting into learners and non-learners (a bimodal late measure), by a
    share-of-rats rule: at least :data:`SPLIT_SHARE` of the rats (and at least two) are learners
    (late measure ≥ :data:`LEARNER`) and as many are non-learners (late measure ≤ chance, or
    ≤ :data:`NON_LEARNER` without choices). The late measure is accuracy in choice tasks and the
    share of trials that reached the goal otherwise.

Only numpy and xarray are used, so that ``hcvstr info`` stays quick.

Examples
--------
>>> for a in find_anomalies(ds):  # doctest: +SKIP
...     print(a.message)
goal-B: 4 of 10 rats of vte-dyna-q never reached the goal in the last 20 trials of the phase
"""

from __future__ import annotations

# basic
from dataclasses import dataclass

# framework
import numpy as np
import xarray as xr

__all__ = ["Anomaly", "LATE_FRACTION", "LEARNER", "NON_LEARNER", "SPLIT_SHARE",
           "find_anomalies"]

#: Share of a phase's trials, at its end, that form its late window.
LATE_FRACTION = 0.2
#: A rat whose late measure is at least this is a learner.
LEARNER = 0.8
#: Without choices, a rat whose late share of trials reaching the goal is at most this is a
#: non-learner (with choices: at most chance).
NON_LEARNER = 0.2
#: Share of a group's rats (and at least two) that must be learners, and non-learners, for a split.
SPLIT_SHARE = 0.2


@dataclass(frozen=True)
class Anomaly:
    """One warning: what kind, where, and a sentence for the reader.

    Attributes
    ----------
    kind : str
        ``"never_reached"``, ``"at_chance"``, ``"never_learned"`` or ``"split"``.
    group : str
        The group it concerns.
    phase : str
        The phase (``""`` for ``never_learned``, which concerns every phase).
    message : str
        One sentence, ready to print.
    subjects : tuple of int
        The rats concerned (subject indices), where the rule picks rats.
    """

    kind: str
    group: str
    phase: str
    message: str
    subjects: tuple[int, ...] = ()


def _plain(values) -> np.ndarray:
    return np.array([v.decode() if isinstance(v, bytes) else str(v) for v in values])


def find_anomalies(ds: xr.Dataset) -> list[Anomaly]:
    """The anomalies of a run, rules in the module docstring.

    Rats that never reach the goal, chance accuracy, a group that never learned, rats split
    into learners and non-learners.

    Parameters
    ----------
    ds : xarray.Dataset
        A dataset written by ``hcvstr run`` (only ``group``, ``phase``, ``reached_goal``,
        ``correct`` and ``choice`` are read).

    Returns
    -------
    list of Anomaly
        In group order, then phase order, then kind; empty for a run without anomalies.
    """
    groups = _plain(ds["group"].values)
    phases = _plain(ds["phase"].values)
    reached = np.asarray(ds["reached_goal"].values, dtype=bool)
    correct = np.asarray(ds["correct"].values, dtype=bool)
    choice = _plain(np.asarray(ds["choice"].values).ravel()).reshape(reached.shape)
    subjects = np.asarray(ds["subject"].values)
    out: list[Anomaly] = []
    for g in dict.fromkeys(groups):
        rows = np.flatnonzero(groups == g)
        n = len(rows)
        not_learned = []
        for ph in dict.fromkeys(phases):
            cols = np.flatnonzero(phases == ph)
            late = cols[len(cols) - max(1, round(len(cols) * LATE_FRACTION)):]
            window = f"the last {len(late)} trial{'s' if len(late) != 1 else ''} of the phase"
            options = {c for c in choice[np.ix_(rows, cols)].ravel() if c}
            hit = reached[np.ix_(rows, late)].mean(axis=1)
            never = rows[hit == 0]
            if len(never):
                out.append(Anomaly("never_reached", g, ph,
                                   f"{ph}: {len(never)} of {n} rats of {g} never reached the "
                                   f"goal in {window}", tuple(int(s) for s in subjects[never])))
            if len(options) >= 2:
                chance = 1 / len(options)
                measure = correct[np.ix_(rows, late)].mean(axis=1)
                acc = float(measure.mean())
                at_chance = acc <= chance + 1e-12
                if at_chance:
                    out.append(Anomaly("at_chance", g, ph,
                                       f"{ph}: {g}'s accuracy in {window} is {acc:.0%}, at or "
                                       f"below chance ({len(options)} choices: "
                                       f"{chance:.0%})"))
                low = measure <= chance + 1e-12
                not_learned.append("at or below chance" if at_chance else "")
            else:
                measure = hit
                low = measure <= NON_LEARNER
                not_learned.append("reaching the goal in under half of the trials"
                                   if float(hit.mean()) < 0.5 else "")
            learners, non = int((measure >= LEARNER).sum()), int(low.sum())
            need = max(2, int(np.ceil(SPLIT_SHARE * n)))
            if learners >= need and non >= need:
                what, below = (("accuracy", "at or below chance") if len(options) >= 2 else
                               ("share of trials reaching the goal", f"≤ {NON_LEARNER:.0%}"))
                out.append(Anomaly("split", g, ph,
                                   f"{ph}: {g}'s rats split into {learners} learners and {non} "
                                   f"non-learners (late {what} ≥ {LEARNER:.0%} vs {below}); a "
                                   "group mean describes neither",
                                   tuple(int(s) for s in subjects[rows[low]])))
        if not_learned and all(not_learned) and len(set(groups)) > 1:
            why = " or ".join(dict.fromkeys(not_learned))
            out.append(Anomaly("never_learned", g, "",
                               f"{g} never learned ({why} late in every phase): a comparison "
                               "with it is won by default"))
    return out
