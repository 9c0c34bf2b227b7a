"""Small synthetic datasets that follow ``docs/datasets.md`` exactly, with planted effects.

For the tests, the documentation figures and trying the report without running a cohort:

* :func:`build_dataset` assembles a dataset from given per-trial arrays, events and paths, and
  fills in every variable of the contract that is not given;
* :func:`make_dataset` simulates a small cohort on the shape of one shipped protocol (T-maze,
  three-arm serial reversal, cued discrimination, obstacle mazes) whose group effects are set by
  an ``effects`` mapping, so a test can plant an effect, or plant its opposite.

Nothing here runs the model: the values are drawn from simple curves plus noise.

Examples
--------
>>> ds = make_dataset("bett2012_spatial_reversal", n_subjects=4, seed=1)
>>> sorted(set(ds["group"].values.tolist()))
['lesion', 'sham']

From the shell, ``python -m hcvstr.analysis.synthetic bett2012_spatial_reversal out.nc`` writes one.
"""

from __future__ import annotations

# basic
import argparse
from collections import deque
from collections.abc import Mapping, Sequence
from datetime import datetime, timezone

# framework
import numpy as np
import xarray as xr

# hcvstr
from hcvstr import GridWorld
from hcvstr.worlds import DX, DY

from .data import index_within, tomllib

__all__ = ["TEMPLATES", "DEFAULT_EFFECTS", "TEMPLATE_EFFECTS", "CONTROLS", "build_dataset",
           "make_dataset", "shortest_cells"]

_TMAZE = """
#########
#A.....B#
####.####
####C####
####.####
####S####
#########
"""
_PLUS = """
#######
###A###
###.###
#B.C.D#
###.###
###S###
#######
"""
_OPEN = """
##############
#S...........#
#....###.....#
#....###.....#
#............#
#..###....##.#
#..###....##.#
#............#
#.....###....#
#.....###...G#
##############
"""


def _protocol(name: str, layout: str, phases: str, groups: str, record: Sequence[int],
              extra_maze: str = "") -> str:
    rec = ", ".join(str(e) for e in record)
    return (f'[protocol]\nname = "{name}"\ndescription = "synthetic data for the analysis tests"\n'
            f'references = ["synthetic"]\n\n[maze]\nlayout = """{layout}"""\nmax_steps = 200\n'
            f'{extra_maze}\n[agent]\nalgorithm = "vte-dyna-q"\nmax_depth = 8\n'
            f'sweep_cert_thr = 0.2\n\n{phases}\n{groups}\n[cohort]\nsubjects = 4\nseed = 1\n\n'
            f'[record]\nepisodes = [{rec}]\n')


def _groups(*specs: tuple[str, str, str]) -> str:
    out = []
    for name, algorithm, lesion in specs:
        s = f'[[groups]]\nname = "{name}"\nagent = {{ algorithm = "{algorithm}" }}\n'
        out.append(s + (f"lesion = {lesion}\n" if lesion else ""))
    return "\n".join(out)


def _phase(name: str, episodes: int, **keys: str) -> str:
    body = "".join(f"{k} = {v}\n" for k, v in keys.items())
    return f'[[phases]]\nname = "{name}"\nepisodes = {episodes}\n{body}'


_SHAM_LESION = _groups(("sham", "vte-dyna-q", ""),
                       ("lesion", "vte-dyna-q", "{ hippocampus = 1.0 }"))

