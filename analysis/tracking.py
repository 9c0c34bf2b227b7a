"""Real rats into the dataset contract: a session file, position readers, the tracked dataset.

A **session file** (TOML) says what the data files do not: the protocol whose named places the
arms are, the units and scale of the positions, the frame rate when the file has no time column,
the keypoint and its confidence cut, the choice-point and arm zones, the trial-table columns, and
each session's subject, group and lesion (``docs/real-data.md`` shows one). :func:`import_sessions`
reads it and every file it names into an :class:`xarray.Dataset` that follows
``docs/datasets.md`` with ``source = "tracking"``: the trial variables (``goal``, ``choice``,
``correct``, ``phase``, …) on ``subject`` × ``episode``, the tracked samples in cm on their own
``sample`` dimension (``track_*``), the first choice-point pass of each trial (``cp_enter``,
``cp_exit``) and its IdPhi computed by :mod:`hcvstr.analysis.vte`, the one definition the model's
paths use too. The source files, their SHA-256 and every parameter are global attributes.

Readers (each returns times in s and positions in the file's units):

* plain CSV with a header ``t, x, y`` (column names configurable);
* DeepLabCut CSV (three header rows scorer / bodyparts / coords, or four with individuals; a
  frame index; x, y, likelihood per keypoint) — read here as text: a user's DeepLabCut ``.h5`` is
  never opened, as pandas' HDF5 reader can unpickle object columns;
* SLEAP analysis HDF5 (``tracks``, ``node_names``, ``point_scores``) through h5py, which reads
  arrays and never unpickles — optional (h5py);
* NWB (``processing/behavior`` → ``Position`` → ``SpatialSeries``, and the ``trials`` table)
  through pynwb — the optional extra ``nwb`` (``pip install hcvstr[nwb]``).

Bad input — a missing column, a trial outside the tracked time, pixels without a scale, a zone
outside the arena, an arm mapped to no named place, a file of the wrong kind — raises
:class:`hcvstr.ConfigError` with one line naming the file, the key and what was expected; the
command line prints it and exits 2 without writing anything.
"""

from __future__ import annotations

# basic
import csv
import hashlib
import io
import json
import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, fields, replace
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

# framework
import numpy as np
import xarray as xr

# hcvstr
from hcvstr import ConfigError, __version__
from hcvstr.protocol import _Checker, load_protocol

from . import vte
from .data import index_within, tomllib

__all__ = ["SESSION_KEYS", "SessionFile", "Session", "load_session_file", "import_sessions",
           "read_position_csv", "read_dlc_csv", "read_sleap", "read_nwb", "read_trials_csv",
           "point_in_polygon", "SOURCE"]

#: The ``source`` attribute of a tracked dataset (simulated ones: absent or ``"model"``).
SOURCE = "tracking"

_FORMATS = ("csv", "dlc", "sleap", "nwb")
_EXAMPLE = ('[[sessions]] with subject = "r1", group = "sham", tracking = "r1.csv", '
            'trials = "r1_trials.csv"')

#: Keys of each table of a session file (``docs/real-data.md``, "The session file").
SESSION_KEYS: dict[str, tuple[str, ...]] = {
    "": ("protocol", "description", "tracking", "zones", "arms", "columns", "idphi",
         "sessions"),
    "tracking": ("format", "units", "px_per_cm", "frame_rate", "keypoint", "min_likelihood",
                 "t", "x", "y", "spatial_series", "individual", "track"),
    "zones": ("arena", "choice_point", "arms"),
    "columns": ("start", "stop", "goal", "choice", "phase", "rewarded"),
    "idphi": tuple(f.name for f in fields(vte.IdPhiParams)
                   if not f.name.startswith("model_")),
    "sessions": ("subject", "group", "lesion", "tracking", "trials", "format", "keypoint",
                 "phase", "name"),
}


@dataclass(frozen=True)
class Tracking:
    """How to read positions: ``[tracking]`` (defaults of every session)."""

    format: str = ""                 # "" = from the file's extension
    units: str = "cm"                # cm | m | px; for NWB only the zones' unit (cm | m)
    px_per_cm: float | None = None
    frame_rate: float | None = None
    keypoint: str = ""
    min_likelihood: float = 0.0
    t: str = "t"
    x: str = "x"
    y: str = "y"
    spatial_series: str = ""
    individual: str = ""
    track: int = 0


@dataclass(frozen=True)
class Session:
    """One recording session: a subject's tracking file and trial table."""

    subject: str
    group: str
    lesion: str
    tracking: Path
    trials: Path | None
    format: str
    keypoint: str
    phase: str
    name: str


@dataclass(frozen=True)
class SessionFile:
    """A validated session file."""

    source: str
    protocol_name: str
    protocol_text: str
    protocol_file: str
    places: tuple[str, ...]
    description: str
    tracking: Tracking
    arena: np.ndarray | None
    choice_point: np.ndarray
    arm_zones: dict[str, np.ndarray]
    arms: dict[str, str]
    columns: dict[str, str]
    params: vte.IdPhiParams
    sessions: tuple[Session, ...]
    text: str = field(repr=False, default="")


# ----------------------------------------------------------------------------------------------
# Geometry
# ----------------------------------------------------------------------------------------------

def point_in_polygon(x: np.ndarray, y: np.ndarray, poly: np.ndarray) -> np.ndarray:
    """Whether each point lies inside the polygon (even-odd rule; the boundary counts as either).

    Parameters
    ----------
    x, y : ndarray
        Points.
    poly : ndarray, shape (k, 2)
        Vertices in order (closed implicitly).

    Examples
    --------
    >>> sq = np.array([[0, 0], [2, 0], [2, 2], [0, 2]], float)
    >>> point_in_polygon(np.array([1., 3.]), np.array([1., 1.]), sq).tolist()
    [True, False]
    """
    x, y = np.asarray(x, float), np.asarray(y, float)
    inside = np.zeros(x.shape, bool)
    px, py = poly[:, 0], poly[:, 1]
    j = len(poly) - 1
    for i in range(len(poly)):
        cross = (py[i] > y) != (py[j] > y)
        with np.errstate(divide="ignore", invalid="ignore"):
            xint = (px[j] - px[i]) * (y - py[i]) / (py[j] - py[i]) + px[i]
        inside ^= cross & (x < xint)
        j = i
    return inside


# ----------------------------------------------------------------------------------------------
# The session file
# ----------------------------------------------------------------------------------------------

def _polygon(check: _Checker, value: Any, path: tuple, example: str) -> np.ndarray:
    ok = (isinstance(value, list) and len(value) >= 3
          and all(isinstance(v, list) and len(v) == 2
                  and all(isinstance(c, (int, float)) and not isinstance(c, bool) for c in v)
                  for v in value))
    if not ok:
        raise check.expect(path, "a polygon: a list of at least three [x, y] points in the "
                                 "data's coordinates", value, example)
    return np.asarray(value, float)


