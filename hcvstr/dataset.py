"""The run's xarray Dataset (``docs/datasets.md``), its netCDF files and the resume parts.

Every variable is declared once in :data:`VARIABLES` (dims, dtype, CF ``long_name`` and
``units``); :func:`subject_dataset` fills them for one subject, :func:`combine` stacks the subjects
of a run into one dataset. A run keeps each finished subject as a one-subject dataset in
``<OUT>.parts/`` (:class:`PartStore`, one ``.npz`` each), and the final file is combined from the
subjects, from memory or, for those a resumed run did not run again, from their parts: a
resumed, a parallel and a serial run therefore write the same bytes for the same data. Files are
written atomically (a temporary file in the same directory, then :func:`os.replace`), so an
interrupted run never leaves a truncated file under the final name.
"""

from __future__ import annotations

# basic
import hashlib
import json
import os
import secrets
import shutil
import zipfile
from dataclasses import dataclass
from datetime import datetime, timezone
from pathlib import Path

# framework
import numpy as np
import xarray as xr

# hcvstr
from . import __version__
from .params import ConfigError
from .protocol import Protocol, axis_coordinate
from .provenance import dataset_attrs
from .rat import History
from .task import AREAS, SubjectRun
from .worlds import ACTIONS, move_actions

__all__ = ["Var", "VARIABLES", "CONVENTIONS", "RENAMED", "grid_variables", "subject_dataset",
           "combine",
           "write_atomic", "read", "upgrade_names", "run_key", "PartStore", "describe_result",
           "history_dataset", "lesion_label", "lesion_active", "action_flags"]

#: The CF version the datasets follow: CF-1.9 and later allow the netCDF-4 64-bit integers
#: every integer variable is stored as (CF-1.8 does not), so they are declared rather than
#: narrowed to int32, which would change the dtype readers get back.
CONVENTIONS = "CF-1.11"

#: Names of datasets written by hcvstr 0.2.x and their names since 0.3.0 (dimension ``depth``
#: read as a CF vertical axis; a string coordinate variable ``area``, where CF wants coordinate
#: variables numeric). :func:`upgrade_names` renames them when an old file is read.
RENAMED = {"depth": "sweep_step", "area": "area_name"}


@dataclass(frozen=True)
class Var:
    """One variable of the dataset: dims, dtype (int, float, bool or str), CF labels."""

    dims: tuple[str, ...]
    dtype: str
    long_name: str
    units: str


_SE, _EV = ("subject", "episode"), ("event",)
_TR = ("subject", "recorded", "step")
_SW = ("subject", "recorded", "step", "branch", "sweep_step")