#: Protocol text of each synthetic shape: ``(protocol TOML, trial_ends)``.
TEMPLATES: dict[str, tuple[str, str]] = {
    "tmaze_sweep_vs_nosweep": (_protocol(
        "tmaze_sweep_vs_nosweep", _TMAZE, _phase("goal-A", 40, goal='"A"'),
        _groups(("vte-dyna-q", "vte-dyna-q", ""), ("no-sweep", "no-sweep", "")), [0, 39]),
        "at-goal"),
    "tmaze_reversal": (_protocol(
        "tmaze_reversal", _TMAZE,
        _phase("goal-A", 30, goal='"A"') + _phase("goal-B", 30, goal='"B"'),
        _groups(("vte-dyna-q", "vte-dyna-q", "")), [0, 29, 30, 59]), "at-goal"),
    "bett2012_spatial_reversal": (_protocol(
        "bett2012_spatial_reversal", _PLUS,
        _phase("reversal", 60, goals='["A", "B", "D"]', trial_ends='"at-choice"',
               switch="{ after_consecutive_correct = 4 }"),
        _SHAM_LESION, [0, 1, 2, 59]), "at-choice"),
    "bett2012_visual_discrimination": (_protocol(
        "bett2012_visual_discrimination", _PLUS,
        _phase("two-choice", 40, cued_goals='["A", "B"]', trial_ends='"at-choice"')
        + _phase("three-choice", 30, cued_goals='["A", "B", "D"]', trial_ends='"at-choice"'),
        _SHAM_LESION, [0, 69]), "at-choice"),
    "huang2024_static": (_protocol(
        "huang2024_static", _OPEN, _phase("static", 60, goal='"G"'),
        _groups(("vte-dyna-q", "vte-dyna-q", ""), ("sarsa", "sarsa", ""),
                ("dyna-q", "dyna-q", "")), [59]), "at-goal"),
    "huang2024_dynamic": (_protocol(
        "huang2024_dynamic", _OPEN, _phase("dynamic", 60, goal='"G"'),
        _groups(("vte-dyna-q", "vte-dyna-q", ""), ("sarsa", "sarsa", ""),
                ("dyna-q", "dyna-q", "")), [59],
        extra_maze=("\n[[maze.movers]]\nsize = [3, 1]\ntrack = [[1, 4], [9, 4]]\nspeed = 0.5\n"
                    "\n[[maze.movers]]\nsize = [3, 1]\ntrack = [[2, 7], [10, 7]]\n"
                    "speed = 0.5\n")), "at-goal"),
}

#: Per-group effects of :func:`make_dataset` (missing groups and keys take ``"default"``).
#: ``vte_pre``/``vte_post``: Poisson rate of VTE decisions per trial before / after discovery;
#: ``vte_learn``: extra rate × ``u`` (``u = exp(-trial_in_block / tau)``, 1 at each block start);
#: ``vte_per_choice``: extra rate per choice above two; ``p_pre``/``p_post``: probability correct
#: before / after discovery (``p_post`` drops by ``p_per_choice`` per choice above two);
#: ``path_start``/``path_final``/``path_noise``: path length ``final + (start - final) u`` plus
#: noise; ``depth_start``/``depth_final``, ``cert_start``/``cert_final``: likewise for sweep depth
#: and certainty; ``tau``: trials; ``subject_sd``: SD of a per-rat offset on every measure.
DEFAULT_EFFECTS: dict[str, dict[str, float]] = {
    "default": {"vte_pre": 1.5, "vte_post": 0.4, "vte_learn": 1.0, "vte_per_choice": 0.6,
                "p_pre": 0.4, "p_post": 0.9, "p_per_choice": 0.25, "path_start": 30.0,
                "path_final": 8.0, "path_noise": 1.5, "depth_start": 6.0, "depth_final": 1.5,
                "cert_start": 0.1, "cert_final": 0.6, "tau": 6.0, "subject_sd": 0.15},
    "lesion": {"vte_pre": 0.9, "vte_post": 0.9, "vte_learn": 0.0, "p_pre": 0.35,
               "p_post": 0.6, "depth_start": 0.0, "depth_final": 0.0},
    "no-sweep": {"path_final": 14.0, "path_noise": 5.0, "tau": 15.0, "depth_start": 0.0,
                 "depth_final": 0.0},
    "sarsa": {"path_final": 20.0, "tau": 20.0, "depth_start": 0.0, "depth_final": 0.0},
    "dyna-q": {"path_final": 17.0, "tau": 12.0, "depth_start": 0.0, "depth_final": 0.0},
    # the controls (make_dataset(..., controls=True)): the gated rats without a sweep end where
    # the model does (the effect carried by the gate); the printed model is the model
    "gated-no-sweep": {"depth_start": 0.0, "depth_final": 0.0},
    "gated-dyna-q": {"depth_start": 0.0, "depth_final": 0.0},
}

