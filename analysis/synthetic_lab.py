"""A synthetic lab: tracked rats on a plus maze, written as a lab's files, with planted head scans.

For the tests, the examples and trying ``hcvstr import`` without real data (no public rat file can
be fetched from every machine). :func:`make_lab_sessions` simulates a Bett et al. (2012) serial
spatial reversal on a plus maze in cm — a stem (the start) and three goal arms named as the places
``W``, ``N``, ``E`` of the shipped protocol ``bett2012_spatial_reversal`` — and writes, per rat,
one session: its head positions at a frame rate (continuous paths with tracking noise) and its
trial table, as plain CSV, DeepLabCut CSV (pixels, likelihoods, a second keypoint, occasional
low-confidence outliers) or NWB (pynwb, the optional extra ``nwb``), plus the session file that
describes them.

On a trial with a **head scan** the rat slows down in the choice-point zone and its head sweeps
from side to side (a sinusoid of known amplitude and frequency) before it turns into the arm it
chooses; other trials run straight through. Which trials scan is drawn from a per-group
probability before and after the trial on which the rat first finds the reward of a block
(``effects``): by default sham rats scan more before than after (Bett et al.'s sham result) and
lesioned rats as often before as after. The truth (which trials scanned) is returned.

Examples
--------
>>> path, truth = make_lab_sessions(tmp, n_per_group=2, n_trials=20, seed=1)  # doctest: +SKIP
>>> import_sessions(path).attrs["source"]  # doctest: +SKIP
'tracking'
"""

from __future__ import annotations

# basic
from collections.abc import Mapping, Sequence
from pathlib import Path

# framework
import numpy as np
import pandas as pd

__all__ = ["LAB_EFFECTS", "NO_EFFECT", "EFFECT_IN_BOTH", "ARMS", "make_lab_sessions",
           "lab_path"]

#: Plus-maze geometry (cm; x to the right, y down as in an image): the junction's centre, the arm
#: length from the centre, the corridor's half width.
CENTRE, ARM_CM, HALF_WIDTH = (60.0, 60.0), 50.0, 5.0
#: Each arm: its direction from the centre and the protocol's named place.
ARMS = {"west": ((-1.0, 0.0), "W"), "north": ((0.0, -1.0), "N"), "east": ((1.0, 0.0), "E")}

#: Per-group behaviour: ``scan_pre`` / ``scan_post``, probability of a head scan before / from
#: the discovery trial of a block; ``p_pre`` / ``p_post``, probability of a correct choice.
LAB_EFFECTS: dict[str, dict[str, float]] = {
    "sham": {"scan_pre": 0.65, "scan_post": 0.12, "p_pre": 0.3, "p_post": 0.9},
    "lesion": {"scan_pre": 0.5, "scan_post": 0.5, "p_pre": 0.15, "p_post": 0.65},
}
#: The planted VTE effect removed: sham rats scan as lesioned ones do (pre = post).
NO_EFFECT: dict[str, dict[str, float]] = {
    "sham": {**LAB_EFFECTS["sham"], "scan_pre": 0.5, "scan_post": 0.5},
    "lesion": dict(LAB_EFFECTS["lesion"]),
}
#: The effect planted in both groups: lesioned rats scan more before than after too.
EFFECT_IN_BOTH: dict[str, dict[str, float]] = {
    "sham": dict(LAB_EFFECTS["sham"]),
    "lesion": {**LAB_EFFECTS["lesion"], "scan_pre": 0.65, "scan_post": 0.12},
}


