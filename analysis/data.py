"""Opening a run's dataset and reading what its protocol says.

The dataset schema is the contract in ``docs/datasets.md``. This module checks a file against the
part of that contract the analysis needs, parses the protocol that the dataset carries verbatim in
its ``protocol`` attribute, and builds the maze from it.

Two kinds of trouble are kept apart:

* bad input — a missing file, a file that is not netCDF, a netCDF file that is not an hcvstr
  dataset — raises :class:`hcvstr.ConfigError` with one line naming the file and what was expected;
* a valid dataset that lacks what one figure or statistic needs (no trajectories recorded, one
  group only, no goal switch) raises :class:`MissingData`, whose message names what to add to the
  protocol. The report catches it, writes the message, and goes on.
"""

from __future__ import annotations

# basic
import re
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

# standard library from Python 3.11 on
try:
    import tomllib
except ModuleNotFoundError:  # Python 3.10
    import tomli as tomllib

# framework
import numpy as np
import xarray as xr

# hcvstr
from hcvstr import ConfigError, GridWorld, Mover
from hcvstr.dataset import upgrade_names

__all__ = [
    "MissingData",
    "REQUIRED_VARIABLES",
    "HINT_RECORD",
    "HINT_GROUPS",
    "HINT_SWITCH",
    "open_result",
    "check_dataset",
    "protocol_of",
    "protocol_key",
    "normalise_name",
    "world_of",
    "movers_of",
    "index_within",
    "has_trajectories",
    "has_sweeps",
]

#: Variables and coordinates every hcvstr dataset has (``docs/datasets.md``).
REQUIRED_VARIABLES = ("group", "episode", "phase", "goal", "steps", "path_length", "reached_goal",
                      "correct", "vte_count", "sweep_depth_mean", "certainty_mean",
                      "event_subject", "event_episode", "event_vte")

#: What to add to a protocol to get trajectories and sweeps recorded.
HINT_RECORD = ("add a [record] table to the protocol naming the episodes to record, e.g. "
               "`[record]` with `episodes = [0, 49, 99]`, and rerun `hcvstr run`")
#: What to add to a protocol to get a second group.
HINT_GROUPS = ("add a second [[groups]] table to the protocol, e.g. `[[groups]]` with "
               "`name = \"lesion\"` and `lesion = { hippocampus = 1.0 }`, and rerun `hcvstr run`")
#: What to add to a protocol to get a goal switch.
HINT_SWITCH = ("add a second [[phases]] table with another goal (e.g. `goal = \"B\"`), or a "
               "phase with `goals = [\"A\", \"B\", \"D\"]` and "
               "`switch = { after_consecutive_correct = 5 }`, and rerun `hcvstr run`")


class MissingData(LookupError):
    """A valid dataset lacks what a figure or statistic needs.

    The message says what is missing and what to add to the protocol, e.g. ``"no trajectories
    recorded: add a [record] table ..."``.
    """


def check_dataset(ds: xr.Dataset, *, source: str = "dataset") -> xr.Dataset:
    """Check that ``ds`` has the variables of the hcvstr dataset contract.

    Parameters
    ----------
    ds : xarray.Dataset
        A dataset written by ``hcvstr run``.
    source : str
        Named in the error message (usually the file path).

    Returns
    -------
    xarray.Dataset
        ``ds``, with the names of hcvstr 0.3.0 when it was written by 0.2.x
        (:func:`hcvstr.dataset.upgrade_names`: the values are the same).

    Raises
    ------
    ConfigError
        When a required variable is missing.
    """
    names = set(ds.variables)
    missing = [v for v in REQUIRED_VARIABLES if v not in names]
    if missing or "subject" not in ds.dims:
        what = f"variable '{missing[0]}'" if missing else "dimension 'subject'"
        msg = (f"{source}: not an hcvstr dataset (no {what}); expected the netCDF file written "
               "by `hcvstr run`, e.g. `hcvstr run tmaze_reversal -o result.nc` "
               "(schema: docs/datasets.md)")
        raise ConfigError(msg)
    return upgrade_names(ds)