#: The control groups of each shipped protocol that has them, after the paper's groups.
CONTROLS: dict[str, tuple[str, ...]] = {
    "tmaze_sweep_vs_nosweep": ("gated-no-sweep", "vte-dyna-q-printed"),
    "huang2024_static": ("gated-dyna-q", "gated-no-sweep", "vte-dyna-q-printed"),
    "huang2024_dynamic": ("gated-dyna-q", "gated-no-sweep", "vte-dyna-q-printed"),
}

#: Per-template changes to :data:`DEFAULT_EFFECTS`: in the cue-guided task the groups are alike.
TEMPLATE_EFFECTS: dict[str, dict[str, dict[str, float]]] = {
    "bett2012_visual_discrimination": {"lesion": dict(DEFAULT_EFFECTS["default"])},
}

_UNITS = {
    "steps": ("real steps taken", "1"), "path_length": ("Euclidean path length", "1"),
    "reached_goal": ("ended in the rewarded place", "1"),
    "total_reward": ("undiscounted return", "1"),
    "collisions": ("collisions with walls or obstacles", "1"),
    "sweep_depth_mean": ("mean forward-sweep depth", "1"),
    "certainty_mean": ("mean decision certainty", "1"),
    "deliberation_fraction": ("fraction of decisions with low certainty after depth 1", "1"),
    "vte_count": ("choice-point events with event_vte", "1"),
    "choice": ("first named place entered", ""), "correct": ("choice == goal", "1"),
    "context": ("cue context", "1"), "start": ("start place", ""),
    "event_subject": ("subject index", "1"), "event_episode": ("episode index", "1"),
    "event_step": ("step within the episode", "1"), "event_x": ("cell column", "1"),
    "event_y": ("cell row", "1"), "event_depth": ("sweep depth reached", "1"),
    "event_certainty_first": ("certainty after depth 1", "1"),
    "event_certainty": ("certainty when the sweep stopped", "1"),
    "event_vte": ("decision called for deliberation", "1"),
    "event_action": ("action taken", "1"),
    "traj_x": ("cell column before each step", "1"),
    "traj_y": ("cell row before each step", "1"), "traj_action": ("action", "1"),
    "traj_reward": ("reward", "1"), "traj_depth": ("sweep depth", "1"),
    "traj_certainty": ("final certainty", "1"),
    "sweep_x": ("cell column each sweep branch reached", "1"),
    "sweep_y": ("cell row each sweep branch reached", "1"),
}


# ----------------------------------------------------------------------------------------------
# Assembling a dataset
# ----------------------------------------------------------------------------------------------

def _action_of(dx: int, dy: int) -> int:
    for a in range(8):
        if DX[a] == np.sign(dx) and DY[a] == np.sign(dy):
            return a
    return 0  # no move: the synthetic paths never stand still


def _path_length(cells: Sequence[tuple[int, int]]) -> float:
    c = np.asarray(cells, float)
    return float(np.hypot(*np.diff(c, axis=0).T).sum()) if len(c) > 1 else 0.0