#: Coordinates and variables of the dataset, in the order written (``docs/datasets.md``).
VARIABLES: dict[str, Var] = {
    # coordinates that vary by subject
    "group": Var(("subject",), "str", "protocol group", ""),
    "subject_in_group": Var(("subject",), "int", "subject index within its group", "1"),
    "algorithm": Var(("subject",), "str", "agent preset of the subject's group", ""),
    "lesion": Var(("subject",), "str", "lesion of the subject's group: silenced areas, "
                                       "e.g. hippocampus=1.0, or none", ""),
    "goal": Var(_SE, "str", "rewarded place of the trial", ""),
    # per subject × episode
    "steps": Var(_SE, "int", "real steps taken", "1"),
    "path_length": Var(_SE, "float", "Euclidean path length in grid cells (sqrt 2 per "
                                     "diagonal)", "1"),
    "reached_goal": Var(_SE, "bool", "trial ended in the rewarded place", "1"),
    "total_reward": Var(_SE, "float", "undiscounted return of the trial", "1"),
    "collisions": Var(_SE, "int", "collisions with walls or obstacles", "1"),
    "sweep_depth_mean": Var(_SE, "float", "mean forward-sweep depth over the trial's decisions",
                            "1"),
    "certainty_mean": Var(_SE, "float", "mean decision certainty over the trial's decisions",
                          "1"),
    "deliberation_fraction": Var(_SE, "float", "fraction of decisions whose certainty after "
                                               "depth 1 was below sweep_cert_thr", "1"),
    "vte_count": Var(_SE, "int", "choice-point decisions of the trial that called for "
                                 "deliberation (VTE events)", "1"),
    "choice": Var(_SE, "str", "first named place entered", ""),
    "correct": Var(_SE, "bool", "first named place entered was the rewarded one", "1"),
    "context": Var(_SE, "int", "cue context of the trial (0 without cues)", "1"),
    "start": Var(_SE, "str", "start place of the trial", ""),
    # per choice-point event
    "event_subject": Var(_EV, "int", "subject of the choice-point decision", "1"),
    "event_episode": Var(_EV, "int", "episode of the choice-point decision", "1"),
    "event_step": Var(_EV, "int", "step of the decision within its episode", "1"),
    "event_x": Var(_EV, "int", "column of the choice-point cell", "1"),
    "event_y": Var(_EV, "int", "row of the choice-point cell (origin top left)", "1"),
    "event_depth": Var(_EV, "int", "forward-sweep depth reached", "1"),
    "event_certainty_first": Var(_EV, "float", "decision certainty after depth 1", "1"),
    "event_certainty": Var(_EV, "float", "decision certainty when the sweep stopped", "1"),
    "event_vte": Var(_EV, "bool", "the decision called for deliberation (certainty after depth "
                                  "1 below sweep_cert_thr)", "1"),
    "event_action": Var(_EV, "int", "action taken", "1"),
    # recorded episodes
    "traj_x": Var(_TR, "float", "column of the cell before each step", "1"),
    "traj_y": Var(_TR, "float", "row of the cell before each step", "1"),
    "traj_action": Var(_TR, "int", "action of each step", "1"),
    "traj_reward": Var(_TR, "float", "reward of each step", "1"),
    "traj_depth": Var(_TR, "int", "forward-sweep depth of each step's decision", "1"),
    "traj_certainty": Var(_TR, "float", "final decision certainty of each step", "1"),
    "sweep_x": Var(_SW, "float", "column each sweep branch reached at each sweep step "
                                 "(decoded theta sequence)", "1"),
    "sweep_y": Var(_SW, "float", "row each sweep branch reached at each sweep step (decoded "
                                 "theta sequence)", "1"),
    # only when a group's lesion begins at a later phase (lesion_from)
    "lesion_active": Var(("subject", "episode", "area"), "bool", "the area was silenced in the "
                                                                 "trial", "1"),
}
_COORDS = ("group", "subject_in_group", "algorithm", "lesion", "goal")
_FILL = {"int": -1, "float": np.nan}
_DTYPES = {"int": np.int64, "float": np.float64, "bool": np.bool_, "str": np.str_}


def grid_variables(protocol: Protocol) -> dict[str, tuple[str, Var]]:
    """The coordinates of a protocol's grids on ``subject``, by name: (protocol key, Var).

    ``grid`` (the grid of the subject's group, ``""`` for a group written by hand) and one per
    axis, named :func:`~hcvstr.protocol.axis_coordinate` (``hippocampus`` for
    ``lesion.hippocampus``, ``beta`` for ``beta``): float where every value of the axis is a
    number (a bool as 0 or 1; NaN for the rows of groups outside the axis's grids), else str
    (``""`` there). The ``algorithm`` axis is the ``algorithm`` coordinate every dataset has.
    Empty for a protocol without grids (its dataset is as before grids).
    """
    if not protocol.axes:
        return {}
    out = {"grid": ("", Var(("subject",), "str", "grid whose point the subject's group is "
                                                "(empty: a group written by hand)", ""))}
    for key in protocol.axes:
        name = axis_coordinate(key)
        if name in VARIABLES:                   # algorithm: already a coordinate
            continue
        values = [g.point[key] for g in protocol.groups if key in g.point]
        numeric = all(isinstance(v, (bool, int, float)) for v in values)
        absent = "NaN" if numeric else "empty"
        out[name] = (key, Var(("subject",), "float" if numeric else "str",
                              f"grid axis {key}: its value at the subject's grid point "
                              f"({absent}: a group outside the axis's grids)",
                              "1" if numeric else ""))
    return out