def lab_path(choice_arm: str, rng: np.random.Generator, *, frame_rate: float = 30.0,
             scan: bool = False, speed: float = 35.0, scan_amplitude: float = 3.5,
             scan_frequency: float = 1.0, scan_periods: int = 2,
             noise_cm: float = 0.15) -> tuple[np.ndarray, np.ndarray]:
    """One trial's head path: up the stem, through the junction, out to the end of an arm.

    With ``scan``, the rat crosses the last 10 cm before the centre slowly (over
    ``scan_periods`` / ``scan_frequency`` s) while its head sweeps sideways by
    ``scan_amplitude`` · sin(2π ``scan_frequency`` τ) cm.

    Returns
    -------
    x, y : ndarray
        Positions in cm at ``frame_rate`` (the first sample at the start of the stem).
    """
    cx, cy = CENTRE
    dt = 1.0 / frame_rate
    v = speed * rng.uniform(0.85, 1.15)
    # stem: from y = cy + ARM_CM - 2 to cy + 10 (straight), then the last 10 cm
    y0, y1 = cy + ARM_CM - 2.0, cy + 10.0
    n1 = max(2, int(round((y0 - y1) / v / dt)))
    xs = [np.full(n1, cx)]
    ys = [np.linspace(y0, y1, n1, endpoint=False)]
    if scan:
        dur = scan_periods / scan_frequency
        tau = np.arange(0.0, dur, dt)
        xs.append(cx + scan_amplitude * np.sin(2 * np.pi * scan_frequency * tau))
        ys.append(y1 - 10.0 * tau / dur)
    else:
        n2 = max(2, int(round(10.0 / v / dt)))
        xs.append(np.full(n2, cx))
        ys.append(np.linspace(y1, cy, n2, endpoint=False))
    (ux, uy), _ = ARMS[choice_arm]
    n3 = max(2, int(round((ARM_CM - 3.0) / v / dt)))
    d = np.linspace(0.0, ARM_CM - 3.0, n3)
    xs.append(cx + ux * d)
    ys.append(cy + uy * d)
    x, y = np.concatenate(xs), np.concatenate(ys)
    return x + rng.normal(0, noise_cm, x.size), y + rng.normal(0, noise_cm, y.size)


def _rat_trials(group_fx: Mapping[str, float], n_trials: int, rng: np.random.Generator,
                goals: Sequence[str], criterion: int) -> pd.DataFrame:
    """Goals, choices and scans of one rat's serial reversal."""
    places = [p for _, (_, p) in ARMS.items()]
    k, run, found = 0, 0, False
    rows = []
    for trial in range(n_trials):
        goal = goals[k % len(goals)]
        p = group_fx["p_post"] if found else group_fx["p_pre"]
        correct = rng.random() < p
        choice = goal if correct else [q for q in places if q != goal][rng.integers(2)]
        found = found or correct          # the discovery trial is "post"
        scan = rng.random() < (group_fx["scan_post"] if found else group_fx["scan_pre"])
        rows.append({"trial": trial, "goal": goal, "choice": choice, "scan": bool(scan),
                     "trial_type": "post" if found else "pre"})
        run = run + 1 if correct else 0
        if run >= criterion:
            k, run, found = k + 1, 0, False
    return pd.DataFrame(rows)


