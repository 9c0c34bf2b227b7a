"""A simulated run as NWB files, one per subject, so a lab can run its own VTE code on the model.

``hcvstr export RUN.nc --nwb DIR`` and :func:`export_nwb` write, for every subject of a run, one
NWB 2 file (``pynwb``, the optional extra ``nwb``) with:

* **position** — ``processing/behavior/Position/SpatialSeries``: the recorded trials' grid paths
  as positions in metres at a nominal time per step (:class:`ExportParams`). Cell (column,
  row) is placed at its centre, ``((column + 0.5) · cell_size, (row + 0.5) · cell_size)``, origin
  at the layout's top-left corner, x to the right, y downwards (rows); sample k of a trial is at
  ``start_time + k · step_time / samples_per_step``, and with ``samples_per_step > 1`` the samples
  between two cells are linear interpolations. A grid path is piecewise linear: its heading is
  constant along each move and turns only at cell centres, by multiples of 45° (90° in a 4-move
  maze); a lab's adaptive-window velocity estimate (``dxdt``) smooths those corners over its
  window, so the lab's IdPhi of an exported pass is a smoothed version of the grid's.
* **trials** — one row per trial (every trial, recorded or not): ``start_time``, ``stop_time``
  (``steps · step_time`` later; ``inter_trial_interval`` between trials), ``episode``, ``phase``,
  ``group``, ``goal``, ``choice``, ``correct``, ``reached_goal``, ``steps``, ``recorded`` and
  ``vte_count`` (the model's internal deliberation count, not a behavioural measure).
* **choice-point passes** — ``intervals/choice_point_passes`` (``TimeIntervals``): each run of
  consecutive position samples inside the choice-point zone
  (:func:`~hcvstr.analysis.measures.choice_zone`, ``zone_radius``), from the first sample inside
  to the first sample outside (or the trial's last sample), with ``episode`` and ``trial``
  (row of the trials table).
* **subject** — ``subject_id`` ``"<group>-<index in group>"``, the group, the agent and the
  **lesion** in words in ``Subject.description`` and ``NWBFile.surgery``; the protocol text and
  the run's seed in ``NWBFile.notes``.

Files are named ``<protocol>_<group>-<index>.nwb``. ``nwbinspector`` finds no error in them
(``tests/test_export.py``).
"""

from __future__ import annotations

# basic
import dataclasses
import re
from dataclasses import dataclass, field
from datetime import datetime, timezone
from pathlib import Path

# framework
import numpy as np
import xarray as xr

# hcvstr
from hcvstr import ConfigError
from hcvstr.params import _check_value, _expected

from .data import MissingData, check_dataset, has_trajectories, open_result, world_of
from .measures import _plain, choice_zone, trajectory

__all__ = ["ExportParams", "export_nwb", "position_series", "trial_times", "choice_point_passes",
           "HINT_NWB"]

#: How to get pynwb.
HINT_NWB = "pip install 'hcvstr[nwb]' (pynwb and nwbinspector)"


def _e(default, *, units: str, check: str, example: str, doc: str):
    return field(default=default, metadata=dict(units=units, check=check, example=example,
                                                doc=doc))


@dataclass(frozen=True)
class ExportParams:
    """How a grid run becomes continuous time and space (recorded in each file's notes).

    The defaults make a model rat run at 50 cm/s (one 10 cm cell per 0.2 s), a rat's speed on a
    maze arm; both are nominal — the model has no time step or cell size of its own.
    """

    step_time: float = _e(0.2, units="s", check="float>0", example="0.1",
                          doc="nominal duration of one model step")
    cell_size: float = _e(10.0, units="cm", check="float>0", example="5.0",
                          doc="side of one grid cell")
    samples_per_step: int = _e(1, units="samples", check="int>0", example="6",
                               doc="position samples per step (linear between cell centres; "
                                   "6 at 0.2 s a step gives 30 Hz)")
    inter_trial_interval: float = _e(1.0, units="s", check="float>=0", example="10.0",
                                     doc="time between one trial's stop and the next's start")
    zone_radius: int = _e(1, units="cells", check="int>=0", example="0",
                          doc="choice-point zone radius of the passes table")
    age: str = _e("P90D", units="ISO 8601 duration", check="str", example='"P60D/P120D"',
                  doc="Subject.age, nominal (an adult rat; the model has no age); NWB wants an "
                      "age or a date of birth")
    species: str = _e("Rattus norvegicus", units="", check="str", example='"Mus musculus"',
                      doc="Subject.species: the animal the model stands for (the subject's "
                          "description says it is simulated)")

    def __post_init__(self):
        for f in dataclasses.fields(self):
            value, meta = getattr(self, f.name), f.metadata
            ok = isinstance(value, str) and bool(value) if meta["check"] == "str" \
                else _check_value(meta["check"], value)
            if not ok:
                expected = "a non-empty text" if meta["check"] == "str" \
                    else _expected(meta["check"])
                raise ConfigError(f"export: {f.name}: expected {expected}, got {value!r} "
                                  f"(e.g. {f.name} = {meta['example']})")