def build_dataset(*, protocol: str, groups: Sequence[str], phases: Sequence[str],
                  goal: np.ndarray, trials: Mapping[str, np.ndarray] | None = None,
                  events: Mapping[str, np.ndarray] | None = None,
                  paths: Mapping[tuple[int, int], Sequence[tuple[int, int]]] | None = None,
                  record: Sequence[int] = (), algorithms: Sequence[str] | None = None,
                  sweeps: Mapping[tuple[int, int, int], np.ndarray] | None = None,
                  max_depth: int = 8, sweep_cert_thr: float = 0.2) -> xr.Dataset:
    """Assemble a dataset with every variable of ``docs/datasets.md``.

    Parameters
    ----------
    protocol : str
        Protocol TOML text (stored verbatim; ``[protocol].name`` becomes ``protocol_name``).
    groups : sequence of str, length n_subjects
        Group of each subject.
    phases : sequence of str, length n_episodes
        Phase of each episode.
    goal : ndarray of str, shape (n_subjects, n_episodes)
        Rewarded place of each trial.
    trials : mapping of str to ndarray (n_subjects, n_episodes), optional
        Any per-trial variable; missing ones are filled in (``choice`` = ``goal`` where
        ``correct`` else another place; ``correct`` = ``choice == goal``; ``vte_count`` from the
        events; the rest from simple defaults).
    events : mapping of str to ndarray (n_events,), optional
        ``subject``, ``episode``, ``vte`` and optionally ``depth``, ``certainty_first``,
        ``certainty``, ``step``, ``x``, ``y``, ``action`` (stored as ``event_<name>``). Without
        events, one VTE event is made per ``vte_count`` and one non-VTE decision per trial.
    paths : mapping of (subject, episode) to list of (x, y), optional
        Cells visited in recorded episodes, from the start to the final cell; ``traj_x``/``traj_y``
        get every cell but the last (the cell *before* each step), ``traj_action`` the moves.
    record : sequence of int
        Recorded episodes (the ``recorded`` coordinate).
    algorithms : sequence of str, optional
        Algorithm of each subject (default: the group name).
    sweeps : mapping of (subject, recorded position, step) to ndarray (8, max_depth, 2), optional
        Cells reached by each sweep branch at each depth (NaN where it stopped).
    max_depth, sweep_cert_thr : int, float
        Stored as attributes.

    Returns
    -------
    xarray.Dataset
    """
    groups = list(groups)
    n_s, n_e = len(groups), len(phases)
    goal = np.asarray(goal, dtype=object).reshape(n_s, n_e)
    t = {k: np.asarray(v) for k, v in (trials or {}).items()}
    layout = tomllib.loads(protocol).get("maze", {}).get("layout")
    places = sorted(GridWorld(layout).places) if layout else []
    if "choice" not in t:
        correct = t.get("correct", np.ones((n_s, n_e), bool)).astype(bool)
        other = np.vectorize(lambda g: next((p for p in places if p != g), g), otypes=[object])
        t["choice"] = np.where(correct, goal, other(goal))
    t.setdefault("correct", t["choice"] == goal)
    ev = dict(events) if events is not None else _events_from_counts(
        t.get("vte_count", np.zeros((n_s, n_e), int)))
    n_ev = len(ev["subject"])
    if "vte_count" not in t:
        counts = np.zeros((n_s, n_e), int)
        np.add.at(counts, (np.asarray(ev["subject"], int)[ev["vte"]],
                           np.asarray(ev["episode"], int)[ev["vte"]]), 1)
        t["vte_count"] = counts
    defaults = {
        "steps": np.full((n_s, n_e), 10), "path_length": np.full((n_s, n_e), 10.0),
        "reached_goal": np.ones((n_s, n_e), bool), "total_reward": np.full((n_s, n_e), 1.0),
        "collisions": np.zeros((n_s, n_e), int), "sweep_depth_mean": np.full((n_s, n_e), 2.0),
        "certainty_mean": np.full((n_s, n_e), 0.5),
        "deliberation_fraction": np.full((n_s, n_e), 0.2),
        "context": np.zeros((n_s, n_e), int), "start": np.full((n_s, n_e), "S", dtype=object),
    }
    for k, v in defaults.items():
        t.setdefault(k, v)
    dims = ("subject", "episode")
    data_vars = {k: (dims, np.asarray(v)) for k, v in t.items()}
    ev_defaults = {"step": 0, "x": 0, "y": 0, "depth": 1, "certainty_first": 0.5,
                   "certainty": 0.5, "action": 0}
    for k in ("subject", "episode", "step", "x", "y", "depth", "certainty_first", "certainty",
              "vte", "action"):
        v = ev.get(k, np.full(n_ev, ev_defaults.get(k, 0)))
        dtype = bool if k == "vte" else (float if "certainty" in k else int)
        data_vars[f"event_{k}"] = ("event", np.asarray(v, dtype=dtype))
    coords = {
        "subject": np.arange(n_s), "group": ("subject", np.array(groups, dtype=object)),
        "subject_in_group": ("subject", index_within(groups)),
        "algorithm": ("subject", np.array(algorithms or groups, dtype=object)),
        "lesion": ("subject", np.array(["hippocampus=1.0" if "lesion" in g else "none"
                                        for g in groups], dtype=object)),
        "episode": np.arange(n_e), "phase": ("episode", np.array(phases, dtype=object)),
        "goal": (dims, goal),
    }
    if record:
        coords["recorded"] = np.asarray(record, dtype=int)
        data_vars.update(_trajectories(n_s, list(record), paths or {}, sweeps or {}, max_depth))
    ds = xr.Dataset(data_vars, coords=coords)
    for name, var in ds.variables.items():
        long_name, units = _UNITS.get(name, (name.replace("_", " "), "1"))
        var.attrs.update(long_name=long_name)
        if var.dtype.kind not in "OUS":            # CF: no units on strings
            var.attrs["units"] = units
    pname = tomllib.loads(protocol).get("protocol", {}).get("name", "synthetic")
    ds.attrs.update(protocol=protocol, protocol_name=pname, protocol_file=f"{pname}.toml",
                    hcvstr_version="synthetic", root_seed=0, Conventions="CF-1.11",
                    created=datetime.now(timezone.utc).isoformat(timespec="seconds"),
                    max_depth=max_depth, sweep_cert_thr=sweep_cert_thr, max_steps=200)
    return ds