def _number(check: _Checker, value: Any, path: tuple, spec: str, example: str) -> float:
    good = isinstance(value, (int, float)) and not isinstance(value, bool)
    if good and spec == "float>0":
        good = value > 0
    elif good and spec == "float>=0":
        good = value >= 0
    elif good and spec == "float[0,1]":
        good = 0 <= value <= 1
    if not good:
        what = {"float>0": "a number > 0", "float>=0": "a number >= 0",
                "float[0,1]": "a number in [0, 1]"}.get(spec, "a number")
        raise check.expect(path, what, value, example)
    return float(value)


def load_session_file(path_or_mapping: str | Path | Mapping[str, Any], *,
                      base: str | Path | None = None) -> SessionFile:
    """Read and validate a session file (or the same content as a mapping).

    Parameters
    ----------
    path_or_mapping : str, Path or mapping
        The TOML file, or its content as a dict.
    base : str or Path, optional
        Folder that relative data paths are relative to (default: the session file's folder,
        or the current directory for a mapping).

    Raises
    ------
    ConfigError
        One line naming the file, the key and what was expected.
    """
    if isinstance(path_or_mapping, Mapping):
        raw, text, source = dict(path_or_mapping), "", "session mapping"
        folder = Path(base) if base is not None else Path.cwd()
    else:
        p = Path(path_or_mapping)
        source = str(p)
        if not p.is_file():
            raise ConfigError(f"{p}: no such session file; expected a TOML file naming the "
                              f"tracking and trial files, e.g. {_EXAMPLE} (docs/real-data.md)")
        try:
            text = p.read_text(encoding="utf-8")
            raw = tomllib.loads(text)
        except (OSError, UnicodeDecodeError) as err:
            raise ConfigError(f"{p}: cannot read the session file ({err})") from None
        except tomllib.TOMLDecodeError as err:
            raise ConfigError(f"{p}: not a valid TOML session file ({err}); expected e.g. "
                              f"{_EXAMPLE}") from None
        folder = Path(base) if base is not None else p.parent
    check = _Checker(source, text)
    check.table(raw, (), SESSION_KEYS[""], _EXAMPLE,
                required={"protocol": 'protocol = "bett2012_spatial_reversal"',
                          "zones": '[zones] with choice_point = [[50, 50], [70, 50], [70, 70]]',
                          "sessions": _EXAMPLE})
    pname = check.string(raw["protocol"], ("protocol",), 'protocol = "bett2012_spatial_reversal"')
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        try:
            proto = load_protocol(pname)
        except ConfigError as err:
            raise check.error(("protocol",), f"expected a shipped protocol or a protocol file "
                                             f"({err})") from None
    places = tuple(sorted(proto.layout.places))
    tr = check.table(raw.get("tracking", {}), ("tracking",), SESSION_KEYS["tracking"],
                     '[tracking] with units = "px", px_per_cm = 4.2, frame_rate = 30')
    tracking = _tracking(check, tr)
    zones = check.table(raw["zones"], ("zones",), SESSION_KEYS["zones"],
                        "[zones] with choice_point = [[50, 50], [70, 50], [70, 70], [50, 70]]",
                        required={"choice_point": "choice_point = [[50, 50], [70, 50], "
                                                  "[70, 70], [50, 70]]",
                                  "arms": "[zones.arms] with north = [[55, 0], [65, 0], "
                                          "[65, 50], [55, 50]]"})
    poly_ex = "[[50, 50], [70, 50], [70, 70], [50, 70]]"
    cp = _polygon(check, zones["choice_point"], ("zones", "choice_point"), poly_ex)
    arena = (_polygon(check, zones["arena"], ("zones", "arena"), poly_ex)
             if "arena" in zones else None)
    arm_tab = check.table(zones["arms"], ("zones", "arms"), tuple(zones["arms"])
                          if isinstance(zones["arms"], Mapping) else (),
                          '[zones.arms] with north = [[55, 0], [65, 0], [65, 50], [55, 50]]')
    if not arm_tab:
        raise check.error(("zones", "arms"), "expected at least one arm zone (e.g. north = "
                                             "[[55, 0], [65, 0], [65, 50], [55, 50]])")
    arm_zones = {k: _polygon(check, v, ("zones", "arms", k), poly_ex) for k, v in arm_tab.items()}
    if arena is not None:
        for key, poly in [("choice_point", cp), *arm_zones.items()]:
            out = ~point_in_polygon(poly[:, 0], poly[:, 1], _grown(arena))
            if out.any():
                kpath = ("zones", "choice_point") if key == "choice_point" else \
                    ("zones", "arms", key)
                v = poly[np.argmax(out)].tolist()
                raise check.error(kpath, f"point {v} lies outside zones.arena; expected every "
                                         "zone inside the arena, in the data's coordinates "
                                         "(the same units as the tracking file)")
    arms_raw = check.table(raw.get("arms", {}), ("arms",), tuple(arm_zones),
                           f'[arms] with {next(iter(arm_zones))} = "{places[0]}"')
    arms: dict[str, str] = {}
    for arm in arm_zones:
        place = arms_raw.get(arm, arm)
        if place not in places:
            listing = ", ".join(repr(q) for q in places)
            kpath = ("arms", arm) if arm in arms_raw else ("zones", "arms", arm)
            raise check.error(kpath, f"arm {arm!r} is mapped to {place!r}, no named place of "
                                     f"protocol {pname!r}; expected one of {listing} (e.g. "
                                     f'[arms] {arm} = "{places[0]}")')
        arms[arm] = place
    cols_raw = check.table(raw.get("columns", {}), ("columns",), SESSION_KEYS["columns"],
                           '[columns] with start = "t_start", stop = "t_end"')
    columns = {"start": "start", "stop": "stop", "goal": "goal", "choice": "choice",
               "phase": "phase", "rewarded": "rewarded"}
    for k, v in cols_raw.items():
        columns[k] = check.string(v, ("columns", k), f'{k} = "{columns.get(k, k)}"')
    params = _idphi(check, raw.get("idphi", {}))
    sess_raw = raw["sessions"]
    if not isinstance(sess_raw, list) or not sess_raw:
        raise check.expect(("sessions",), "a list of [[sessions]] tables", sess_raw, _EXAMPLE)
    sessions = tuple(_session(check, s, i, folder, tracking) for i, s in enumerate(sess_raw))
    return SessionFile(source=source, protocol_name=proto.name, protocol_text=proto.text,
                       protocol_file=str(proto.source), places=places,
                       description=str(raw.get("description", "")), tracking=tracking,
                       arena=arena, choice_point=cp, arm_zones=arm_zones, arms=arms,
                       columns=columns, params=params, sessions=sessions, text=text)