def _grid_columns(protocol: Protocol, group) -> dict[str, np.ndarray]:
    """The grid coordinates of one subject of ``group`` (:func:`grid_variables`)."""
    cols = {}
    for name, (key, var) in grid_variables(protocol).items():
        value = (group.grid or "") if name == "grid" else group.point.get(key)
        if var.dtype == "float":
            value = np.nan if value is None else float(value)
        elif value is None:
            value = ""
        cols[name] = np.array([value], dtype=_DTYPES[var.dtype])
    return cols


def action_flags(moves: int = 8) -> dict:
    """CF ``flag_values`` / ``flag_meanings`` of a move set's actions (8: N … NW; 4: N E S W)."""
    actions = move_actions(moves)
    return {"flag_values": np.array(actions, dtype=np.int64),
            "flag_meanings": " ".join(ACTIONS[a] for a in actions)}


def lesion_active(ds: xr.Dataset) -> xr.DataArray:
    """Whether each area was silenced in each trial: ``(subject, episode, area)`` bools.

    The dataset's ``lesion_active`` when it has one (a protocol with ``lesion_from``);
    otherwise derived from the ``lesion`` coordinate (every lesion acts from the first trial).
    """
    if "lesion_active" in ds:
        return ds["lesion_active"]
    labels = [str(v) for v in ds["lesion"].values]
    on = np.array([[any(part.split("=")[0] == area for part in label.split(", "))
                    for area in AREAS] for label in labels], dtype=bool)
    values = np.broadcast_to(on[:, None, :], (len(labels), ds.sizes["episode"], len(AREAS)))
    return _area_index(xr.DataArray(values.copy(), dims=("subject", "episode", "area"),
                        coords={"subject": ds["subject"].values, "episode": ds["episode"].values,
                                "area_name": ("area", list(AREAS))},
                        name="lesion_active", attrs={"long_name": VARIABLES["lesion_active"]
                                                     .long_name, "units": "1"}))


def run_key(protocol: Protocol) -> str:
    """A fingerprint of what a run computes.

    The protocol text, the parameters every group resolves to (so a change of a documented
    default is a different run), cohort size, scale, seed, version.

    Parts whose key differs belong to another run and are never mixed into this one.
    """
    resolved = [repr(protocol.rewards)] + [repr(g) for g in protocol.groups]
    what = [protocol.text, resolved, protocol.subjects, protocol.episodes_scale, protocol.seed,
            __version__]
    return hashlib.sha256(json.dumps(what).encode()).hexdigest()[:16]


def lesion_label(lesion) -> str:
    """A group's lesion in words: the silenced areas, the hippocampus with its fraction.

    ``"none"``, ``"hippocampus=1.0"``, ``"hippocampus=0.5, ventral_striatum"``.
    """
    parts = []
    if lesion.hippocampus:
        parts.append(f"hippocampus={float(lesion.hippocampus)}")
    parts += [area for area in ("ventral_striatum", "dorsal_striatum") if getattr(lesion, area)]
    return ", ".join(parts) or "none"


def _empty(var: Var, shape: tuple[int, ...]) -> np.ndarray:
    """An array of the variable's dtype filled with its "absent" value (NaN, −1, "" or False)."""
    if var.dtype in _FILL:
        return np.full(shape, _FILL[var.dtype], dtype=_DTYPES[var.dtype])
    return np.zeros(shape, dtype=_DTYPES[var.dtype])


