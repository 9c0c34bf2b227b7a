"""VTE measures and trial labels, from a run's dataset to one tidy row per trial.

Three families of measures (definitions and sources in ``docs/analysis.md``):

* **internal deliberation** — per trial, from the choice-point events: how many decisions needed
  sweeping beyond the first depth (``event_vte``), and their mean depth and certainty;
* **behavioural VTE**, the measure used on rats — IdPhi, the integrated absolute change of heading
  while the trajectory is inside the choice-point zone; zIdPhi, IdPhi z-scored within each subject
  (or within each session = subject × phase); a trial is a VTE trial when zIdPhi > 0.25
  (Redish lab; Mugan, Hoffman & Redish 2024);
* **trial labels** rat papers use — reward blocks and pre- vs post-discovery within each block
  (Bett et al. 2012), first vs last block, before vs after a goal switch.

:func:`trial_table` puts all of them in one :class:`pandas.DataFrame`, one row per subject ×
episode, which the statistics, the findings and the figures take as input.
"""

from __future__ import annotations

# basic
import math
from collections.abc import Mapping, Sequence
from typing import Any

# framework
import numpy as np
import pandas as pd
import xarray as xr

# hcvstr
from hcvstr import GridWorld
from hcvstr.worlds import DX, DY

from . import vte
from .data import HINT_RECORD, MissingData, has_trajectories, protocol_of, world_of

__all__ = [
    "VTE_THRESHOLD",
    "per_trial",
    "deliberation",
    "heading_changes",
    "idphi",
    "choice_zone",
    "trajectory",
    "behavioural_vte",
    "is_tracked",
    "zscore_within",
    "phase_info",
    "label_blocks",
    "label_switches",
    "trial_table",
    "phase_spans",
    "goal_switch_episodes",
]

#: Default behavioural VTE threshold on zIdPhi (Mugan, Hoffman & Redish 2024, STAR Methods).
VTE_THRESHOLD = 0.25

_SUBJECT_COORDS = ("group", "algorithm", "subject_in_group")


# ----------------------------------------------------------------------------------------------
# Per trial: the subject × episode variables
# ----------------------------------------------------------------------------------------------

def per_trial(ds: xr.Dataset) -> pd.DataFrame:
    """Every subject × episode variable of the dataset as one row per trial.

    Parameters
    ----------
    ds : xarray.Dataset
        A dataset following ``docs/datasets.md``.

    Returns
    -------
    pandas.DataFrame
        Columns ``subject``, ``episode``, the subject coordinates (``group``, ``algorithm``,
        ``subject_in_group``), ``phase``, ``phase_index`` (0, 1, … in order of first appearance)
        and every variable or coordinate with dims ``(subject, episode)`` (``goal``, ``steps``,
        ``path_length``, ``correct``, ``vte_count``, …). Sorted by subject, then episode.
    """
    n_s, n_e = ds.sizes["subject"], ds.sizes["episode"]
    cols: dict[str, np.ndarray] = {
        "subject": np.repeat(ds["subject"].values.astype(int), n_e),
        "episode": np.tile(ds["episode"].values.astype(int), n_s),
    }
    for name in _SUBJECT_COORDS:
        if name in ds.variables:
            cols[name] = np.repeat(_plain(ds[name].values), n_e)
    phases = _plain(ds["phase"].values)
    cols["phase"] = np.tile(phases, n_s)
    order = {p: i for i, p in enumerate(dict.fromkeys(phases))}
    cols["phase_index"] = np.tile(np.array([order[p] for p in phases], dtype=int), n_s)
    for name, var in ds.variables.items():
        if set(var.dims) == {"subject", "episode"}:
            cols[name] = _plain(var.transpose("subject", "episode").values.reshape(-1))
    df = pd.DataFrame(cols)
    for name in ("reached_goal", "correct", "trial_present"):
        if name in df:
            df[name] = df[name].astype(bool)
    if "trial_present" in df:      # tracked rats with fewer trials than the longest session
        df = df[df.pop("trial_present")].reset_index(drop=True)
    return df


def _plain(values: np.ndarray) -> np.ndarray:
    """Byte strings and object arrays of str as plain str arrays; numbers unchanged."""
    if values.dtype.kind in "SUO":
        return np.array([v.decode() if isinstance(v, bytes) else str(v) for v in values.ravel()],
                        dtype=object).reshape(values.shape)
    return values