def _events_from_counts(counts: np.ndarray) -> dict[str, np.ndarray]:
    s, e = np.nonzero(np.ones_like(counts, bool))
    n = counts[s, e].astype(int)
    subj = np.concatenate([np.repeat(s, n), s])
    epi = np.concatenate([np.repeat(e, n), e])
    vte = np.concatenate([np.ones(n.sum(), bool), np.zeros(s.size, bool)])
    order = np.lexsort((~vte, epi, subj))
    return {"subject": subj[order], "episode": epi[order], "vte": vte[order],
            "depth": np.where(vte[order], 4, 1), "certainty_first": np.where(vte[order], 0.1, 0.5),
            "certainty": np.where(vte[order], 0.3, 0.5)}


def _trajectories(n_s: int, record: list[int], paths, sweeps, max_depth: int) -> dict:
    n_r = len(record)
    n_step = max([len(p) - 1 for p in paths.values()] + [1])
    shape = (n_s, n_r, n_step)
    tx, ty = np.full(shape, np.nan), np.full(shape, np.nan)
    ta, td = np.full(shape, -1, dtype=int), np.full(shape, -1, dtype=int)
    tr, tc = np.full(shape, np.nan), np.full(shape, np.nan)
    sx = np.full(shape + (8, max_depth), np.nan)
    sy = np.full(shape + (8, max_depth), np.nan)
    for (s, episode), cells in paths.items():
        r = record.index(episode)
        c = np.asarray(cells, dtype=float)
        n = len(c) - 1
        tx[s, r, :n], ty[s, r, :n] = c[:-1, 0], c[:-1, 1]
        ta[s, r, :n] = [_action_of(int(d[0]), int(d[1])) for d in np.diff(c, axis=0)]
        tr[s, r, :n] = -0.1
        tr[s, r, n - 1] = 1.0
        td[s, r, :n] = 1
        tc[s, r, :n] = 0.5
    for (s, r, step), cells in sweeps.items():
        sx[s, r, step], sy[s, r, step] = cells[..., 0], cells[..., 1]
        depth = np.isfinite(cells[..., 0]).sum(axis=1).max()
        td[s, r, step] = int(depth)
    d3 = ("subject", "recorded", "step")
    d5 = ("subject", "recorded", "step", "branch", "sweep_step")
    return {"traj_x": (d3, tx), "traj_y": (d3, ty), "traj_action": (d3, ta),
            "traj_reward": (d3, tr), "traj_depth": (d3, td), "traj_certainty": (d3, tc),
            "sweep_x": (d5, sx), "sweep_y": (d5, sy)}