def subject_dataset(protocol: Protocol, run: SubjectRun) -> xr.Dataset:
    """The one-subject dataset of a finished subject (the content of its part file).

    Parameters
    ----------
    protocol : Protocol
        The (possibly shortened) protocol the subject ran.
    run : SubjectRun
        What it produced (:func:`hcvstr.task.run_subject`).
    """
    group = protocol.groups[run.group]
    subject = run.group * protocol.subjects + run.subject_in_group
    ep, ev = run.episodes, run.events
    n_episodes = protocol.n_episodes
    cols: dict[str, np.ndarray] = {
        "subject": np.array([subject], dtype=np.int64),
        "group": np.array([group.name], dtype=str),
        "subject_in_group": np.array([run.subject_in_group], dtype=np.int64),
        "algorithm": np.array([group.algorithm], dtype=str),
        "lesion": np.array([lesion_label(group.lesion)], dtype=str),
        "vte_count": np.bincount(ev["episode"][ev["vte"]], minlength=n_episodes)[None],
        "correct": (ep["choice"] == ep["goal"])[None],
        "event_subject": np.full(ev["episode"].shape, subject, dtype=np.int64),
        **_grid_columns(protocol, group),
    }
    for name in ("goal", "steps", "path_length", "reached_goal", "total_reward", "collisions",
                 "sweep_depth_mean", "certainty_mean", "deliberation_fraction", "choice",
                 "context", "start"):
        cols[name] = np.asarray(ep[name])[None]
    for name in ("episode", "step", "x", "y", "depth", "certainty_first", "certainty", "vte",
                 "action"):
        cols[f"event_{name}"] = ev[name]
    if protocol.record:
        cols.update(_traces(protocol, run))
    if _has_lesion_onsets(protocol):
        cols["lesion_active"] = np.stack([run.silenced[a] for a in AREAS], axis=1)[None]
    return _build(protocol, cols, {"run_key": run_key(protocol)})


def _has_lesion_onsets(protocol: Protocol) -> bool:
    """Whether a group's lesion begins at a named phase (then ``lesion_active`` is written)."""
    return any(g.lesion_from is not None for g in protocol.groups)


def history_dataset(history: History) -> xr.Dataset:
    """One rat's :class:`~hcvstr.History` (from :meth:`hcvstr.Rat.run`) as an xarray Dataset.

    Per-episode variables on ``episode`` and choice-point events on ``event``, with the names
    (``event_`` prefix), dtypes and CF labels of the run's dataset (``docs/datasets.md``) where
    they exist there; ``choice`` is ``""`` when no named place was entered.

    Examples
    --------
    >>> from hcvstr import GridWorld, Rat
    >>> rat = Rat(GridWorld.tmaze(), rng=np.random.default_rng(0))  # doctest: +SKIP
    >>> history_dataset(rat.run(["A"] * 5))["steps"].dims  # doctest: +SKIP
    ('episode',)
    """
    n = len(history.choices)
    data: dict = {}

    def put(name: str, dims: tuple[str, ...], values) -> None:
        var = VARIABLES.get(name)
        values = np.asarray(values)
        labels = {}
        if var is not None:
            values = values.astype(_DTYPES[var.dtype])
            labels["long_name"] = var.long_name
            if var.dtype != "str":
                labels["units"] = var.units
        data[name] = (dims, values, labels)

    for name, values in history.episodes.items():
        put(name, ("episode",), values)
    put("choice", ("episode",), np.array([c or "" for c in history.choices], dtype=str))
    for name, values in history.events.items():
        put(f"event_{name}", ("event",), values)
    return xr.Dataset(data, coords={"episode": ("episode", np.arange(n, dtype=np.int64),
                                                {"long_name": "episode index", "units": "1"})},
                      attrs={"Conventions": CONVENTIONS,
                             "source": f"hcvstr {__version__} simulation (Rat.run)"})