def make_lab_sessions(out_dir: str | Path, *, n_per_group: int = 10, n_trials: int = 150,
                      effects: Mapping[str, Mapping[str, float]] | None = None,
                      fmt: str = "csv", frame_rate: float = 30.0, px_per_cm: float = 4.0,
                      seed: int | None = 0, rng: np.random.Generator | None = None,
                      goals: Sequence[str] = ("W", "N", "E"),
                      criterion: int = 5) -> tuple[Path, pd.DataFrame]:
    """Write a synthetic lab cohort's files and their session file.

    Parameters
    ----------
    out_dir : str or Path
        Folder to write into (created).
    n_per_group : int, default=10
        Rats per group (groups ``sham`` and ``lesion``, one session each).
    n_trials : int, default=150
        Trials per rat.
    effects : mapping, optional
        Per-group behaviour (:data:`LAB_EFFECTS`, the default; :data:`NO_EFFECT`,
        :data:`EFFECT_IN_BOTH`).
    fmt : {"csv", "dlc", "nwb"}, default="csv"
        Plain CSV (cm, with times), DeepLabCut CSV (pixels at ``px_per_cm``, no times; zones in
        pixels too) or NWB (needs pynwb).
    frame_rate : float, default=30.0
        Samples per second.
    px_per_cm : float, default=4.0
        DeepLabCut's scale.
    seed : int, optional
        Seed of the Generator when ``rng`` is not given.
    rng : numpy.random.Generator, optional
        The random source.
    goals : sequence of str, default=("W", "N", "E")
        The order in which the reward visits the arms (the protocol's).
    criterion : int, default=5
        Consecutive correct choices that move the reward (the protocol's).

    Returns
    -------
    session_file : Path
        ``out_dir / "sessions.toml"``.
    truth : pandas.DataFrame
        One row per rat × trial: ``subject``, ``group``, ``trial``, ``goal``, ``choice``,
        ``scan``, ``trial_type``.
    """
    if fmt not in ("csv", "dlc", "nwb"):
        raise ValueError(f"fmt: expected 'csv', 'dlc' or 'nwb', got {fmt!r}")
    rng = rng if rng is not None else np.random.default_rng(seed)
    # the file formats' own noise (DeepLabCut likelihoods and outliers) from a stream of its
    # own, so that the rats' behaviour is the same in every format for one seed
    file_rng = np.random.default_rng(rng.integers(2**62))
    fx = effects or LAB_EFFECTS
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    arm_of = {p: a for a, (_, p) in ARMS.items()}
    scale = px_per_cm if fmt == "dlc" else 1.0
    truth, blocks = [], []
    for group in ("sham", "lesion"):
        for i in range(n_per_group):
            subject = f"{group[0]}{i + 1:02d}"
            rat_rng = np.random.default_rng(rng.integers(2**62))   # one stream per rat
            tr = _rat_trials(fx[group], n_trials, rat_rng, goals, criterion)
            t_now, ts, xs, ys, starts, stops = 0.0, [], [], [], [], []
            for row in tr.itertuples():
                x, y = lab_path(arm_of[row.choice], rat_rng, frame_rate=frame_rate,
                                scan=row.scan)
                n_gap = int(frame_rate // 2)   # half a second still at the start between trials
                gx = np.full(n_gap, x[0]) + rat_rng.normal(0, 0.15, n_gap)
                gy = np.full(n_gap, y[0]) + rat_rng.normal(0, 0.15, n_gap)
                seg_x, seg_y = np.concatenate([gx, x]), np.concatenate([gy, y])
                t = t_now + np.arange(seg_x.size) / frame_rate
                starts.append(t[n_gap])
                stops.append(t[-1])
                ts.append(t)
                xs.append(seg_x)
                ys.append(seg_y)
                t_now = t[-1] + 1.0 / frame_rate
            t, x, y = np.concatenate(ts), np.concatenate(xs), np.concatenate(ys)
            trials = pd.DataFrame({"start": np.round(starts, 6), "stop": np.round(stops, 6),
                                   "goal": tr["goal"], "choice": tr["choice"],
                                   "phase": "serial-reversal"})
            tr.insert(0, "subject", subject)
            tr.insert(1, "group", group)
            truth.append(tr)
            blocks.append(_write(out, fmt, subject, group, t, x, y, trials, scale, file_rng))
    text = _session_toml(fmt, blocks, scale, frame_rate)
    path = out / "sessions.toml"
    path.write_text(text, encoding="utf-8")
    return path, pd.concat(truth, ignore_index=True)


def _write(out: Path, fmt: str, subject: str, group: str, t: np.ndarray, x: np.ndarray,
           y: np.ndarray, trials: pd.DataFrame, scale: float, rng: np.random.Generator) -> str:
    lesion = "none" if group == "sham" else "hippocampus"
    head = (f'[[sessions]]\nsubject = "{subject}"\ngroup = "{group}"\nlesion = "{lesion}"\n')
    if fmt == "csv":
        rows = (f"{a:.6f},{b:.4f},{c:.4f}" for a, b, c in zip(t.tolist(), x.tolist(),
                                                               y.tolist(), strict=True))
        (out / f"{subject}.csv").write_text("t,x,y\n" + "\n".join(rows) + "\n",
                                            encoding="utf-8")
        trials.to_csv(out / f"{subject}_trials.csv", index=False)
        return head + f'tracking = "{subject}.csv"\ntrials = "{subject}_trials.csv"\n'
    if fmt == "dlc":
        _write_dlc(out / f"{subject}DLC.csv", x * scale, y * scale, rng)
        trials.to_csv(out / f"{subject}_trials.csv", index=False)
        return head + f'tracking = "{subject}DLC.csv"\ntrials = "{subject}_trials.csv"\n'
    _write_nwb(out / f"{subject}.nwb", subject, group, lesion, t, x, y, trials)
    return head + f'tracking = "{subject}.nwb"\n'


def _write_dlc(path: Path, x: np.ndarray, y: np.ndarray, rng: np.random.Generator) -> None:
    """Keypoints ``head`` (the path) and ``tailbase`` (8 cm behind), likelihoods, outliers."""
    n = x.size
    like = rng.uniform(0.95, 1.0, n)
    bad = rng.random(n) < 0.02          # low-confidence frames with a wrong position
    like[bad] = rng.uniform(0.05, 0.5, bad.sum())
    hx, hy = x.copy(), y.copy()
    hx[bad] += rng.normal(0, 40, bad.sum())
    hy[bad] += rng.normal(0, 40, bad.sum())
    tail_like = rng.uniform(0.9, 1.0, n)
    scorer = "DLC_resnet50_synthetic_labshuffle1_100000"
    lines = [",".join(["scorer"] + [scorer] * 6),
             ",".join(["bodyparts"] + ["head"] * 3 + ["tailbase"] * 3),
             ",".join(["coords"] + ["x", "y", "likelihood"] * 2)]
    body = np.column_stack([hx, hy, like, x, y + 32.0, tail_like])
    for k in range(n):
        lines.append(f"{k}," + ",".join(f"{v:.4f}" for v in body[k]))
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")


def _write_nwb(path: Path, subject: str, group: str, lesion: str, t: np.ndarray, x: np.ndarray,
               y: np.ndarray, trials: pd.DataFrame) -> None:
    """One NWB file: Position → SpatialSeries (cm stored with conversion 0.01 to meters), trials."""
    from datetime import datetime, timezone

    from pynwb import NWBHDF5IO, NWBFile
    from pynwb.behavior import Position, SpatialSeries
    from pynwb.file import Subject

    nwb = NWBFile(session_description=f"synthetic serial reversal, rat {subject}",
                  identifier=f"hcvstr-synthetic-{subject}",
                  session_start_time=datetime(2026, 1, 1, tzinfo=timezone.utc),
                  experiment_description="hcvstr synthetic lab cohort",
                  lab="synthetic", institution="hcvstr")
    nwb.subject = Subject(subject_id=subject, species="Rattus norvegicus", sex="M",
                          age="P90D", description=f"group {group}; lesion {lesion}")
    behavior = nwb.create_processing_module("behavior", "head position")
    series = SpatialSeries(name="head", description="head position (x, y)",
                           data=np.column_stack([x, y]), timestamps=t,
                           reference_frame="top left of the arena, y down", unit="meters",
                           conversion=0.01)
    behavior.add(Position(spatial_series=series, name="Position"))
    for col in ("goal", "choice", "phase", "group", "lesion"):
        nwb.add_trial_column(name=col, description=f"trial {col}")
    for row in trials.itertuples():
        nwb.add_trial(start_time=float(row.start), stop_time=float(row.stop), goal=row.goal,
                      choice=row.choice, phase=row.phase, group=group, lesion=lesion)
    with NWBHDF5IO(str(path), "w") as io:
        io.write(nwb)


def _session_toml(fmt: str, blocks: list[str], scale: float, frame_rate: float) -> str:
    cx, cy = CENTRE
    h, a = HALF_WIDTH, ARM_CM

    def poly(points: list[tuple[float, float]]) -> str:
        return "[" + ", ".join(f"[{px * scale:g}, {py * scale:g}]" for px, py in points) + "]"

    cp = [(cx - 10, cy - 10), (cx + 10, cy - 10), (cx + 10, cy + 10), (cx - 10, cy + 10)]
    zones = {
        "west": [(cx - a - 5, cy - h), (cx - 10, cy - h), (cx - 10, cy + h), (cx - a - 5, cy + h)],
        "north": [(cx - h, cy - a - 5), (cx + h, cy - a - 5), (cx + h, cy - 10), (cx - h, cy - 10)],
        "east": [(cx + 10, cy - h), (cx + a + 5, cy - h), (cx + a + 5, cy + h), (cx + 10, cy + h)],
    }
    arena = [(0, 0), (2 * cx, 0), (2 * cx, 2 * cy), (0, 2 * cy)]
    tracking = {"csv": 'units = "cm"\n',
                "dlc": (f'format = "dlc"\nunits = "px"\npx_per_cm = {scale:g}\n'
                        f'frame_rate = {frame_rate:g}\nkeypoint = "head"\n'
                        'min_likelihood = 0.9\n'),
                "nwb": 'format = "nwb"\n'}[fmt]
    lines = ["# A synthetic lab cohort (hcvstr.analysis.synthetic_lab): serial spatial reversal",
             'protocol = "bett2012_spatial_reversal"',
             'description = "synthetic tracked rats, sham vs lesion, planted head scans"',
             "", "[tracking]", tracking.rstrip(), "",
             "[zones]", f"arena = {poly(arena)}", f"choice_point = {poly(cp)}", "",
             "[zones.arms]"]
    lines += [f"{k} = {poly(v)}" for k, v in zones.items()]
    lines += ["", "[arms]"] + [f'{k} = "{p}"' for k, (_, p) in ARMS.items()] + [""]
    return "\n".join(lines) + "\n" + "\n".join(blocks)