def trial_times(steps: np.ndarray, params: ExportParams) -> tuple[np.ndarray, np.ndarray]:
    """Start and stop time (s) of consecutive trials of ``steps`` steps each.

    A trial lasts ``max(steps, 1) · step_time``; the next starts ``inter_trial_interval`` after.

    Examples
    --------
    >>> start, stop = trial_times(np.array([3, 5]), ExportParams(step_time=0.5))
    >>> start.tolist(), stop.tolist()
    ([0.0, 2.5], [1.5, 5.0])
    """
    dur = np.maximum(np.asarray(steps, float), 1.0) * params.step_time
    start = np.concatenate([[0.0], np.cumsum(dur + params.inter_trial_interval)[:-1]])
    return start, start + dur


def position_series(x: np.ndarray, y: np.ndarray, start: float, params: ExportParams
                    ) -> tuple[np.ndarray, np.ndarray]:
    """A grid path as positions in metres and their times.

    Parameters
    ----------
    x, y : ndarray
        Cells (column, row) in order, from the start cell to the last.
    start : float
        Time of the first cell (s).
    params : ExportParams

    Returns
    -------
    t : ndarray, shape (m,)
        ``start + k · step_time / samples_per_step``, ``m = (n − 1) · samples_per_step + 1``.
    xy : ndarray, shape (m, 2)
        Cell centres in metres (``(cell + 0.5) · cell_size / 100``), linearly interpolated
        between cells.

    Examples
    --------
    >>> t, xy = position_series(np.array([0., 1]), np.array([0., 0]), 10.0,
    ...                         ExportParams(samples_per_step=2, step_time=0.2, cell_size=10))
    >>> t.tolist(), xy[:, 0].round(3).tolist()
    ([10.0, 10.1, 10.2], [0.05, 0.1, 0.15])
    """
    n, k = len(x), params.samples_per_step
    s = np.arange((n - 1) * k + 1) / k
    cx = np.interp(s, np.arange(n), np.asarray(x, float))
    cy = np.interp(s, np.arange(n), np.asarray(y, float))
    xy = np.column_stack([(cx + 0.5), (cy + 0.5)]) * params.cell_size / 100.0
    return start + s * params.step_time, xy


def choice_point_passes(inside: np.ndarray) -> list[tuple[int, int]]:
    """Runs of consecutive samples inside the zone: ``(first inside, first outside or last)``.

    Examples
    --------
    >>> choice_point_passes(np.array([0, 1, 1, 0, 1], bool))
    [(1, 3), (4, 4)]
    """
    inside = np.asarray(inside, bool)
    edges = np.diff(np.concatenate([[0], inside.astype(int), [0]]))
    starts, ends = np.nonzero(edges == 1)[0], np.nonzero(edges == -1)[0]
    return [(int(a), int(min(b, len(inside) - 1))) for a, b in zip(starts, ends, strict=True)]


#: Variables the export does not read: left out when the run is opened (the sweep branches
#: are most of a recorded run's size).
NOT_READ = ("sweep_x", "sweep_y", "traj_depth", "traj_certainty", "traj_reward")


def _open(run: xr.Dataset | str | Path) -> xr.Dataset:
    if isinstance(run, xr.Dataset):
        return open_result(run)
    try:
        with xr.open_dataset(Path(run), engine="netcdf4", drop_variables=list(NOT_READ)) as o:
            ds = o.load()
    except Exception:  # not a file, not netCDF: open_result says so in one line
        return open_result(run)
    return check_dataset(ds, source=str(run))


def _slug(text: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]+", "-", str(text)).strip("-") or "run"