def _traces(protocol: Protocol, run: SubjectRun) -> dict[str, np.ndarray]:
    """Trajectory and sweep arrays of one subject's recorded episodes (padded to its longest)."""
    world = run.world if run.world is not None else protocol.world()   # only its cells' x, y
    actions = list(move_actions(protocol.moves))
    traces = [run.traces[k] for k in protocol.record]
    n_steps = max(len(tr["action"]) for tr in traces)
    shape = (1, len(traces), n_steps)
    out = {name: _empty(VARIABLES[name], shape) for name in
           ("traj_x", "traj_y", "traj_action", "traj_reward", "traj_depth", "traj_certainty")}
    for name in ("sweep_x", "sweep_y"):
        out[name] = _empty(VARIABLES[name], shape + (len(actions), protocol.sweep_depth))
    for r, tr in enumerate(traces):
        n = len(tr["action"])
        for name, key in (("x", "x"), ("y", "y"), ("action", "action"), ("reward", "reward"),
                          ("depth", "depth"), ("certainty", "certainty")):
            out[f"traj_{name}"][0, r, :n] = tr[key]
        states = tr["branch_states"][:, actions]     # the branches of the move set
        seen = states >= 0
        cells = np.where(seen, states, 0) % world.n_cells
        d = states.shape[2]
        out["sweep_x"][0, r, :n, :, :d] = np.where(seen, world.cell_x[cells], np.nan)
        out["sweep_y"][0, r, :n, :, :d] = np.where(seen, world.cell_y[cells], np.nan)
    return out


def _build(protocol: Protocol, cols: dict[str, np.ndarray], attrs: dict) -> xr.Dataset:
    """A dataset from its columns (subject-first and event arrays), labelled by VARIABLES."""
    coords = {
        "subject": ("subject", cols["subject"], {"long_name": "subject index", "units": "1"}),
        "episode": ("episode", np.arange(protocol.n_episodes, dtype=np.int64),
                    {"long_name": "trial index across phases", "units": "1"}),
        "phase": ("episode", np.array([p.name for p in protocol.phases
                                       for _ in range(p.episodes)], dtype=str),
                  {"long_name": "phase of the trial"}),
    }
    if protocol.record:
        coords["recorded"] = ("recorded", np.array(protocol.record, dtype=np.int64),
                              {"long_name": "episode index of the recorded episode",
                               "units": "1"})
        coords["branch"] = ("branch", np.array(move_actions(protocol.moves), dtype=np.int64),
                            {"long_name": "first action of the sweep branch", "units": "1",
                             **action_flags(protocol.moves)})
        coords["sweep_step"] = ("sweep_step",
                                np.arange(1, protocol.sweep_depth + 1, dtype=np.int64),
                                {"long_name": "step of the forward sweep along its branch (1: "
                                              "the cell of the first action)", "units": "1"})
    if "lesion_active" in cols:                 # names on the dim, not a (numeric) coord var
        coords["area_name"] = ("area", np.array(AREAS, dtype=str),
                               {"long_name": "lesionable brain area"})
    data = {}
    for name, (key, var) in grid_variables(protocol).items():
        labels = {"long_name": var.long_name}
        if var.dtype != "str":                  # CF: no units on strings
            labels["units"] = var.units
        if key:
            labels["grid_axis"] = key
        coords[name] = (var.dims, np.asarray(cols[name], dtype=_DTYPES[var.dtype]), labels)
    for name, var in VARIABLES.items():
        if name not in cols:
            continue
        labels = {"long_name": var.long_name}
        if var.dtype != "str":                  # CF: no units on strings
            labels["units"] = var.units
        if name in ("event_action", "traj_action"):
            labels.update(action_flags(protocol.moves))
        entry = (var.dims, np.asarray(cols[name], dtype=_DTYPES[var.dtype]), labels)
        (coords if name in _COORDS else data)[name] = entry
    return _area_index(xr.Dataset(data, coords=coords, attrs=attrs))