# ----------------------------------------------------------------------------------------------
# Paths and sweeps on a layout
# ----------------------------------------------------------------------------------------------

def shortest_cells(world: GridWorld, start: tuple[int, int],
                   goal: tuple[int, int]) -> list[tuple[int, int]]:
    """Cells of a shortest four-neighbour path from ``start`` to ``goal`` (breadth first)."""
    free = world.layout.free
    prev: dict[tuple[int, int], tuple[int, int] | None] = {start: None}
    queue = deque([start])
    while queue:
        x, y = queue.popleft()
        if (x, y) == goal:
            break
        for a in (0, 2, 4, 6):
            n = (x + int(DX[a]), y + int(DY[a]))
            if free[n[1], n[0]] and n not in prev:
                prev[n] = (x, y)
                queue.append(n)
    path, cell = [], goal
    while cell is not None:
        path.append(cell)
        cell = prev[cell]
    return path[::-1]


def _with_turns(path: list[tuple[int, int]], world: GridWorld, n: int) -> list[tuple[int, int]]:
    """Insert ``n`` back-and-forth excursions after the first choice cell (two reversals each)."""
    cx, cy = world.cell_x[world.choice_cells], world.cell_y[world.choice_cells]
    choice = {(int(x), int(y)) for x, y in zip(cx, cy, strict=True)}
    at = next((i for i, c in enumerate(path[:-1]) if c in choice), None)
    if at is None or n <= 0:
        return path
    return path[:at + 2] + [path[at], path[at + 1]] * n + path[at + 2:]


def _sweep(world: GridWorld, cell: tuple[int, int], depth: int, max_depth: int) -> np.ndarray:
    """Branches going straight out along each action, turning at walls, never reversing.

    A branch whose first move is blocked stays empty (it is not a branch).
    """
    free = world.layout.free
    out = np.full((8, max_depth, 2), np.nan)
    for a in range(8):
        x, y, d = cell[0], cell[1], a
        for j in range(min(depth, max_depth)):
            for turn in ((0,) if j == 0 else (0, 1, -1, 2, -2)):
                dd = (d + turn) % 8
                nx, ny = x + int(DX[dd]), y + int(DY[dd])
                if free[ny, nx]:
                    break
            else:
                break
            x, y, d = nx, ny, dd
            out[a, j] = (x, y)
    return out


# ----------------------------------------------------------------------------------------------
# Simulated cohorts
# ----------------------------------------------------------------------------------------------

def _effects(group: str, effects: Mapping[str, Mapping[str, float]] | None,
             template: str) -> dict[str, float]:
    e = dict(DEFAULT_EFFECTS["default"])
    e.update(TEMPLATE_EFFECTS.get(template, {}).get(group, DEFAULT_EFFECTS.get(group, {})))
    if effects:
        e.update(effects.get("default", {}))
        e.update(effects.get(group, {}))
    return e