def _created(ds: xr.Dataset) -> datetime:
    try:
        t = datetime.fromisoformat(str(ds.attrs.get("created", "")).replace("Z", "+00:00"))
    except ValueError:
        return datetime(2000, 1, 1, tzinfo=timezone.utc)
    return t if t.tzinfo else t.replace(tzinfo=timezone.utc)


def export_nwb(run: xr.Dataset | str | Path, out_dir: str | Path, *,
               params: ExportParams | None = None, force: bool = False) -> list[Path]:
    """Write one NWB file per subject of a run (see the module docstring for the contents).

    Parameters
    ----------
    run : xarray.Dataset or path
        A run's dataset with recorded trajectories (``[record]``).
    out_dir : path
        Directory of the files (created).
    params : ExportParams, optional
    force : bool, default=False
        Overwrite existing files.

    Returns
    -------
    list of Path

    Raises
    ------
    ConfigError
        Not an hcvstr dataset, no trajectories recorded, no protocol layout, pynwb missing, or a
        file that exists without ``force``; nothing is written then.
    """
    p = params or ExportParams()
    name = str(run) if isinstance(run, (str, Path)) else "dataset"
    ds = _open(run)
    if not has_trajectories(ds):
        n = ds.sizes["episode"]
        raise ConfigError(f"{name}: no trajectories recorded, so no positions to export; record "
                          f"the trials in the protocol's [record] table, every trial: "
                          f"`episodes = [0, 1, …, {n - 1}]` (Python: `list(range({n}))`), and "
                          "rerun `hcvstr run`")
    try:
        world = world_of(ds)
    except MissingData as err:
        raise ConfigError(f"{name}: {err}") from None
    try:
        import pynwb  # noqa: F401
    except ImportError:
        raise ConfigError(f"hcvstr export: needs pynwb: {HINT_NWB}") from None
    out = Path(out_dir)
    proto = _slug(ds.attrs.get("protocol_name", "run"))
    groups = _plain(ds["group"].values)
    index = ds["subject_in_group"].values.astype(int)
    paths = [out / f"{proto}_{_slug(g)}-{int(i)}.nwb" for g, i in zip(groups, index, strict=True)]
    existing = [q for q in paths if q.exists()]
    if existing and not force:
        raise ConfigError(f"{existing[0]}: exists; pass --force (force=True) to overwrite the "
                          "NWB files")
    out.mkdir(parents=True, exist_ok=True)
    zone = choice_zone(world, p.zone_radius)
    for s, path in enumerate(paths):
        nwb = _subject_file(ds, s, world, zone, p)
        _write(nwb, path)
    return paths


def _write(nwb, path: Path) -> None:
    from pynwb import NWBHDF5IO

    tmp = path.with_suffix(".part.nwb")
    with NWBHDF5IO(str(tmp), "w") as io:
        io.write(nwb)
    tmp.replace(path)