def combine(parts: list[xr.Dataset], protocol: Protocol) -> xr.Dataset:
    """Stack one-subject datasets (in subject order) into the run's dataset, with its attrs.

    Recorded trajectories are padded to the longest recorded episode of the cohort.
    """
    cols: dict[str, np.ndarray] = {"subject": np.concatenate([p["subject"].values
                                                              for p in parts])}
    n_steps = max((p.sizes.get("step", 0) for p in parts), default=0)
    for name, var in VARIABLES.items():
        if name not in parts[0].variables:
            continue
        arrays = []
        for p in parts:
            a = p[name].values
            if "step" in var.dims and a.shape[2] < n_steps:
                padded = _empty(var, a.shape[:2] + (n_steps,) + a.shape[3:])
                padded[:, :, :a.shape[2]] = a
                a = padded
            arrays.append(a)
        cols[name] = np.concatenate(arrays)
    for name in grid_variables(protocol):
        cols[name] = np.concatenate([p[name].values for p in parts])
    p = protocol.agent
    created = datetime.now(timezone.utc).isoformat(timespec="seconds")
    attrs = {
        "title": protocol.description,
        "protocol": protocol.text,
        "protocol_name": protocol.name,
        "protocol_file": Path(protocol.source).name,
        "hcvstr_version": __version__,
        "root_seed": protocol.seed,
        "subjects_per_group": protocol.subjects,
        "episodes_scale": protocol.episodes_scale,
        "created": created,
        "Conventions": CONVENTIONS,
        "source": f"hcvstr {__version__} simulation (model of Huang, Zhang & Ruan 2024), "
                  f"protocol {protocol.name} ({Path(protocol.source).name})",
        "history": f"{created} hcvstr {__version__}: ran protocol {Path(protocol.source).name}"
                   f" (seed {protocol.seed}, {protocol.subjects} subjects per group, episodes "
                   f"scale {protocol.episodes_scale:g})",
        "max_depth": p.max_depth,
        "sweep_cert_thr": p.sweep_cert_thr,
        "max_steps": protocol.rewards.max_steps,
    }
    if protocol.references:                 # CF: an attribute only when it holds something
        attrs["references"] = "\n".join(protocol.references)
    if protocol.moves != 8:                 # absent: 8 (as in every dataset before the key)
        attrs["moves"] = protocol.moves
    attrs.update(dataset_attrs())           # versions, CPU, platform, git state (provenance)
    return _build(protocol, cols, attrs)


def _encoding(ds: xr.Dataset) -> dict:
    """Compress every numeric variable (strings are stored as netCDF variable-length strings)."""
    return {name: {"zlib": True, "complevel": 4} for name, v in ds.variables.items()
            if v.dtype.kind in "biuf"}


def _atomic(path: Path, write) -> None:
    """Call ``write(tmp)`` on a temporary file beside ``path``, then rename it to ``path``."""
    tmp = path.with_name(f".{path.name}.{os.getpid()}.{secrets.token_hex(4)}.tmp")
    try:
        write(tmp)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def write_atomic(ds: xr.Dataset, path: Path) -> None:
    """Write ``ds`` to ``path`` as netCDF4 through a temporary file in the same directory.

    Every numeric variable is compressed (zlib level 4, lossless).
    """
    _atomic(path, lambda tmp: ds.to_netcdf(tmp, engine="netcdf4", encoding=_encoding(ds)))


def read(path: Path) -> xr.Dataset:
    """Load a dataset fully into memory and close its file (old names: :func:`upgrade_names`)."""
    with xr.open_dataset(path, engine="netcdf4") as ds:
        return upgrade_names(ds.load())