def make_dataset(protocol: str = "bett2012_spatial_reversal", *, n_subjects: int = 6,
                 seed: int = 0, effects: Mapping[str, Mapping[str, float]] | None = None,
                 record: Sequence[int] | None = None, n_episodes: int | None = None,
                 controls: bool = False) -> xr.Dataset:
    """Simulate a small cohort on the shape of a shipped protocol, with planted effects.

    Parameters
    ----------
    protocol : str
        One of :data:`TEMPLATES`.
    n_subjects : int, default=6
        Subjects per group.
    seed : int, default=0
        Seed of the only generator used.
    effects : mapping, optional
        ``{group: {key: value}}`` overriding :data:`DEFAULT_EFFECTS` (``"default"`` applies to
        every group).
    record : sequence of int, optional
        Episodes to record (default: the template's ``[record]``; ``()`` records none).
    n_episodes : int, optional
        Scale every phase so the run has about this many episodes.
    controls : bool, default=False
        Add the shipped protocol's control groups (:data:`CONTROLS`: ablations and the model
        as printed) after the template's, as the shipped protocol has them.

    Returns
    -------
    xarray.Dataset
    """
    if protocol not in TEMPLATES:
        raise ValueError(f"protocol: expected one of {', '.join(TEMPLATES)}, got {protocol!r} "
                         "(e.g. make_dataset('tmaze_reversal'))")
    text, trial_ends = TEMPLATES[protocol]
    if controls:
        extra = _groups(*[(g, g, "") for g in CONTROLS.get(protocol, ())])
        text = text.replace("\n[cohort]\n", f"\n{extra}\n[cohort]\n", 1)
    proto = tomllib.loads(text)
    if n_episodes is not None:
        total = sum(p["episodes"] for p in proto["phases"])
        for p in proto["phases"]:
            new = max(2, round(p["episodes"] * n_episodes / total))
            text = text.replace(f'name = "{p["name"]}"\nepisodes = {p["episodes"]}',
                                f'name = "{p["name"]}"\nepisodes = {new}')
        proto = tomllib.loads(text)
    if record is not None:
        rec = ", ".join(str(e) for e in record)
        text = text.split("[record]")[0] + (f"[record]\nepisodes = [{rec}]\n" if record else "")
        proto = tomllib.loads(text)
    record = list(proto.get("record", {}).get("episodes", []))
    rng = np.random.default_rng(seed)
    world = GridWorld(proto["maze"]["layout"])
    places = world.layout.places
    group_names = [g["name"] for g in proto["groups"]]
    algos = [g.get("agent", {}).get("algorithm", g["name"]) for g in proto["groups"]]
    groups = [g for g in group_names for _ in range(n_subjects)]
    algorithms = [a for a in algos for _ in range(n_subjects)]
    phases = [p["name"] for p in proto["phases"] for _ in range(p["episodes"])]
    n_s, n_e = len(groups), len(phases)
    out = {k: np.zeros((n_s, n_e)) for k in ("vte_count", "path_length", "sweep_depth_mean",
                                             "certainty_mean")}
    goal = np.empty((n_s, n_e), dtype=object)
    correct = np.zeros((n_s, n_e), bool)
    for s, g in enumerate(groups):
        e = _effects(g, effects, protocol)
        offset = rng.normal(0.0, e["subject_sd"])
        _simulate_subject(s, e, offset, proto["phases"], rng, goal, correct, out)
    choice = np.empty_like(goal)
    for s in range(n_s):
        for t in range(n_e):
            wrong = [p for p in sorted(places) if p != goal[s, t]]
            if correct[s, t] or not wrong:
                choice[s, t] = goal[s, t] if correct[s, t] else ""
            else:
                choice[s, t] = wrong[rng.integers(len(wrong))]
    vte = out["vte_count"].astype(int)
    steps = np.maximum(1, np.round(out["path_length"])).astype(int)
    trials = {"vte_count": vte, "path_length": out["path_length"], "steps": steps,
              "sweep_depth_mean": out["sweep_depth_mean"], "certainty_mean": out["certainty_mean"],
              "correct": correct, "choice": choice,
              "reached_goal": correct if trial_ends == "at-choice" else np.ones_like(correct),
              "deliberation_fraction": np.clip(vte / (vte + 1.0), 0, 1),
              "total_reward": np.where(correct, 1.0, 0.0) - 0.01 * steps,
              "collisions": rng.poisson(0.3, (n_s, n_e))}
    events = _simulate_events(vte, out["sweep_depth_mean"], rng)
    paths, sweeps = {}, {}
    for s in range(n_s):
        for r, ep in enumerate(record):
            target = places.get(choice[s, ep], world.layout.start)
            p = _with_turns(shortest_cells(world, world.layout.start, target), world,
                            min(int(vte[s, ep]), 3))
            paths[(s, ep)] = p
            depth = max(1, int(round(out["sweep_depth_mean"][s, ep])))
            for i, cell in enumerate(p[:-1]):
                if world.choice_cells[world.cell_of[cell[1], cell[0]]]:
                    sweeps[(s, r, i)] = _sweep(world, cell, depth, 8)
    return build_dataset(protocol=text, groups=groups, phases=phases, goal=goal, trials=trials,
                         events=events, paths=paths, record=record, algorithms=algorithms,
                         sweeps=sweeps)