def _subject_file(ds: xr.Dataset, s: int, world, zone: np.ndarray, p: ExportParams):
    from pynwb import NWBFile
    from pynwb.behavior import Position
    from pynwb.epoch import TimeIntervals
    from pynwb.file import Subject

    group = str(_plain(ds["group"].values)[s])
    k = int(ds["subject_in_group"].values[s])
    algo = str(_plain(ds["algorithm"].values)[s]) if "algorithm" in ds.variables else group
    lesion = str(_plain(ds["lesion"].values)[s]) if "lesion" in ds.variables else "none"
    protocol = str(ds.attrs.get("protocol_name", "run"))
    version = str(ds.attrs.get("hcvstr_version", "?"))
    seed = ds.attrs.get("root_seed", "?")
    lesion_text = f"lesion: {lesion}"
    if "lesion_active" in ds and lesion != "none":
        active = np.asarray(ds["lesion_active"].values[s]).any(axis=-1)
        if active.any() and not active.all():
            lesion_text += f" (from episode {int(np.argmax(active))})"
    nwb = NWBFile(
        session_description=(f"hcvstr simulation of protocol {protocol}: subject {group} {k} "
                             f"({algo} agent), {ds.sizes['episode']} trials"),
        identifier=f"hcvstr-{_slug(protocol)}-seed{seed}-subject{int(ds['subject'].values[s])}",
        session_start_time=_created(ds),
        experiment_description=str(ds.attrs.get("title", protocol)),
        protocol=protocol,
        surgery=lesion_text,
        source_script=f"hcvstr {version} (hcvstr export)",
        source_script_file_name="hcvstr",
        notes=(f"Simulated with hcvstr {version}, root seed {seed}. Exported with step_time = "
               f"{p.step_time} s, cell_size = {p.cell_size} cm, samples_per_step = "
               f"{p.samples_per_step}, inter_trial_interval = {p.inter_trial_interval} s, "
               f"zone_radius = {p.zone_radius}, age = {p.age} (nominal). Protocol (TOML):\n"
               + str(ds.attrs.get("protocol", ""))),
        keywords=["hcvstr", "simulation", "vicarious trial and error", protocol],
        subject=Subject(subject_id=f"{group}-{k}", species=p.species, sex="U", age=p.age,
                        description=(f"simulated rat (hcvstr {algo} agent), group {group}; "
                                     f"{lesion_text}")),
    )
    phases = _plain(ds["phase"].values)
    episodes = ds["episode"].values.astype(int)
    steps = ds["steps"].values[s].astype(int)
    start, stop = trial_times(steps, p)
    recorded = {int(e): r for r, e in enumerate(ds["recorded"].values.astype(int))}
    goal = _plain(ds["goal"].transpose("subject", "episode").values[s])
    choice = _plain(ds["choice"].values[s]) if "choice" in ds else np.full(len(episodes), "")
    columns = {
        "episode": "episode index of the run (0 …)",
        "phase": "protocol phase of the trial",
        "group": "the subject's group",
        "goal": "rewarded place of the trial",
        "choice": "first named place entered ('' if none)",
        "correct": "choice == goal",
        "reached_goal": "the trial ended in the rewarded place",
        "steps": "model steps of the trial",
        "recorded": "the trial's path is in the position series",
        "vte_count": "the model's internal deliberation count (choice-point decisions that "
                     "swept beyond depth 1); not IdPhi",
    }
    for col, desc in columns.items():
        nwb.add_trial_column(name=col, description=desc)
    correct = ds["correct"].values[s].astype(bool)
    reached = ds["reached_goal"].values[s].astype(bool)
    vte = ds["vte_count"].values[s].astype(int)
    for i, e in enumerate(episodes):
        nwb.add_trial(start_time=float(start[i]), stop_time=float(stop[i]), episode=int(e),
                      phase=str(phases[i]), group=group, goal=str(goal[i]),
                      choice=str(choice[i]), correct=bool(correct[i]),
                      reached_goal=bool(reached[i]), steps=int(steps[i]),
                      recorded=e in recorded, vte_count=int(vte[i]))
    passes = TimeIntervals(name="choice_point_passes",
                           description=(f"runs of position samples inside the choice-point zone "
                                        f"(cells within Chebyshev distance {p.zone_radius} of a "
                                        "choice cell), from the first sample inside to the "
                                        "first outside"))
    passes.add_column(name="episode", description="episode index of the trial")
    passes.add_column(name="trial", description="row of the trials table")
    times, xys = [], []
    for i, e in enumerate(episodes):
        if e not in recorded:
            continue
        x, y = trajectory(ds, s, recorded[e], world)
        if not x.size:
            continue
        t, xy = position_series(x, y, float(start[i]), p)
        times.append(t)
        xys.append(xy)
        cell = np.floor(xy * 100.0 / p.cell_size).astype(int)
        inside = zone[cell[:, 1], cell[:, 0]]
        for a, b in choice_point_passes(inside):
            passes.add_interval(start_time=float(t[a]), stop_time=float(t[b]), episode=int(e),
                                trial=int(i))
    behavior = nwb.create_processing_module(
        name="behavior", description="position of the simulated rat on the recorded trials")
    position = Position(name="Position")
    position.create_spatial_series(
        name="SpatialSeries",
        data=np.concatenate(xys) if xys else np.zeros((0, 2)),
        timestamps=np.concatenate(times) if times else np.zeros(0),
        reference_frame=("origin at the top-left corner of the maze layout; x to the right "
                         "(layout columns), y downwards (layout rows); a cell's centre at "
                         f"(column + 0.5, row + 0.5) x {p.cell_size:g} cm"),
        unit="meters",
        description=(f"grid path at the cell centres, {p.step_time:g} s per model step, "
                     f"{p.samples_per_step} sample(s) per step (linear between cells)"),
    )
    behavior.add(position)
    if len(passes):
        nwb.add_time_intervals(passes)
    return nwb