def upgrade_names(ds: xr.Dataset) -> xr.Dataset:
    """A dataset of hcvstr 0.2.x with the names of 0.3.0 (:data:`RENAMED`); others unchanged.

    The values are the same: the sweep's dimension ``depth`` becomes ``sweep_step``, and the
    area names (coordinate ``area``) become the coordinate ``area_name`` on dimension ``area``.
    """
    if "depth" in ds.dims and "sweep_step" not in ds.dims:
        ds = ds.rename({"depth": "sweep_step"})
    if "area" in ds.variables and "area_name" not in ds.variables:
        ds = ds.rename_vars({"area": "area_name"}).drop_indexes("area_name")
    return _area_index(ds)


def _area_index(ds):
    """Index the area names, so that ``sel(area_name="hippocampus")`` works (not in the file).

    CF wants a coordinate variable (one named like its dimension) numeric, so the names are an
    auxiliary coordinate ``area_name`` of the dimension ``area``; xarray indexes it here.
    """
    if "area_name" in ds.coords and "area_name" not in ds.indexes:
        ds = ds.set_xindex("area_name")
    return ds


def _write_part(ds: xr.Dataset, path: Path) -> None:
    """Write one subject's dataset as an uncompressed ``.npz``.

    Each variable's array, and a JSON member ``meta`` with the names, dims, attributes (an
    array attribute, such as CF ``flag_values``, as its list and dtype) and which variables are
    coordinates. A part lives only until its run ends and is written for speed: 0.008 s for a
    subject of ``huang2024_static``, against 0.08 s as netCDF (HDF5 costs about a millisecond
    per variable). Numbers and text only: nothing in it needs pickle to be read.
    """
    names = list(ds.variables)
    meta = {"attrs": _json_attrs(ds.attrs), "coords": [n for n in names if n in ds.coords],
            "vars": [[n, list(ds.variables[n].dims), _json_attrs(ds.variables[n].attrs)]
                     for n in names]}
    arrays = {f"v{i}": ds.variables[n].values for i, n in enumerate(names)}
    if any(a.dtype.kind == "O" for a in arrays.values()):
        raise TypeError("a part holds numbers and text only (no object arrays)")
    arrays["meta"] = np.frombuffer(json.dumps(meta).encode(), np.uint8)

    def write(tmp: Path) -> None:
        with open(tmp, "wb") as f:
            np.savez(f, **arrays)
    _atomic(path, write)


def _json_attrs(attrs) -> dict:
    return {k: {"array": v.tolist(), "dtype": v.dtype.str} if isinstance(v, np.ndarray) else v
            for k, v in attrs.items()}


def _attrs(attrs: dict) -> dict:
    return {k: np.array(v["array"], dtype=v["dtype"]) if isinstance(v, dict) else v
            for k, v in attrs.items()}


def _part_meta(z) -> dict:
    return json.loads(z["meta"].tobytes().decode())


def _read_part(path: Path) -> xr.Dataset:
    """The one-subject dataset :func:`_write_part` kept (read without pickle)."""
    with np.load(path, allow_pickle=False) as z:
        meta = _part_meta(z)
        variables = {n: xr.Variable(dims, z[f"v{i}"], _attrs(attrs))
                     for i, (n, dims, attrs) in enumerate(meta["vars"])}
    coords = {n: variables.pop(n) for n in meta["coords"]}
    return xr.Dataset(variables, coords=coords, attrs=_attrs(meta["attrs"]))