# ----------------------------------------------------------------------------------------------
# Internal deliberation from the choice-point events
# ----------------------------------------------------------------------------------------------

def deliberation(ds: xr.Dataset) -> pd.DataFrame:
    """Internal deliberation per trial, from the choice-point events.

    A decision *needed sweeping beyond the first depth* when its certainty after depth 1 was
    below ``sweep_cert_thr`` — the dataset's ``event_vte``.

    Parameters
    ----------
    ds : xarray.Dataset
        A dataset following ``docs/datasets.md``.

    Returns
    -------
    pandas.DataFrame
        One row per subject × episode with ``n_decisions`` (choice-point decisions),
        ``n_deliberations`` (those with ``event_vte``), and over the deliberations their mean
        ``deliberation_depth``, ``deliberation_certainty_first`` (after depth 1) and
        ``deliberation_certainty`` (when the sweep stopped); NaN means where there was none.
    """
    index = pd.MultiIndex.from_product([ds["subject"].values.astype(int),
                                        ds["episode"].values.astype(int)],
                                       names=["subject", "episode"])
    ev = pd.DataFrame({
        "subject": ds["event_subject"].values.astype(int),
        "episode": ds["event_episode"].values.astype(int),
        "vte": ds["event_vte"].values.astype(bool),
        "depth": _event(ds, "event_depth"),
        "certainty_first": _event(ds, "event_certainty_first"),
        "certainty": _event(ds, "event_certainty"),
    })
    keys = ["subject", "episode"]
    out = pd.DataFrame(index=index)
    out["n_decisions"] = ev.groupby(keys).size().reindex(index, fill_value=0)
    delib = ev[ev["vte"]].groupby(keys)
    out["n_deliberations"] = delib.size().reindex(index, fill_value=0)
    out["deliberation_depth"] = delib["depth"].mean().reindex(index)
    out["deliberation_certainty_first"] = delib["certainty_first"].mean().reindex(index)
    out["deliberation_certainty"] = delib["certainty"].mean().reindex(index)
    return out.reset_index()


def _event(ds: xr.Dataset, name: str) -> np.ndarray:
    if name in ds:
        return ds[name].values.astype(float)
    return np.full(ds.sizes.get("event", 0), np.nan)


# ----------------------------------------------------------------------------------------------
# Behavioural VTE: IdPhi and zIdPhi
# ----------------------------------------------------------------------------------------------