def _simulate_subject(s: int, e: Mapping[str, float], offset: float, phases: list[dict],
                      rng: np.random.Generator, goal: np.ndarray, correct: np.ndarray,
                      out: dict[str, np.ndarray]) -> None:
    t = 0
    for phase in phases:
        cued = phase.get("cued_goals")
        goals = phase.get("goals") or cued or [phase.get("goal")]
        n_choices = len(cued) if cued else 3 if phase.get("goals") else 2
        extra = max(0, n_choices - 2)
        every = phase.get("switch", {}).get("after_consecutive_correct")
        k, run, found, i_block = 0, 0, False, 0
        for _ in range(phase["episodes"]):
            goal[s, t] = goals[rng.integers(len(goals))] if cued else goals[k % len(goals)]
            u = np.exp(-i_block / e["tau"])
            p = e["p_post"] - e["p_per_choice"] * extra if found else e["p_pre"]
            correct[s, t] = rng.random() < np.clip(p + offset * 0.2, 0.02, 0.98)
            found = found or correct[s, t]  # the discovery trial is labelled "post"
            rate = ((e["vte_post"] if found else e["vte_pre"]) + e["vte_learn"] * u
                    + e["vte_per_choice"] * extra)
            out["vte_count"][s, t] = rng.poisson(max(rate * np.exp(offset), 0.0))
            out["path_length"][s, t] = max(2.0, (e["path_final"] + (e["path_start"]
                                                 - e["path_final"]) * u) * np.exp(offset)
                                           + rng.normal(0, e["path_noise"]))
            depth = e["depth_final"] + (e["depth_start"] - e["depth_final"]) * u
            out["sweep_depth_mean"][s, t] = max(0.0, depth + rng.normal(0, 0.3) + offset)
            cert = e["cert_final"] + (e["cert_start"] - e["cert_final"]) * u
            out["certainty_mean"][s, t] = float(np.clip(cert + rng.normal(0, 0.05), 0, 1))
            run = run + 1 if correct[s, t] else 0
            i_block += 1
            if every and run >= every:
                k, run, found, i_block = k + 1, 0, False, 0
            t += 1


def _simulate_events(vte: np.ndarray, depth: np.ndarray, rng: np.random.Generator) -> dict:
    s, e = np.nonzero(np.ones_like(vte, bool))
    n_v = vte[s, e]
    n_o = rng.poisson(1.0, s.size)
    subj = np.concatenate([np.repeat(s, n_v), np.repeat(s, n_o)])
    epi = np.concatenate([np.repeat(e, n_v), np.repeat(e, n_o)])
    is_v = np.concatenate([np.ones(n_v.sum(), bool), np.zeros(n_o.sum(), bool)])
    order = np.lexsort((epi, subj))
    subj, epi, is_v = subj[order], epi[order], is_v[order]
    d = np.maximum(1, np.round(depth[subj, epi] + 1)).astype(int)
    c1 = np.where(is_v, rng.uniform(0.0, 0.2, is_v.size), rng.uniform(0.2, 1.0, is_v.size))
    return {"subject": subj, "episode": epi, "vte": is_v, "depth": np.where(is_v, d, 1),
            "certainty_first": c1, "certainty": np.where(is_v, np.minimum(1, c1 + 0.2), c1),
            "step": np.zeros(subj.size, int), "x": np.full(subj.size, 3),
            "y": np.full(subj.size, 3), "action": np.zeros(subj.size, int)}


def main(argv: Sequence[str] | None = None) -> None:
    """Write a synthetic dataset: ``python -m hcvstr.analysis.synthetic PROTOCOL OUT.nc``."""
    ap = argparse.ArgumentParser(description=main.__doc__)
    ap.add_argument("protocol", choices=sorted(TEMPLATES))
    ap.add_argument("out")
    ap.add_argument("--subjects", type=int, default=6)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)
    make_dataset(args.protocol, n_subjects=args.subjects, seed=args.seed).to_netcdf(
        args.out, engine="netcdf4")
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