class PartStore:
    """The finished subjects of one run, one ``.npz`` file each, in ``<OUT>.parts/``.

    Parameters
    ----------
    out : Path
        The run's final output file.
    key : str
        The run's :func:`run_key`; parts of another run are refused.
    discard_other : bool, default=False
        Delete parts of another run instead of refusing (``--force``).

    Raises
    ------
    ConfigError
        When the directory holds parts of another run and ``discard_other`` is false.
    """

    def __init__(self, out: Path, key: str, *, discard_other: bool = False):
        self.dir = out.with_name(out.name + ".parts")
        self.key = key
        stamp = self.dir / "RUN"
        if self.dir.exists() and (not stamp.exists() or stamp.read_text().strip() != key):
            if not discard_other:
                msg = (f"{self.dir}: holds subjects of a different run (the protocol or the "
                       "options changed); delete it, or pass --force to discard it")
                raise ConfigError(msg)
            shutil.rmtree(self.dir)
        self.dir.mkdir(parents=True, exist_ok=True)
        stamp.write_text(key + "\n")
        for tmp in self.dir.glob(".*.tmp"):         # left by a run killed while writing
            tmp.unlink()

    def _path(self, subject: int) -> Path:
        return self.dir / f"subject-{subject:05d}.npz"

    def done(self) -> set[int]:
        """Subjects whose part is complete and belongs to this run."""
        out = set()
        for path in self.dir.glob("subject-*"):
            try:
                with np.load(path, allow_pickle=False) as z:
                    ok = _part_meta(z)["attrs"].get("run_key") == self.key
            except (OSError, ValueError, KeyError, zipfile.BadZipFile):
                ok = False
            if ok and path.suffix == ".npz":
                out.add(int(path.stem.split("-")[1]))
            else:
                path.unlink()
        return out

    def write(self, subject: int, ds: xr.Dataset) -> None:
        """Keep a finished subject (:func:`_write_part`)."""
        _write_part(ds, self._path(subject))

    def read(self, subject: int) -> xr.Dataset:
        """One subject's part."""
        return _read_part(self._path(subject))

    def read_all(self, n_subjects: int) -> list[xr.Dataset]:
        """Every subject's part, in subject order."""
        return [self.read(s) for s in range(n_subjects)]

    def remove(self) -> None:
        """Delete the parts (after the final file was written)."""
        shutil.rmtree(self.dir, ignore_errors=True)


def describe_result(path: Path) -> str:
    """A few lines summarising a result file: provenance, sizes, and each group's outcome.

    Raises
    ------
    ConfigError
        If the file is missing, not netCDF, or not written by ``hcvstr run``.
    """
    if not path.is_file():
        raise ConfigError(f"{path}: no such result file (e.g. results/tmaze_reversal.nc)")
    try:
        ds = xr.open_dataset(path, engine="netcdf4")
    except (OSError, ValueError) as err:
        raise ConfigError(f"{path}: cannot be read as netCDF ({err})") from None
    with ds:
        if "protocol_name" not in ds.attrs or "steps" not in ds:
            raise ConfigError(f"{path}: not an hcvstr dataset (no protocol_name attribute or "
                              "steps variable); expected a file written by hcvstr run")
        a = ds.attrs
        phase = ds.phase.values
        phases = ", ".join(f"{name} {int((phase == name).sum())}" for name in dict.fromkeys(phase))
        lines = [f"{path}: {a['protocol_name']} ({a.get('protocol_file', '?')}), hcvstr "
                 f"{a.get('hcvstr_version', '?')}, seed {a.get('root_seed', '?')}, created "
                 f"{a.get('created', '?')}",
                 f"  {ds.sizes['subject']} subjects, {ds.sizes['episode']} episodes ({phases}), "
                 f"{ds.sizes['event']} choice-point events, {ds.sizes.get('recorded', 0)} "
                 "recorded episodes"]
        late = slice(int(ds.sizes["episode"] * 0.9), None)
        per_trial = ds[["reached_goal", "correct", "steps", "vte_count"]].load()
        groups = ds.group.values
        for name in dict.fromkeys(groups):
            g = per_trial.isel(subject=np.flatnonzero(groups == name))
            algorithm = ds.algorithm.values[groups == name][0]
            lines.append(f"  {name:<16} {algorithm:<18} n={g.sizes['subject']:<3} reached "
                         f"{float(g.reached_goal.mean()):.0%}  correct "
                         f"{float(g.correct.mean()):.0%}  steps (last 10%) "
                         f"{float(g.steps.isel(episode=late).mean()):.1f}  VTE/trial "
                         f"{float(g.vte_count.mean()):.2f}")
    return "\n".join(lines)