def heading_changes(x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Where the heading of motion changes along a path, and by how much.

    The heading of a move is ``atan2(dy, dx)`` of the displacement between consecutive positions;
    moves of zero length (a collision: the rat stays) have no heading and are skipped, so the
    heading carries over them. A change between two consecutive moves is placed at the position
    where the second move starts — the cell where the rat turned.

    Parameters
    ----------
    x, y : ndarray of float, shape (n,)
        Positions in order (finite).

    Returns
    -------
    at : ndarray of int, shape (m,)
        Index into ``x``, ``y`` of the position of each change.
    dphi : ndarray of float, shape (m,)
        Absolute heading change in radians, in [0, π].

    Examples
    --------
    >>> at, d = heading_changes(np.array([0., 0, 0, 0]), np.array([2., 1, 0, 1]))
    >>> at.tolist(), (d / np.pi).round(3).tolist()
    ([1, 2], [0.0, 1.0])
    """
    dx, dy = np.diff(x), np.diff(y)
    moving = (dx != 0) | (dy != 0)
    starts = np.nonzero(moving)[0]
    phi = np.arctan2(dy[moving], dx[moving])
    d = (np.diff(phi) + np.pi) % (2 * np.pi) - np.pi
    return starts[1:], np.abs(d)


def idphi(x: np.ndarray, y: np.ndarray, zone: np.ndarray) -> float:
    """The grid count of heading changes in the choice-point zone (IdPhi before 0.3.0).

    Not what :func:`trial_table` reports: ``idphi`` there is :mod:`hcvstr.analysis.vte`'s, the
    one definition for tracked and model rats (:func:`behavioural_vte`). This is the discrete
    sum of ``|dphi|`` over grid positions: one sample per step, headings from successive cells.

    Parameters
    ----------
    x, y : ndarray of float, shape (n,)
        Positions (column, row) in order.
    zone : ndarray of bool, shape (height, width)
        The choice-point zone (:func:`choice_zone`).

    Returns
    -------
    float
        IdPhi in radians; NaN when the path never enters the zone (no choice-point pass).

    Examples
    --------
    Up the stem, into the zone, back out, in again and on: two reversals of π each.

    >>> zone = np.zeros((5, 3), bool); zone[1:4, 1] = True
    >>> x, y = np.ones(8), np.array([4., 3, 2, 1, 2, 3, 2, 1])
    >>> idphi(x, y, zone) / np.pi
    2.0
    """
    xi, yi = np.asarray(x).astype(int), np.asarray(y).astype(int)
    inside = zone[yi, xi]
    if not inside.any():
        return float("nan")
    at, d = heading_changes(np.asarray(x, float), np.asarray(y, float))
    return float(d[inside[at]].sum())


def choice_zone(world: GridWorld, radius: int = 1) -> np.ndarray:
    """The choice-point zone: free cells within ``radius`` (Chebyshev) of a choice cell.

    Choice cells are the layout's ``C`` cells, or, when it marks none, every free cell with more
    than two open neighbours (:attr:`hcvstr.GridWorld.choice_cells`). ``radius=0`` gives exactly
    the choice cells; the default 1 adds their neighbours, so that a turn back made just after
    leaving the junction counts, as a rat's head sweep at a junction would.

    Returns
    -------
    ndarray of bool, shape (height, width)
    """
    free = world.layout.free
    zone = np.zeros_like(free, dtype=bool)
    cells = np.nonzero(world.choice_cells)[0]
    h, w = free.shape
    for c in cells:
        x, y = int(world.cell_x[c]), int(world.cell_y[c])
        rows = slice(max(0, y - radius), min(h, y + radius + 1))
        cols = slice(max(0, x - radius), min(w, x + radius + 1))
        zone[rows, cols] = True
    return zone & free


def trajectory(ds: xr.Dataset, subject: int, recorded: int,
               world: GridWorld | None = None) -> tuple[np.ndarray, np.ndarray]:
    """The positions of one recorded episode, ending in the cell the last step led to.

    ``traj_x``/``traj_y`` hold the cell *before* each step; the cell after the last step is
    recovered from the last action when ``world`` is given (the move is taken if that cell is
    free; moving obstacles are not known here).

    Parameters
    ----------
    ds : xarray.Dataset
        A dataset with recorded trajectories.
    subject : int
        Subject index (position along ``subject``).
    recorded : int
        Position along ``recorded`` (not the episode number).
    world : GridWorld, optional
        The maze, to add the final cell.

    Returns
    -------
    x, y : ndarray of float
    """
    x = ds["traj_x"].values[subject, recorded]
    y = ds["traj_y"].values[subject, recorded]
    ok = np.isfinite(x) & np.isfinite(y)
    x, y = x[ok], y[ok]
    if world is not None and x.size and "traj_action" in ds:
        a = int(ds["traj_action"].values[subject, recorded][ok][-1])
        if 0 <= a < 8:
            nx, ny = int(x[-1]) + int(DX[a]), int(y[-1]) + int(DY[a])
            free = world.layout.free
            if 0 <= ny < free.shape[0] and 0 <= nx < free.shape[1] and free[ny, nx]:
                x, y = np.append(x, nx), np.append(y, ny)
    return x, y


def zscore_within(values: pd.Series, by: Sequence[pd.Series] | pd.Series) -> pd.Series:
    """Z-score within each level of ``by`` (sample SD, ddof=1, as MATLAB's ``zscore``).

    NaN values are left out and stay NaN; a level whose values are all equal gets 0.
    """
    g = values.groupby(by)
    mean = g.transform("mean")
    sd = g.transform(lambda v: v.std(ddof=1) if v.notna().sum() > 1 else np.nan)
    z = (values - mean) / sd
    return z.where(~((sd == 0) | sd.isna()) | values.isna(), 0.0)


def is_tracked(ds: xr.Dataset) -> bool:
    """Whether the dataset holds tracked rats (``source = "tracking"``), not simulated ones."""
    return str(ds.attrs.get("source", "")).strip().lower() == "tracking"


def behavioural_vte(ds: xr.Dataset, *, zone_radius: int = 1, within: str | None = None,
                    threshold: float | None = None,
                    params: vte.IdPhiParams | None = None) -> pd.DataFrame:
    """IdPhi, zIdPhi and the VTE call for every trial with a path, tracked or simulated.

    One definition for both sources (:mod:`hcvstr.analysis.vte`): the adaptive-window velocity,
    the heading, |dΦ/dt| summed over the first choice-point pass with a speed gate. A tracked
    dataset (``source = "tracking"``) gives every trial's samples in cm and its zones as
    imported; a simulated one gives its recorded grid paths, which :func:`vte.grid_samples` turns
    into paths in cm at the nominal step time, cell size and frame rate, with the zone of
    :func:`choice_zone` and the named places as the arms.

    Parameters
    ----------
    ds : xarray.Dataset
        A tracked dataset, or a simulated one with recorded trajectories and its protocol.
    zone_radius : int, default=1
        Simulated data: radius of the choice-point zone around each choice cell.
    within : {"subject", "session"}, optional
        Z-score IdPhi within each subject, or within each session (tracked: the subject's
        recording session; simulated: subject × phase). Default: the dataset's
        ``idphi_z_within`` attribute (tracked data: the session file's), else ``"subject"``.
    threshold : float, optional
        A trial is a behavioural VTE trial when zIdPhi > threshold (default: the dataset's
        ``idphi_threshold``, else 0.25).
    params : IdPhiParams, optional
        Every other choice (default: those stored in the dataset, else the defaults).

    Returns
    -------
    pandas.DataFrame
        One row per subject × trial with a path: ``subject``, ``episode``, ``idphi`` (rad; NaN
        when the zone was not entered), ``zidphi``, ``vte_behav`` (bool).

    Raises
    ------
    MissingData
        Simulated data without recorded trajectories, or without the protocol's layout.
    """
    p = params or vte.params_of(ds.attrs)
    p = vte.params_of({}, **{**_asdict(p), "z_within": within or p.z_within,
                             "threshold": p.threshold if threshold is None else threshold})
    if p.z_within not in ("subject", "session"):
        raise ValueError(f"within: expected 'subject' or 'session', got {p.z_within!r} "
                         "(e.g. behavioural_vte(ds, within='session'))")
    if is_tracked(ds):
        out = _tracked_idphi(ds, p)
        if p.z_within == "session":
            sess = ds["session"].transpose("subject", "episode").values
            by = [out["subject"], pd.Series(sess[out["subject"].to_numpy(),
                                                 out["episode"].to_numpy()], index=out.index)]
        else:
            by = out["subject"]
    else:
        out = _model_idphi(ds, zone_radius, p)
        if p.z_within == "session":
            phases = _plain(ds["phase"].values)
            by = [out["subject"], pd.Series(phases[out["episode"].to_numpy()], index=out.index)]
        else:
            by = out["subject"]
    out["zidphi"] = zscore_within(out["idphi"], by)
    out["vte_behav"] = out["zidphi"] > p.threshold
    return out


def _asdict(p: vte.IdPhiParams) -> dict[str, Any]:
    from dataclasses import asdict

    return asdict(p)


def _model_idphi(ds: xr.Dataset, zone_radius: int, p: vte.IdPhiParams) -> pd.DataFrame:
    if not has_trajectories(ds):
        raise MissingData(f"no trajectories recorded, so no IdPhi: {HINT_RECORD}")
    world = world_of(ds)
    zone = choice_zone(world, zone_radius)
    place = np.zeros_like(zone)
    for cx, cy in world.layout.places.values():
        place[int(cy), int(cx)] = True
    rec = ds["recorded"].values.astype(int)
    rows = []
    for s in range(ds.sizes["subject"]):
        for r, episode in enumerate(rec):
            x, y = trajectory(ds, s, r, world)
            value = float("nan")
            if x.size >= 2:
                t, px, py, cell = vte.grid_samples(np.stack([x, y], axis=1), p)
                cx = np.clip(cell[:, 0], 0, zone.shape[1] - 1)
                cy = np.clip(cell[:, 1], 0, zone.shape[0] - 1)
                value = vte.idphi_of_pass(t, px, py, zone[cy, cx], place[cy, cx], p)[0]
            rows.append((int(ds["subject"].values[s]), int(episode), value))
    return pd.DataFrame(rows, columns=["subject", "episode", "idphi"])


def _tracked_idphi(ds: xr.Dataset, p: vte.IdPhiParams) -> pd.DataFrame:
    subj = ds["track_subject"].values
    sess = ds["track_session"].values
    t_all, x_all, y_all = (ds[k].values for k in ("track_t", "track_x", "track_y"))
    zone_all, arm_all = ds["track_in_zone"].values.astype(bool), ds["track_arm"].values
    start = ds["trial_start"].transpose("subject", "episode").values
    stop = ds["trial_stop"].transpose("subject", "episode").values
    session = ds["session"].transpose("subject", "episode").values
    present = ds["trial_present"].transpose("subject", "episode").values.astype(bool)
    subjects = ds["subject"].values.astype(int)
    key = subj.astype(np.int64) * 1_000_000 + sess.astype(np.int64)
    change = np.flatnonzero(np.diff(key)) + 1
    bounds = np.concatenate([[0], change, [key.size]])
    rows: list[tuple[int, int, float]] = []
    for a, b in zip(bounds[:-1], bounds[1:], strict=True):
        s, k = int(subj[a]), int(sess[a])
        episodes = np.flatnonzero(present[s] & (session[s] == k))
        if episodes.size == 0:
            continue
        values = vte.idphi_trials(t_all[a:b], x_all[a:b], y_all[a:b], zone_all[a:b],
                                  arm_all[a:b] >= 0, start[s, episodes], stop[s, episodes], p)[0]
        rows.extend((int(subjects[s]), int(e), float(v))
                    for e, v in zip(episodes, values, strict=True))
    out = pd.DataFrame(rows, columns=["subject", "episode", "idphi"])
    return out.sort_values(["subject", "episode"]).reset_index(drop=True)


# ----------------------------------------------------------------------------------------------
# Trial labels
# ----------------------------------------------------------------------------------------------

def phase_info(ds: xr.Dataset) -> dict[str, dict[str, Any]]:
    """What the protocol says about each phase: ``cued`` (bool) and ``n_choices`` (int or NaN).

    ``n_choices`` is the phase's ``n_choices`` key if given, else the length of its ``choices``
    or ``cued_goals`` list, else the number of named places in the layout (NaN without a
    protocol). A phase is cued when it has ``cued_goals``; without a protocol, a phase whose goal
    changes on more than half of its trials is taken as cued.
    """
    proto = protocol_of(ds)
    tables = {str(p.get("name")): p for p in proto.get("phases", []) if isinstance(p, Mapping)}
    try:
        n_places = float(len(world_of(ds).places))
    except (MissingData, ValueError):
        n_places = float("nan")
    goals = _plain(ds["goal"].transpose("subject", "episode").values)
    phases = _plain(ds["phase"].values)
    info = {}
    for name in dict.fromkeys(phases):
        t = tables.get(name, {})
        if "n_choices" in t:
            n = float(t["n_choices"])
        elif isinstance(t.get("choices"), list):
            n = float(len(t["choices"]))
        elif isinstance(t.get("cued_goals"), list):
            n = float(len(t["cued_goals"]))
        else:
            n = n_places
        if tables:
            cued = "cued_goals" in t
        else:
            g = goals[:, phases == name]
            changes = (g[:, 1:] != g[:, :-1]).mean() if g.shape[1] > 1 else 0.0
            cued = bool(changes > 0.5)
        info[name] = {"cued": cued, "n_choices": n}
    return info


def label_blocks(trials: pd.DataFrame, *, cued_phases: Sequence[str] = ()) -> pd.DataFrame:
    """Reward blocks and pre- vs post-discovery labels.

    A block is a run of consecutive trials of one subject with the same ``goal`` (in a cued phase,
    where the goal is drawn per trial, the whole phase is one block). Discovery is the first
    ``correct`` trial of the block — the first time the rat went straight to the rewarded place.
    Trials before it are ``"pre"``; the discovery trial and the rest are ``"post"`` (a block whose
    reward is found on trial 3 splits 2 / rest). A block without a correct trial is all ``"pre"``.

    Parameters
    ----------
    trials : pandas.DataFrame
        From :func:`per_trial` (needs ``subject``, ``episode``, ``phase``, ``goal``, ``correct``).
    cued_phases : sequence of str
        Phases whose goal is a per-trial cue.

    Returns
    -------
    pandas.DataFrame
        A sorted copy with ``block`` (0, 1, … per subject), ``trial_in_block``, ``block_length``,
        ``n_blocks``, ``discovery`` (bool), ``trial_type`` (``"pre"``/``"post"``) and
        ``block_position`` (``"first"``, ``"middle"``, ``"last"``; a subject with one block has
        only ``"first"``).
    """
    df = trials.sort_values(["subject", "episode"]).reset_index(drop=True)
    key = df["goal"].astype(str).where(~df["phase"].isin(list(cued_phases)),
                                       "cued:" + df["phase"].astype(str))
    subj = df["subject"]
    new = (key != key.shift()) | (subj != subj.shift())
    df["block"] = new.astype(int).groupby(subj).cumsum() - 1
    by_block = df.groupby(["subject", "block"])
    df["trial_in_block"] = by_block.cumcount()
    df["block_length"] = by_block["episode"].transform("size")
    df["n_blocks"] = df.groupby("subject")["block"].transform("max") + 1
    n_correct = by_block["correct"].cumsum()
    df["discovery"] = df["correct"].astype(bool) & (n_correct == 1)
    df["trial_type"] = np.where(n_correct > 0, "post", "pre")
    pos = np.where(df["block"] == 0, "first",
                   np.where(df["block"] == df["n_blocks"] - 1, "last", "middle"))
    df["block_position"] = pos
    return df


def label_switches(trials: pd.DataFrame, *, window: int = 10) -> pd.DataFrame:
    """Before vs after each goal switch (block boundary).

    For each switch, the last ``window`` trials of the block before it are ``"before"`` and the
    first ``window`` trials of the block after it ``"after"``. When a block lies between two
    switches and is shorter than ``2 * window``, its first half (rounded up) is ``"after"`` the
    earlier switch and its second half ``"before"`` the later one, so no trial has two labels.

    Parameters
    ----------
    trials : pandas.DataFrame
        From :func:`label_blocks`.
    window : int, default=10
        Trials on each side of a switch (Mugan et al. 2024 used 10 before and 20 after).

    Returns
    -------
    pandas.DataFrame
        A copy with ``around_switch`` (``"before"``, ``"after"`` or ``""``), ``switch`` (the
        number of the switch the label refers to, 1 for the first; -1 when unlabelled) and
        ``trials_since_switch`` (trial index within the block after a switch; NaN in block 0).
    """
    if window < 1:
        raise ValueError(f"window: expected a positive number of trials, got {window!r} "
                         "(e.g. label_switches(trials, window=10))")
    df = trials.copy()
    b, i, n = df["block"].to_numpy(), df["trial_in_block"].to_numpy(), df["block_length"].to_numpy()
    has_prev, has_next = b > 0, b < df["n_blocks"].to_numpy() - 1
    both = has_prev & has_next
    k_after = np.where(both, np.minimum(window, np.ceil(n / 2)), np.minimum(window, n))
    k_before = np.where(both, np.minimum(window, n // 2), np.minimum(window, n))
    after = has_prev & (i < k_after)
    before = has_next & (i >= n - k_before) & ~after
    df["around_switch"] = np.where(after, "after", np.where(before, "before", ""))
    df["switch"] = np.where(after, b, np.where(before, b + 1, -1))
    df["trials_since_switch"] = np.where(has_prev, i, np.nan)
    return df


def trial_table(ds: xr.Dataset, *, zone_radius: int = 1, z_within: str | None = None,
                vte_threshold: float | None = None, switch_window: int = 10) -> pd.DataFrame:
    """One tidy row per trial: the dataset's variables, the VTE measures and the trial labels.

    Parameters
    ----------
    ds : xarray.Dataset
        A dataset following ``docs/datasets.md``.
    zone_radius : int, default=1
        Choice-point zone radius for IdPhi (:func:`choice_zone`).
    z_within : {"subject", "session"}, optional
        Z-scoring of IdPhi (:func:`behavioural_vte`; default: the dataset's, else "subject").
    vte_threshold : float, optional
        zIdPhi threshold of a behavioural VTE trial (default: the dataset's, else 0.25).
    switch_window : int, default=10
        Trials on each side of a goal switch (:func:`label_switches`).

    Returns
    -------
    pandas.DataFrame
        The columns of :func:`per_trial`, :func:`deliberation`, :func:`label_blocks` and
        :func:`label_switches`, plus ``n_choices`` (per phase, :func:`phase_info`), ``vte`` (the
        internal VTE count of the trial, ``vte_count``; on tracked rats, which have no internal
        count, the behavioural call ``vte_behav`` as 0 / 1), ``vte_trial`` (at least one
        deliberation; tracked: ``vte_behav``) and, for recorded trials (NaN elsewhere),
        ``idphi``, ``zidphi``, ``vte_behav``; the maze-
        learning columns of :mod:`~hcvstr.analysis.routes` when the dataset has their data
        (``r_goal``, ``rewarded``, ``trials_since_reward``; ``alley_entries``,
        ``alleys_entered`` when the layout marks ``C`` cells; on recorded trials of a maze with a
        ``C`` cell, ``routes``, ``route_first``, ``block_met_step``, ``route_after_block``,
        ``blocked``).

    Examples
    --------
    >>> t = trial_table(ds)  # doctest: +SKIP
    >>> t.groupby(["group", "trial_type"])["vte"].mean()  # doctest: +SKIP
    """
    df = per_trial(ds).merge(deliberation(ds), on=["subject", "episode"], how="left")
    info = phase_info(ds)
    cued = [p for p, v in info.items() if v["cued"]]
    df["n_choices"] = df["phase"].map({p: v["n_choices"] for p, v in info.items()}).astype(float)
    df["vte"] = df["vte_count"].astype(float)
    df["vte_trial"] = df["n_deliberations"] > 0
    df = label_switches(label_blocks(df, cued_phases=cued), window=switch_window)
    try:
        beh = behavioural_vte(ds, zone_radius=zone_radius, within=z_within,
                              threshold=vte_threshold)
    except MissingData:
        beh = pd.DataFrame(columns=["subject", "episode", "idphi", "zidphi", "vte_behav"])
    df = df.merge(beh, on=["subject", "episode"], how="left")
    df["idphi"] = df["idphi"].astype(float)
    df["zidphi"] = df["zidphi"].astype(float)
    if is_tracked(ds):
        # A rat has no internal deliberation count: "vte" is the behavioural call (zIdPhi >
        # threshold) as 0 / 1, so every finding that reads "vte" runs unchanged on rats.
        call = df["vte_behav"].fillna(False).astype(bool)
        df["vte"] = np.where(df["zidphi"].notna(), call.astype(float), np.nan)
        df["vte_trial"] = call
        for name in ("n_decisions", "n_deliberations"):
            df[name] = np.nan
        return df
    return _maze_learning(ds, df)


def _maze_learning(ds: xr.Dataset, df: pd.DataFrame) -> pd.DataFrame:
    """Add the :mod:`~hcvstr.analysis.routes` columns the dataset has the data for."""
    from . import routes

    keys = ["subject", "episode"]
    try:
        sched = routes.reward_schedule(ds, df)
        df = df.merge(sched, on=keys, how="left")
    except MissingData:
        pass
    try:
        df = df.merge(routes.alley_entries(ds), on=keys, how="left")
    except MissingData:
        pass
    try:
        r = routes.routes(ds)
    except MissingData:
        return df
    df = df.merge(r, on=keys, how="left")
    for name in ("routes", "route_first", "route_after_block"):
        df[name] = df[name].fillna("").astype(str)
    df["blocked"] = df["blocked"].astype("boolean")
    df["block_met_step"] = df["block_met_step"].astype(float)
    return df


def phase_spans(ds: xr.Dataset) -> list[tuple[str, int, int]]:
    """``(phase, first_episode, last_episode)`` of each phase in episode order."""
    phases = _plain(ds["phase"].values)
    episodes = ds["episode"].values.astype(int)
    out = []
    for name in dict.fromkeys(phases):
        e = episodes[phases == name]
        out.append((name, int(e.min()), int(e.max())))
    return out


def goal_switch_episodes(trials: pd.DataFrame, *, share: float = 0.5) -> list[int]:
    """Episodes that start a new block (goal switch) for at least ``share`` of the subjects.

    ``trials`` comes from :func:`trial_table` (or :func:`label_blocks`).
    """
    df = trials.sort_values(["subject", "episode"])
    changed = (df["block"] != df.groupby("subject")["block"].shift()) & (df["block"] > 0)
    frac = changed.groupby(df["episode"]).mean()
    return [int(e) for e, f in frac.items() if f >= share and not math.isnan(f)]