def open_result(path: str | Path | xr.Dataset) -> xr.Dataset:
    """Open and check a dataset written by ``hcvstr run``.

    Parameters
    ----------
    path : str, Path or xarray.Dataset
        A netCDF file, or an already open dataset (checked and returned as is).

    Returns
    -------
    xarray.Dataset
        The dataset, loaded into memory (the file is closed).

    Raises
    ------
    ConfigError
        For a missing file, a file that is not netCDF, or a netCDF file that is not an hcvstr
        dataset; the one-line message names the file and what was expected.

    Examples
    --------
    >>> ds = open_result("result.nc")  # doctest: +SKIP
    """
    if isinstance(path, xr.Dataset):
        return check_dataset(path)
    p = Path(path)
    if not p.is_file():
        msg = (f"{p}: no such file; expected the netCDF dataset written by `hcvstr run`, e.g. "
               "`hcvstr run tmaze_reversal -o result.nc` then `hcvstr analyze result.nc -o report`")
        raise ConfigError(msg)
    try:
        with xr.open_dataset(p, engine="netcdf4") as opened:
            ds = opened.load()
    except Exception as err:  # netCDF4/HDF5 raise several types for a non-netCDF file
        msg = (f"{p}: cannot be read as netCDF ({type(err).__name__}); expected the dataset "
               "written by `hcvstr run`, e.g. `hcvstr run tmaze_reversal -o result.nc`")
        raise ConfigError(msg) from None
    return check_dataset(ds, source=str(p))


def protocol_of(ds: xr.Dataset) -> dict[str, Any]:
    """The protocol the dataset was made from, parsed from its ``protocol`` attribute.

    Returns an empty dict when the attribute is absent or is not valid TOML (the figures and
    findings that need it then raise :class:`MissingData`).
    """
    text = ds.attrs.get("protocol", "")
    if not isinstance(text, str) or not text.strip():
        return {}
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError:
        return {}


def normalise_name(name: str) -> str:
    """Protocol names compared case-blind, with ``-``, spaces and ``_`` treated alike."""
    return re.sub(r"[\s\-_]+", "_", str(name).strip().lower()).removesuffix(".toml")


def protocol_key(ds: xr.Dataset) -> set[str]:
    """Names under which the dataset's protocol is known (normalised).

    The dataset attribute ``protocol_name`` (the ``[protocol].name`` key) and the stem of
    ``protocol_file``, so a finding may name either.
    """
    keys = set()
    name = ds.attrs.get("protocol_name") or protocol_of(ds).get("protocol", {}).get("name")
    if name:
        keys.add(normalise_name(name))
    pfile = ds.attrs.get("protocol_file")
    if pfile:
        keys.add(normalise_name(Path(str(pfile)).stem))
    return keys


def _maze_table(ds: xr.Dataset) -> Mapping[str, Any]:
    maze = protocol_of(ds).get("maze", {})
    if not isinstance(maze, Mapping) or not isinstance(maze.get("layout"), str):
        raise MissingData("the dataset's `protocol` attribute has no [maze] layout: the maze "
                          "figures need the protocol text that `hcvstr run` stores in the dataset")
    return maze


def world_of(ds: xr.Dataset) -> GridWorld:
    """The maze of the dataset's protocol (``[maze].layout``), without its moving obstacles.

    Raises
    ------
    MissingData
        When the dataset carries no protocol with a ``[maze].layout``.
    """
    maze = _maze_table(ds)
    return GridWorld(maze["layout"], source="dataset attribute protocol: maze.layout",
                     moves=maze.get("moves", 8))


def movers_of(ds: xr.Dataset) -> list[Mover]:
    """The moving obstacles of the protocol's ``[[maze.movers]]`` (empty list when none)."""
    try:
        maze = _maze_table(ds)
    except MissingData:
        return []
    movers = maze.get("movers", [])
    return [Mover.from_mapping(m, source=f"protocol: maze.movers[{i}]")
            for i, m in enumerate(movers if isinstance(movers, list) else [])]


def has_trajectories(ds: xr.Dataset) -> bool:
    """Whether any episode's trajectory was recorded."""
    return ("traj_x" in ds and "recorded" in ds.dims and ds.sizes["recorded"] > 0
            and bool(np.isfinite(ds["traj_x"].values).any()))


def has_sweeps(ds: xr.Dataset) -> bool:
    """Whether any recorded step holds sweep branches."""
    return (has_trajectories(ds) and "sweep_x" in ds
            and bool(np.isfinite(ds["sweep_x"].values).any()))


def index_within(groups: Sequence[str]) -> np.ndarray:
    """Each item's position among the items of its group so far (``subject_in_group``).

    >>> index_within(["sham", "sham", "lesion", "sham"]).tolist()
    [0, 1, 0, 2]
    """
    seen: dict[str, int] = {}
    out = []
    for g in groups:
        out.append(seen.get(g, 0))
        seen[g] = seen.get(g, 0) + 1
    return np.array(out, dtype=np.int64)