def _grown(poly: np.ndarray) -> np.ndarray:
    """The polygon scaled by 1e-9 about its centroid, so that its own boundary counts as in."""
    c = poly.mean(axis=0)
    return c + (poly - c) * (1 + 1e-9)


def _tracking(check: _Checker, tr: Mapping[str, Any]) -> Tracking:
    kw: dict[str, Any] = {}
    for k, v in tr.items():
        path = ("tracking", k)
        if k == "format":
            if v not in _FORMATS:
                raise check.expect(path, f"one of {', '.join(_FORMATS)}", v, 'format = "dlc"')
            kw[k] = v
        elif k == "units":
            if v not in ("cm", "px", "m"):
                raise check.expect(path, "'cm', 'm' or 'px'", v, 'units = "px"')
            kw[k] = v
        elif k in ("px_per_cm", "frame_rate"):
            kw[k] = _number(check, v, path, "float>0", f"{k} = 30")
        elif k == "min_likelihood":
            kw[k] = _number(check, v, path, "float[0,1]", "min_likelihood = 0.9")
        elif k == "track":
            kw[k] = check.integer(v, path, 0, "track = 0")
        else:
            kw[k] = check.string(v, path, f'{k} = "head"')
    t = Tracking(**kw)
    if t.units == "px" and t.px_per_cm is None:
        raise check.error(("tracking", "units"), "positions in pixels need a scale; expected "
                                                 "[tracking] px_per_cm (e.g. px_per_cm = 4.2)")
    return t


def _idphi(check: _Checker, raw: Any) -> vte.IdPhiParams:
    tab = check.table(raw, ("idphi",), SESSION_KEYS["idphi"], "[idphi] with min_speed = 5.0")
    kw: dict[str, Any] = {}
    for k, v in tab.items():
        spec = vte.PARAMETERS[k]["check"]
        path = ("idphi", k)
        if spec == "bool":
            if not isinstance(v, bool):
                raise check.expect(path, "true or false", v, f"{k} = true")
            kw[k] = v
        elif spec.startswith("choice:"):
            options = spec[7:].split("|")
            if v not in options:
                raise check.expect(path, f"one of {', '.join(options)}", v,
                                   f'{k} = "{options[0]}"')
            kw[k] = v
        else:
            kw[k] = _number(check, v, path, spec, f"{k} = {vte.PARAMETERS[k]['default']}")
    return replace(vte.IdPhiParams(), **kw)


def _session(check: _Checker, s: Any, i: int, folder: Path, tracking: Tracking) -> Session:
    path = ("sessions", i)
    tab = check.table(s, path, SESSION_KEYS["sessions"], _EXAMPLE,
                      required={"tracking": 'tracking = "r1_day1.csv"'})
    tpath = folder / check.string(tab["tracking"], path + ("tracking",), 'tracking = "r1.csv"')
    if not tpath.is_file():
        raise check.error(path + ("tracking",), f"{tpath}: no such file")
    fmt = tab.get("format", tracking.format) or _format_of(tpath)
    # an NWB file names its subject (Subject.subject_id) and may carry group and lesion
    # columns in its trials table; other formats need them here
    for key, ex in (("subject", 'subject = "r1"'), ("group", 'group = "sham"')):
        if key not in tab and fmt != "nwb":
            raise check.error(path, f"missing key '{key}' (e.g. {ex})")
    subject = check.string(tab.get("subject", "?"), path + ("subject",), 'subject = "r1"')
    group = check.string(tab.get("group", "?"), path + ("group",), 'group = "sham"')
    lesion = check.string(tab.get("lesion", "?" if fmt == "nwb" else "none"),
                          path + ("lesion",), 'lesion = "hippocampus"')
    subject, group, lesion = (v if v != "?" or fmt != "nwb" else "" for v in
                              (subject, group, lesion))
    if fmt == "nwb" and tracking.units == "px":
        raise check.error(("tracking", "units"), "an NWB SpatialSeries is in metres or cm, "
                                                 "never pixels; expected units = \"m\" or "
                                                 "\"cm\" (the unit of [zones] for NWB)")
    if fmt not in _FORMATS:
        raise check.expect(path + ("format",), f"one of {', '.join(_FORMATS)} (or a file "
                           "ending in .csv, .h5/.slp analysis file, .nwb)", fmt, 'format = "dlc"')
    trials = tab.get("trials")
    if trials is None and fmt != "nwb":
        raise check.error(path, "missing key 'trials': a trial table CSV (start, stop, goal, "
                                '...) is needed unless the tracking is NWB (e.g. trials = '
                                '"r1_trials.csv")')
    tpath_trials = (folder / check.string(trials, path + ("trials",), 'trials = "r1_trials.csv"')
                    if trials is not None else None)
    for key, p in (("tracking", tpath), ("trials", tpath_trials)):
        if p is not None and not p.is_file():
            raise check.error(path + (key,), f"{p}: no such file")
    return Session(subject=subject, group=group, lesion=lesion, tracking=tpath,
                   trials=tpath_trials, format=fmt,
                   keypoint=str(tab.get("keypoint", tracking.keypoint)),
                   phase=str(tab.get("phase", "")), name=str(tab.get("name", tpath.stem)))


def _format_of(path: Path) -> str:
    suffix = path.suffix.lower()
    if suffix == ".nwb":
        return "nwb"
    if suffix in (".h5", ".hdf5", ".slp"):
        return "sleap"
    if suffix == ".csv":
        with open(path, encoding="utf-8", errors="replace") as f:
            first = f.readline()
        return "dlc" if first.lower().startswith("scorer") else "csv"
    return suffix.lstrip(".") or "?"


# ----------------------------------------------------------------------------------------------
# Readers
# ----------------------------------------------------------------------------------------------

def _read_text(path: Path, what: str, example: str) -> str:
    try:
        data = path.read_bytes()
    except OSError as err:
        raise ConfigError(f"{path}: cannot read the {what} ({err})") from None
    if b"\x00" in data[:4096] or data[:8] == b"\x89HDF\r\n\x1a\n":
        raise ConfigError(f"{path}: a binary file, not a {what}; expected {example}")
    return data.decode("utf-8", errors="replace")


def _float_column(path: Path, name: str, values: Sequence[Any], row0: int) -> np.ndarray:
    """Numbers of one column (empty cells NaN); a cell that is no number is one line."""
    import pandas as pd

    raw = (values.reset_index(drop=True) if isinstance(values, pd.Series)
           else pd.Series(list(values), dtype=object))
    if raw.dtype.kind in "fi":                  # parsed as numbers already
        return raw.to_numpy(dtype=float)
    num = pd.to_numeric(raw, errors="coerce").to_numpy(dtype=float)
    missing = np.flatnonzero(np.isnan(num))
    if missing.size:
        text = raw.iloc[missing].astype(str).str.strip().str.lower()
        bad = missing[((text != "") & (text != "nan")).to_numpy()]
        if bad.size:
            k = int(bad[0])
            raise ConfigError(f"{path}: row {row0 + k}: column '{name}': expected a number, "
                              f"got {raw.iloc[k]!r}")
    return num


def _csv_table(path: Path, what: str, example: str, n_head: int = 1,
               text: str | None = None, as_text: bool = True) -> tuple[list[list[str]], Any]:
    """The first ``n_head`` rows as text, and the rest as a DataFrame.

    ``as_text``: every cell as str (trial tables); otherwise numbers are parsed by pandas' C
    reader (positions; a column with a cell that is no number stays text, and
    :func:`_float_column` names that cell).
    """
    import pandas as pd

    text = _read_text(path, what, example) if text is None else text
    head = list(csv.reader(io.StringIO("\n".join(text.splitlines()[:n_head]))))
    kw: dict[str, Any] = (dict(dtype=str, keep_default_na=False) if as_text
                          else dict(na_values=[""], keep_default_na=False))
    try:
        body = pd.read_csv(io.StringIO(text), header=None, skiprows=n_head,
                           skip_blank_lines=True, **kw)
    except pd.errors.EmptyDataError:
        body = pd.DataFrame()
    except pd.errors.ParserError as err:
        raise ConfigError(f"{path}: not a {what} ({str(err).splitlines()[0]}); expected "
                          f"{example}") from None
    return head, body


def read_position_csv(path: str | Path, *, t: str = "t", x: str = "x", y: str = "y",
                      frame_rate: float | None = None) -> tuple[np.ndarray, np.ndarray,
                                                                np.ndarray]:
    """A plain CSV of positions: a header with columns ``t``, ``x``, ``y`` (names configurable).

    Without a ``t`` column, ``frame_rate`` gives the times (row k at k / frame_rate).

    Returns
    -------
    t, x, y : ndarray
        Seconds and the file's position units; a missing x or y is NaN.
    """
    path = Path(path)
    example = f"a CSV with a header naming columns {t}, {x}, {y} (e.g. 't,x,y')"
    rows, body = _csv_table(path, "position CSV", example, as_text=False)
    if not rows:
        raise ConfigError(f"{path}: empty; expected {example}")
    header = [h.strip() for h in rows[0]]
    if header and header[0].lower() == "scorer":
        raise ConfigError(f"{path}: a DeepLabCut CSV, not a plain position CSV; expected "
                          '[tracking] format = "dlc" (or format = "dlc" in its [[sessions]])')
    need = [x, y] + ([t] if frame_rate is None and t not in header else [])
    for name in need:
        if name not in header:
            hint = (" or give [tracking] frame_rate" if name == t else "")
            raise ConfigError(f"{path}: missing column '{name}'{hint}; expected {example}, got "
                              f"columns {', '.join(header) or 'none'}")
    def col(name: str) -> np.ndarray:
        k = header.index(name)
        values = body[k] if k in body.columns else [""] * len(body)
        return _float_column(path, name, values, 2)

    xs, ys = col(x), col(y)
    ts = col(t) if t in header else np.arange(len(body)) / float(frame_rate)
    return ts, xs, ys


def read_dlc_csv(path: str | Path, *, keypoint: str = "", individual: str = "",
                 frame_rate: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """A DeepLabCut CSV: ``scorer`` / (``individuals``) / ``bodyparts`` / ``coords`` header rows.

    Returns
    -------
    t, x, y, likelihood : ndarray
        Frame k at k / ``frame_rate`` s (DeepLabCut stores no times); pixels.
    """
    path = Path(path)
    example = ("a DeepLabCut CSV (header rows scorer, bodyparts, coords; columns x, y, "
               "likelihood per keypoint)")
    text = _read_text(path, "DeepLabCut CSV", example)
    rows = list(csv.reader(io.StringIO("\n".join(text.splitlines()[:4]))))
    if len(rows) < 4 or not rows[0] or rows[0][0].strip().lower() != "scorer":
        raise ConfigError(f"{path}: not a DeepLabCut CSV (its first cell is not 'scorer'); "
                          f"expected {example}")
    labels = {r[0].strip().lower(): [c.strip() for c in r] for r in rows[:4] if r}
    n_header = 4 if "individuals" in labels else 3
    if "bodyparts" not in labels or "coords" not in labels:
        raise ConfigError(f"{path}: missing header row 'bodyparts' or 'coords'; expected "
                          f"{example}")
    parts, coords = labels["bodyparts"], labels["coords"]
    inds = labels.get("individuals", [""] * len(parts))
    names = list(dict.fromkeys(p for p in parts[1:] if p))
    keypoint = _keypoint(path, names, keypoint, field="bodyparts", noun="keypoint")

    def column(coord: str) -> int:
        for k in range(1, len(parts)):
            if parts[k] == keypoint and coords[k] == coord and \
                    (not individual or inds[k] == individual):
                return k
        raise ConfigError(f"{path}: missing column {coord!r} of keypoint {keypoint!r}"
                          f"{' of ' + individual if individual else ''}; expected {example}")

    _, body = _csv_table(path, "DeepLabCut CSV", example, n_head=n_header, text=text,
                         as_text=False)
    out = []
    for coord in ("x", "y", "likelihood"):
        k = column(coord)
        values = body[k] if k in body.columns else [""] * len(body)
        out.append(_float_column(path, f"{keypoint}.{coord}", values, n_header + 1))
    ts = np.arange(len(body)) / float(frame_rate)
    return ts, out[0], out[1], out[2]


def _keypoint(path: Path, names: Sequence[str], keypoint: str, *, field: str,
              noun: str) -> str:
    """The pose file's keypoint to track: the one named, or the file's only one."""
    if not keypoint:
        if len(names) != 1:
            raise ConfigError(f"{path}: {len(names)} {noun}s ({', '.join(names)}); expected "
                              '[tracking] keypoint naming one (e.g. keypoint = "head")')
        return names[0]
    if keypoint not in names:
        if not names:
            raise ConfigError(f"{path}: {field}: no {noun} at all; expected a file with the "
                              f"{noun} {keypoint!r}")
        raise ConfigError(f"{path}: {field}: no {noun} {keypoint!r}; expected one of "
                          f"{', '.join(names)} (e.g. keypoint = \"{names[0]}\")")
    return keypoint


def read_sleap(path: str | Path, *, keypoint: str = "", track: int = 0,
               frame_rate: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """A SLEAP analysis HDF5 file (``tracks`` (tracks, 2, nodes, frames), ``node_names``).

    Read with h5py (arrays only, nothing unpickled). Returns ``t, x, y, score`` (pixels).
    """
    path = Path(path)
    try:
        import h5py
    except ImportError:
        raise ConfigError(f"{path}: reading SLEAP files needs h5py (pip install h5py)") from None
    try:
        with h5py.File(path, "r") as f:
            if "tracks" not in f or "node_names" not in f:
                raise ConfigError(f"{path}: not a SLEAP analysis file (no 'tracks' or "
                                  "'node_names' dataset); expected the file written by "
                                  "`sleap-convert --format analysis`")
            names = [n.decode() if isinstance(n, bytes) else str(n) for n in f["node_names"][()]]
            tracks = np.asarray(f["tracks"][()], float)
            scores = (np.asarray(f["point_scores"][()], float) if "point_scores" in f
                      else np.ones((tracks.shape[0], tracks.shape[2], tracks.shape[3])))
    except OSError as err:
        raise ConfigError(f"{path}: cannot be read as HDF5 ({err}); expected a SLEAP analysis "
                          "file") from None
    keypoint = _keypoint(path, names, keypoint, field="node_names", noun="node")
    if not 0 <= track < tracks.shape[0]:
        raise ConfigError(f"{path}: no track {track}; expected 0 … {tracks.shape[0] - 1}")
    k = names.index(keypoint)
    x, y = tracks[track, 0, k], tracks[track, 1, k]
    return np.arange(x.size) / float(frame_rate), x, y, scores[track, k]


def read_nwb(path: str | Path, *, spatial_series: str = "") -> dict[str, Any]:
    """Position and trials of an NWB file, through pynwb (the optional extra ``nwb``).

    Returns
    -------
    dict
        ``t`` (s), ``x``, ``y`` (cm), ``trials`` (dict of column → list; ``start_time`` and
        ``stop_time`` renamed ``start`` and ``stop``), ``subject_id``.
    """
    path = Path(path)
    try:
        import pynwb
    except ImportError:
        raise ConfigError(f"{path}: reading NWB needs pynwb: pip install 'hcvstr[nwb]'") from None
    try:
        io_ = pynwb.NWBHDF5IO(str(path), "r")
    except Exception as err:  # h5py/hdmf raise several types for a non-NWB file
        raise ConfigError(f"{path}: cannot be read as NWB ({type(err).__name__}); expected an "
                          "NWB file with processing/behavior/Position") from None
    with io_:
        try:
            nwb = io_.read()
        except Exception as err:
            raise ConfigError(f"{path}: cannot be read as NWB ({type(err).__name__}: {err})"
                              ) from None
        behavior = nwb.processing.get("behavior")
        pos = behavior.data_interfaces.get("Position") if behavior is not None else None
        if pos is None:
            raise ConfigError(f"{path}: no processing['behavior']['Position']; expected an NWB "
                              "file whose position is a Position of SpatialSeries")
        series = dict(pos.spatial_series)
        if not series:
            raise ConfigError(f"{path}: Position holds no SpatialSeries")
        name = spatial_series or (next(iter(series)) if len(series) == 1 else "")
        if name not in series:
            raise ConfigError(f"{path}: Position: expected [tracking] spatial_series naming one "
                              f"of {', '.join(series)}")
        s = series[name]
        data = np.asarray(s.data[()], float) * float(s.conversion or 1.0)
        if s.timestamps is not None:
            t = np.asarray(s.timestamps[()], float)
        else:
            t = float(s.starting_time or 0.0) + np.arange(len(data)) / float(s.rate)
        unit = str(s.unit or "meters").lower()
        scale = {"meters": 100.0, "meter": 100.0, "m": 100.0, "cm": 1.0,
                 "centimeters": 1.0}.get(unit)
        if scale is None:
            raise ConfigError(f"{path}: SpatialSeries {name!r}: unit {unit!r}; expected meters "
                              "or cm")
        if nwb.trials is None:
            raise ConfigError(f"{path}: no trials table; expected NWB trials with start_time, "
                              "stop_time and goal columns")
        trials = {c: list(nwb.trials[c][:]) for c in nwb.trials.colnames}
        trials["start"] = list(np.asarray(nwb.trials["start_time"][:], float))
        trials["stop"] = list(np.asarray(nwb.trials["stop_time"][:], float))
        subject = nwb.subject.subject_id if nwb.subject is not None else ""
    trials = {k: [v.decode() if isinstance(v, bytes) else v for v in vals]
              for k, vals in trials.items()}
    return {"t": t, "x": data[:, 0] * scale, "y": data[:, 1] * scale, "trials": trials,
            "subject_id": subject or ""}


def read_trials_csv(path: str | Path) -> dict[str, list[str]]:
    """A trial table CSV: a header, one row per trial (columns as text)."""
    path = Path(path)
    example = "a CSV with a header such as 'start,stop,goal,choice,phase', one row per trial"
    rows, body = _csv_table(path, "trial table CSV", example)
    if not rows:
        raise ConfigError(f"{path}: empty; expected {example}")
    header = [h.strip() for h in rows[0]]
    return {h: ([str(v).strip() for v in body[k]] if k in body.columns else [""] * len(body))
            for k, h in enumerate(header)}


# ----------------------------------------------------------------------------------------------
# Building the dataset
# ----------------------------------------------------------------------------------------------

def _sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def _interpolate(t: np.ndarray, v: np.ndarray) -> np.ndarray:
    ok = np.isfinite(v)
    if ok.all() or not ok.any():
        return v
    return np.interp(t, t[ok], v[ok])


def _positions(sf: SessionFile, s: Session, nwb: dict[str, Any] | None = None
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict | None]:
    """Times, positions (cm), interpolated-sample flags and the NWB trials (if NWB)."""
    tr, src = sf.tracking, str(s.tracking)
    nwb_trials = None
    need_rate = s.format in ("dlc", "sleap")
    if need_rate and tr.frame_rate is None:
        raise ConfigError(f"{sf.source}: tracking.frame_rate: {src} ({s.format}) has no times; "
                          "expected the camera's frame rate (e.g. [tracking] frame_rate = 30)")
    conf = None
    if s.format == "csv":
        t, x, y = read_position_csv(s.tracking, t=tr.t, x=tr.x, y=tr.y,
                                    frame_rate=tr.frame_rate)
    elif s.format == "dlc":
        t, x, y, conf = read_dlc_csv(s.tracking, keypoint=s.keypoint, individual=tr.individual,
                                     frame_rate=float(tr.frame_rate))
    elif s.format == "sleap":
        t, x, y, conf = read_sleap(s.tracking, keypoint=s.keypoint, track=tr.track,
                                   frame_rate=float(tr.frame_rate))
    else:
        d = nwb if nwb is not None else read_nwb(s.tracking, spatial_series=tr.spatial_series)
        t, x, y, nwb_trials = d["t"], d["x"], d["y"], d["trials"]
    if t.size < 4:
        raise ConfigError(f"{src}: {t.size} samples; expected a tracking file with samples")
    if not np.all(np.diff(t) > 0):
        raise ConfigError(f"{src}: times do not increase; expected one sample per row in time "
                          "order")
    if s.format != "nwb":
        if tr.units == "px":
            x, y = x / float(tr.px_per_cm), y / float(tr.px_per_cm)
        elif tr.units == "m":
            x, y = x * 100.0, y * 100.0
    bad = ~(np.isfinite(x) & np.isfinite(y))
    if conf is not None:
        bad |= ~(conf >= tr.min_likelihood)
    if bad.all():
        raise ConfigError(f"{src}: no sample passes tracking.min_likelihood = "
                          f"{tr.min_likelihood}; expected a lower cut or another keypoint")
    x, y = np.where(bad, np.nan, x), np.where(bad, np.nan, y)
    return t, _interpolate(t, x), _interpolate(t, y), bad, nwb_trials


def _scale_polygon(sf: SessionFile, poly: np.ndarray, s: Session) -> np.ndarray:
    """A zone polygon in cm (zones are in the data's coordinates).

    NWB positions carry their own unit (converted to cm by :func:`read_nwb`), so for an NWB
    session ``[tracking] units`` states only the zones' unit: cm (the default) or m, the unit
    an NWB ``SpatialSeries`` is usually in (an export of a simulated run is).
    """
    if sf.tracking.units == "cm":
        return poly
    if sf.tracking.units == "m":
        return poly * 100.0
    return poly / float(sf.tracking.px_per_cm)


def import_sessions(path_or_mapping: str | Path | Mapping[str, Any], *,
                    base: str | Path | None = None) -> xr.Dataset:
    """Import tracked sessions into a dataset of the hcvstr contract (``source = "tracking"``).

    Parameters
    ----------
    path_or_mapping : str, Path or mapping
        A session file (TOML) or its content as a dict (``docs/real-data.md``).
    base : str or Path, optional
        Folder that the data paths are relative to (default: the session file's folder).

    Returns
    -------
    xarray.Dataset
        Per ``subject`` × ``episode`` (trial): ``goal``, ``choice``, ``correct``,
        ``reached_goal``, ``path_length`` (cm), ``trial_start``/``trial_stop`` (s),
        ``session`` (index of the subject's session), ``trial_present`` (false where a subject
        has fewer trials than the longest), ``cp_enter``/``cp_exit`` (the first choice-point
        pass, s) and ``idphi_tracked`` (rad); model-only variables as NaN (their ``comment``
        says so); the tracked samples on ``sample``: ``track_subject``, ``track_session``,
        ``track_t`` (s), ``track_x``, ``track_y`` (cm), ``track_in_zone``, ``track_arm``
        (index into the ``arm_names`` attribute, −1 outside every arm), ``track_interpolated``.

    Raises
    ------
    ConfigError
        For any problem of the session file or a data file (one line).

    Examples
    --------
    >>> ds = import_sessions("sessions.toml")  # doctest: +SKIP
    >>> ds.attrs["source"]  # doctest: +SKIP
    'tracking'
    """
    sf = load_session_file(path_or_mapping, base=base)
    nwb_data: dict[int, dict[str, Any]] = {}
    sessions = []
    for i, s in enumerate(sf.sessions):
        if s.format == "nwb":
            d = nwb_data[i] = read_nwb(s.tracking, spatial_series=sf.tracking.spatial_series)
            s = _nwb_identity(sf, s, i, d)
        sessions.append(s)
    sf = replace(sf, sessions=tuple(sessions))
    subjects = list(dict.fromkeys(s.subject for s in sf.sessions))
    info: dict[str, tuple[str, str]] = {}
    for s in sf.sessions:
        if s.subject in info and info[s.subject] != (s.group, s.lesion):
            raise ConfigError(f"{sf.source}: sessions of subject {s.subject!r} name two groups "
                              f"or lesions ({info[s.subject]} and {(s.group, s.lesion)}); "
                              "expected one group and lesion per subject")
        info[s.subject] = (s.group, s.lesion)
    order = sorted(range(len(subjects)), key=lambda i: (_group_rank(sf, info[subjects[i]][0]),
                                                         i))
    subjects = [subjects[i] for i in order]
    arm_names = list(sf.arm_zones)
    p = sf.params
    per_subject: dict[str, list[dict]] = {s: [] for s in subjects}
    samples: list[dict[str, np.ndarray]] = []
    files: list[dict[str, str]] = []
    for i, s in enumerate(sf.sessions):
        si = subjects.index(s.subject)
        sess_index = sum(1 for r in per_subject[s.subject] if r["first"])
        t, x, y, interp, nwb_trials = _positions(sf, s, nwb_data.get(i))
        files.append({"file": str(s.tracking), "sha256": _sha256(s.tracking), "kind": s.format,
                      "subject": s.subject, "session": s.name})
        if s.trials is not None:
            trials = read_trials_csv(s.trials)
            tsrc = str(s.trials)
            files.append({"file": tsrc, "sha256": _sha256(s.trials), "kind": "trials",
                          "subject": s.subject, "session": s.name})
        else:
            trials, tsrc = nwb_trials or {}, str(s.tracking)
        cp = _scale_polygon(sf, sf.choice_point, s)
        in_zone = point_in_polygon(x, y, cp)
        arm = np.full(t.size, -1)
        for k, name in enumerate(arm_names):
            inside = point_in_polygon(x, y, _scale_polygon(sf, sf.arm_zones[name], s))
            arm[(arm < 0) & inside] = k
        if sf.arena is not None:
            arena = _scale_polygon(sf, sf.arena, s)
            outside = ~point_in_polygon(x, y, _grown(arena)) & ~interp
            if outside.mean() > 0.05:
                raise ConfigError(f"{s.tracking}: {outside.mean():.0%} of the samples lie "
                                  "outside zones.arena; expected positions in the zones' "
                                  "coordinates (check [tracking] units and px_per_cm)")
        rows = _trial_rows(sf, s, trials, tsrc, t, x, y, in_zone, arm, arm_names, p)
        if rows:
            rows[0]["first"] = True
        for r in rows:
            r["session"] = sess_index
        per_subject[s.subject].extend(rows)
        samples.append({"subject": np.full(t.size, si), "session": np.full(t.size, sess_index),
                        "t": t, "x": x, "y": y, "in_zone": in_zone, "arm": arm,
                        "interpolated": interp})
    return _dataset(sf, subjects, info, per_subject, samples, files, arm_names)


def _nwb_identity(sf: SessionFile, s: Session, i: int, d: Mapping[str, Any]) -> Session:
    """Subject, group and lesion of an NWB session the session file leaves out, from the file.

    The subject is ``Subject.subject_id``; the group and lesion the trials table's ``group`` and
    ``lesion`` columns (one value for the whole file; lesion ``none`` without the column).
    """
    def one(column: str) -> str:
        values = {str(v) for v in d["trials"].get(column, [])}
        if len(values) > 1:
            raise ConfigError(f"{s.tracking}: trials column '{column}' holds {len(values)} values "
                              f"({', '.join(sorted(values))}); expected one per file, or "
                              f"sessions[{i}].{column} in {sf.source}")
        return values.pop() if values else ""

    subject = s.subject or str(d.get("subject_id", ""))
    group = s.group or one("group")
    lesion = s.lesion or one("lesion") or "none"
    for key, value, ex in (("subject", subject, 'subject = "r1"'),
                           ("group", group, 'group = "sham"')):
        if not value:
            raise ConfigError(f"{sf.source}: sessions[{i}]: missing key '{key}' and {s.tracking} "
                              f"does not name it; expected e.g. {ex}")
    return replace(s, subject=subject, group=group, lesion=lesion)


def _group_rank(sf: SessionFile, group: str) -> int:
    groups = list(dict.fromkeys(s.group for s in sf.sessions))
    return groups.index(group)


def _trial_rows(sf: SessionFile, s: Session, trials: Mapping[str, list], tsrc: str,
                t: np.ndarray, x: np.ndarray, y: np.ndarray, in_zone: np.ndarray,
                arm: np.ndarray, arm_names: list[str], p: vte.IdPhiParams) -> list[dict]:
    cols = sf.columns
    for key in ("start", "stop", "goal"):
        if cols[key] not in trials:
            raise ConfigError(f"{tsrc}: missing column '{cols[key]}' (the trial {key}); expected "
                              f"a trial table with columns {cols['start']}, {cols['stop']}, "
                              f"{cols['goal']} (names set by [columns] in {sf.source})")
    n = len(trials[cols["start"]])
    start = _float_column(Path(tsrc), cols["start"], [str(v) for v in trials[cols["start"]]], 2)
    stop = _float_column(Path(tsrc), cols["stop"], [str(v) for v in trials[cols["stop"]]], 2)
    place_of = {**{q: q for q in sf.places}, **sf.arms}
    half = 0.5 * float(np.median(np.diff(t)))        # times rounded in a trial table
    for k in range(n):
        row_no = k + 2 if s.trials is not None else k
        if not (t[0] - half <= start[k] < stop[k] <= t[-1] + half):
            raise ConfigError(f"{tsrc}: row {row_no}: trial {start[k]:g}–{stop[k]:g} s lies "
                              f"outside the tracked time {t[0]:g}–{t[-1]:g} s of {s.tracking} "
                              "(or stop <= start); expected trial times on the tracking's "
                              "clock")
    values, enter, leave = vte.idphi_trials(t, x, y, in_zone, arm >= 0, start, stop, p)
    lo = np.searchsorted(t, start - 1e-9, side="left")
    hi = np.searchsorted(t, stop + 1e-9, side="right")
    rows = []
    for k in range(n):
        row_no = k + 2 if s.trials is not None else k
        goal = _place(trials[cols["goal"]][k], place_of, tsrc, row_no, cols["goal"], sf)
        w = slice(int(lo[k]), int(hi[k]))
        xw, yw, zw, aw = x[w], y[w], in_zone[w], arm[w]
        value, t_in, t_out = values[k], enter[k], leave[k]
        if cols["choice"] in trials and str(trials[cols["choice"]][k]).strip() != "":
            choice = _place(trials[cols["choice"]][k], place_of, tsrc, row_no, cols["choice"], sf)
        else:
            choice = _choice_from_path(zw, aw, arm_names, sf.arms)
        if cols["phase"] in trials:
            phase = str(trials[cols["phase"]][k]).strip() or s.phase or "session"
        else:
            phase = s.phase or "session"
        if cols["rewarded"] in trials:
            rewarded = str(trials[cols["rewarded"]][k]).strip().lower() in ("1", "true", "yes")
        else:
            rewarded = choice == goal
        steps = np.hypot(np.diff(xw), np.diff(yw))
        rows.append({"goal": goal, "choice": choice, "phase": phase, "start": start[k],
                     "stop": stop[k], "cp_enter": t_in, "cp_exit": t_out, "idphi": value,
                     "rewarded": rewarded, "path_length": float(steps.sum()), "first": False})
    return rows


def _place(value: Any, place_of: Mapping[str, str], src: str, row: int, col: str,
           sf: SessionFile) -> str:
    v = str(value).strip()
    if v not in place_of:
        listing = ", ".join(repr(q) for q in place_of)
        raise ConfigError(f"{src}: row {row}: column '{col}': {v!r} is no arm of the session "
                          f"file and no named place of protocol {sf.protocol_name!r}; expected "
                          f"one of {listing}")
    return place_of[v]


def _choice_from_path(in_zone: np.ndarray, arm: np.ndarray, arm_names: list[str],
                      arms: Mapping[str, str]) -> str:
    """The first arm entered after the choice point (``""`` if none)."""
    inside = np.nonzero(in_zone)[0]
    after = arm[inside[0]:] if inside.size else arm
    entered = after[after >= 0]
    return arms[arm_names[int(entered[0])]] if entered.size else ""


_MODEL_ONLY = ("steps", "total_reward", "collisions", "sweep_depth_mean", "certainty_mean",
               "deliberation_fraction", "vte_count")
_MODEL_ONLY_NOTE = "model only: NaN on tracked data (no internal state is recorded in a rat)"


def _dataset(sf: SessionFile, subjects: list[str], info: Mapping[str, tuple[str, str]],
             per_subject: Mapping[str, list[dict]], samples: list[dict], files: list[dict],
             arm_names: list[str]) -> xr.Dataset:
    n_s = len(subjects)
    n_e = max(len(r) for r in per_subject.values())
    if n_e == 0:
        raise ConfigError(f"{sf.source}: no trials in any session; expected trial tables with "
                          "one row per trial")
    phases = [""] * n_e
    for subj in subjects:
        for e, r in enumerate(per_subject[subj]):
            if phases[e] == "":
                phases[e] = r["phase"]
            elif phases[e] != r["phase"]:
                raise ConfigError(f"{sf.source}: trial {e} is phase {phases[e]!r} for one "
                                  f"subject and {r['phase']!r} for {subj!r}; expected the "
                                  "same phase at each trial index for every subject (the "
                                  "dataset's phase is per episode)")
    dims = ("subject", "episode")

    def grid(key: str, fill, dtype) -> np.ndarray:
        out = np.full((n_s, n_e), fill, dtype=dtype)
        for i, subj in enumerate(subjects):
            for e, r in enumerate(per_subject[subj]):
                out[i, e] = r[key]
        return out

    present = np.zeros((n_s, n_e), bool)
    for i, subj in enumerate(subjects):
        present[i, :len(per_subject[subj])] = True
    goal = grid("goal", "", object)
    choice = grid("choice", "", object)
    nan = np.full((n_s, n_e), np.nan)
    data_vars: dict[str, Any] = {
        "choice": (dims, choice, {"long_name": "first arm entered (a named place)"}),
        "correct": (dims, (choice == goal) & present, {"long_name": "choice == goal",
                                                       "units": "1"}),
        "reached_goal": (dims, grid("rewarded", False, bool),
                         {"long_name": "rewarded (trial table 'rewarded', else correct)",
                          "units": "1"}),
        "path_length": (dims, grid("path_length", np.nan, float),
                        {"long_name": "length of the tracked path of the trial", "units": "cm"}),
        "trial_start": (dims, grid("start", np.nan, float),
                        {"long_name": "trial start on the session's clock", "units": "s"}),
        "trial_stop": (dims, grid("stop", np.nan, float),
                       {"long_name": "trial stop on the session's clock", "units": "s"}),
        "session": (dims, grid("session", -1, np.int64),
                    {"long_name": "index of the subject's session (-1: no trial)",
                     "units": "1"}),
        "trial_present": (dims, present, {"long_name": "the subject has this trial",
                                          "units": "1"}),
        "cp_enter": (dims, grid("cp_enter", np.nan, float),
                     {"long_name": "start of the first choice-point pass", "units": "s"}),
        "cp_exit": (dims, grid("cp_exit", np.nan, float),
                    {"long_name": "end of the first choice-point pass", "units": "s"}),
        "idphi_tracked": (dims, grid("idphi", np.nan, float),
                          {"long_name": "IdPhi of the first choice-point pass at import",
                           "units": "rad" if sf.params.integrate else "rad s-1"}),
        "context": (dims, np.zeros((n_s, n_e), np.int64), {"long_name": "cue context",
                                                           "units": "1"}),
        "start": (dims, np.full((n_s, n_e), "S", dtype=object), {"long_name": "start place"}),
    }
    for name in _MODEL_ONLY:
        data_vars[name] = (dims, nan.copy(), {"long_name": name.replace("_", " "), "units": "1",
                                              "comment": _MODEL_ONLY_NOTE})
    for name, dtype in (("subject", np.int64), ("episode", np.int64), ("step", np.int64),
                        ("x", np.int64), ("y", np.int64), ("depth", np.int64),
                        ("certainty_first", float), ("certainty", float), ("vte", bool),
                        ("action", np.int64)):
        data_vars[f"event_{name}"] = ("event", np.zeros(0, dtype), {
            "long_name": f"event {name}", "comment": "model only: no events in tracked data",
            **({} if dtype is bool else {"units": "1"})})
    cat = {k: np.concatenate([s[k] for s in samples]) for k in samples[0]}
    data_vars.update({
        "track_subject": ("sample", cat["subject"].astype(np.int64),
                          {"long_name": "subject of the sample", "units": "1"}),
        "track_session": ("sample", cat["session"].astype(np.int64),
                          {"long_name": "session of the sample (index within the subject)",
                           "units": "1"}),
        "track_t": ("sample", cat["t"], {"long_name": "time on the session's clock",
                                         "units": "s"}),
        "track_x": ("sample", cat["x"], {"long_name": "tracked x position", "units": "cm"}),
        "track_y": ("sample", cat["y"], {"long_name": "tracked y position", "units": "cm"}),
        "track_in_zone": ("sample", cat["in_zone"], {"long_name": "inside the choice-point "
                                                                  "zone", "units": "1"}),
        "track_arm": ("sample", cat["arm"].astype(np.int64),
                      {"long_name": "arm zone of the sample (index into arm_names; -1: none)",
                       "units": "1"}),
        "track_interpolated": ("sample", cat["interpolated"],
                               {"long_name": "position interpolated (missing or below the "
                                             "confidence cut)", "units": "1"}),
    })
    coords = {
        "subject": ("subject", np.arange(n_s)),
        "group": ("subject", np.array([info[s][0] for s in subjects], dtype=object)),
        "subject_in_group": ("subject", index_within([info[s][0] for s in subjects])),
        "algorithm": ("subject", np.array(["rat"] * n_s, dtype=object)),
        "lesion": ("subject", np.array([info[s][1] for s in subjects], dtype=object)),
        "subject_id": ("subject", np.array(subjects, dtype=object)),
        "episode": ("episode", np.arange(n_e)),
        "phase": ("episode", np.array(phases, dtype=object)),
        "goal": (dims, goal),
    }
    ds = xr.Dataset(data_vars, coords=coords)
    created = datetime.now(timezone.utc).isoformat(timespec="seconds")
    tr = sf.tracking
    attrs = {
        "Conventions": "CF-1.11",
        "source": SOURCE,
        "title": sf.description or f"tracked rats imported from {sf.source}",
        "protocol": sf.protocol_text, "protocol_name": sf.protocol_name,
        "protocol_file": sf.protocol_file, "hcvstr_version": __version__, "created": created,
        "history": f"{created} hcvstr {__version__}: imported {sf.source}",
        "session_file": sf.source, "session_file_text": sf.text,
        "source_files": json.dumps(files),
        "arm_names": json.dumps(arm_names), "arm_places": json.dumps(sf.arms),
        "choice_point_zone": json.dumps(sf.choice_point.tolist()),
        "arm_zones": json.dumps({k: v.tolist() for k, v in sf.arm_zones.items()}),
        "tracking_units": tr.units, "tracking_px_per_cm": tr.px_per_cm or 0.0,
        "tracking_frame_rate": tr.frame_rate or 0.0, "tracking_keypoint": tr.keypoint,
        "tracking_min_likelihood": tr.min_likelihood,
        "model_only_variables": " ".join(_MODEL_ONLY),
        **vte.params_attrs(sf.params),
    }
    ds.attrs.update(attrs)
    return ds
