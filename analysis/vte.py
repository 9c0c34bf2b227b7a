"""Behavioural VTE on paths: IdPhi and zIdPhi, one definition for tracked rats and model rats.

The Redish lab's pipeline (Papale et al. 2012; Mugan, Hoffman & Redish 2024, STAR Methods; the
reference code ``zIdPhi.m`` and ``dxdt.m``), on positions in cm sampled at a regular frame rate:

1. **velocity** by the adaptive-window estimator of :func:`dxdt` (after Janabi-Sharifi, Hayward &
   Chen 2000): for each sample the backward window of 3 … ⌈``window_s`` / Δt⌉ samples whose line
   through the sample leaves the smallest mean squared residual, then a boxcar of
   ⌈``smooth_s`` / Δt⌉ samples;
2. **heading** Φ = atan2(ẏ, ẋ), unwrapped, and dΦ/dt by the same estimator;
3. **IdPhi** of a trial = Σ |dΦ/dt| · Δt over the samples of its choice-point pass
   (:func:`choice_pass`) whose speed is at least ``min_speed`` (the speed gate: the heading of a
   still rat is tracking jitter); in radians, the time integral of the absolute angular
   velocity. ``zIdPhi.m`` sums the rate samples without Δt (``integrate=False`` here), so its raw
   values are ours × the frame rate: raw IdPhi of two setups is comparable only in radians;
4. **zIdPhi**: IdPhi z-scored (ddof = 1, as MATLAB's ``zscore``) within each subject or each
   session (:func:`hcvstr.analysis.measures.zscore_within`);
5. **VTE trial**: zIdPhi > ``threshold`` (0.25, Mugan et al. 2024).

Simulated rats move on a grid, one cell per step; :func:`grid_samples` turns such a path into a
tracked one — the rat runs along the straight segments between cell centres at one cell
(``model_cell_cm``) per ``model_step_s``, pausing one step at a collision — sampled at
``model_frame_rate``, and the same steps 1–5 apply. On such a piecewise-linear path the heading
is constant along each segment and turns at the cell centres, spread by the velocity window over
the samples after the corner (at most 3 samples, 0.1 s at 30 Hz, for a noise-free corner): a
turn of θ < π scores ≈ θ; a reversal makes the windowed velocity pass through zero, and the
samples under the speed gate do not count, so a reversal scores less than π (0.75 π at the
defaults; the same for every reversal, so zIdPhi ranks trials by their number of turns).

Every choice is a field of :class:`IdPhiParams`, with its default and source in its metadata
(:data:`PARAMETERS`); a tracked dataset stores the values it was imported with
(``idphi_<name>`` attributes) and :func:`params_of` reads them back.
"""

from __future__ import annotations

# basic
import math
from collections.abc import Mapping
from dataclasses import asdict, dataclass, field, fields, replace
from typing import Any

# framework
import numpy as np
from numba import njit

__all__ = ["IdPhiParams", "PARAMETERS", "dxdt", "angular_velocity", "choice_pass",
           "idphi_of_pass", "idphi_trials", "grid_samples", "params_of", "params_attrs"]


def _param(default, *, units: str, source: str, doc: str, check: str):
    return field(default=default, metadata=dict(units=units, source=source, doc=doc,
                                                check=check))


@dataclass(frozen=True)
class IdPhiParams:
    """The parameters of IdPhi / zIdPhi, for tracked and simulated paths alike."""

    window_s: float = _param(
        0.5, units="s", check="float>0",
        source="zIdPhi.m dxdtWindow (Redish lab); Mugan et al. 2024",
        doc="longest window of the adaptive-window velocity estimator (dxdt)")
    smooth_s: float = _param(
        0.1, units="s", check="float>=0",
        source="zIdPhi.m dxdtSmoothing (Redish lab)",
        doc="boxcar smoothing of the velocity after the window fit (0: none)")
    min_speed: float = _param(
        5.0, units="cm/s", check="float>=0",
        source="neurospatial behavior/vte.py (heading undefined below ~5 cm/s)",
        doc="speed gate: samples slower than this add nothing to IdPhi")
    integrate: bool = _param(
        True, units="1", check="bool",
        source="our choice: radians comparable across frame rates; zIdPhi.m sums rates",
        doc="IdPhi = sum |dPhi/dt| * dt (true, radians) or sum |dPhi/dt| (false, as zIdPhi.m)")
    pass_rule: str = _param(
        "to_choice", units="", check="choice:to_choice|first_exit",
        source="EnteringCPTime / ExitingCPTime of zIdPhi.m; our reading of the first pass",
        doc="the pass: from the first zone entry to the last zone exit before the first arm "
            "entry ('to_choice'), or to the first exit ('first_exit')")
    z_within: str = _param(
        "subject", units="", check="choice:subject|session",
        source="zLogIdPhi_Struct.m groups by rat; Mugan et al. 2024 z within session",
        doc="z-score IdPhi within each subject, or within each session")
    threshold: float = _param(
        0.25, units="1", check="float",
        source="Mugan, Hoffman & Redish 2024, STAR Methods (zIdPhi > 0.25)",
        doc="a trial is a behavioural VTE trial when zIdPhi > threshold")
    model_step_s: float = _param(
        0.25, units="s", check="float>0",
        source="our interpretation: a rat at ~40 cm/s crosses a 10 cm cell in 0.25 s",
        doc="nominal duration of one grid step of a simulated rat")
    model_cell_cm: float = _param(
        10.0, units="cm", check="float>0",
        source="our interpretation: a maze corridor ~10 cm wide, one cell across",
        doc="nominal size of one grid cell of a simulated maze")
    model_frame_rate: float = _param(
        30.0, units="Hz", check="float>0",
        source="Redish-lab video tracking at 30 Hz (Mugan et al. 2024)",
        doc="frame rate at which a simulated path is sampled")


#: Name → metadata (``default``, ``units``, ``source``, ``doc``, ``check``) of every parameter.
PARAMETERS: dict[str, dict[str, Any]] = {
    f.name: dict(default=f.default, **f.metadata) for f in fields(IdPhiParams)}


def params_attrs(p: IdPhiParams) -> dict[str, Any]:
    """The parameters as dataset attributes: ``idphi_<name>``, booleans as text."""
    out = {}
    for k, v in asdict(p).items():
        out[f"idphi_{k}"] = ("true" if v else "false") if isinstance(v, bool) else v
    return out


def params_of(attrs: Mapping[str, Any], **overrides: Any) -> IdPhiParams:
    """The parameters stored in a dataset's attributes, then ``overrides`` (those not None).

    Attributes that are absent take the defaults.
    """
    kw: dict[str, Any] = {}
    for f in fields(IdPhiParams):
        v = attrs.get(f"idphi_{f.name}")
        if v is None:
            continue
        if f.metadata["check"] == "bool":
            kw[f.name] = str(v).lower() in ("true", "1", "yes")
        elif f.metadata["check"].startswith("choice"):
            kw[f.name] = str(v)
        else:
            kw[f.name] = float(v)
    kw.update({k: v for k, v in overrides.items() if v is not None})
    return replace(IdPhiParams(), **kw)


# ----------------------------------------------------------------------------------------------
# The estimator
# ----------------------------------------------------------------------------------------------

def _samples(span_s: float, dt: float) -> int:
    """⌈span / dt⌉, where a ratio within 0.1 % of a whole number counts as that number.

    Times written with 6 decimals make Δt = 0.033333 s at 30 Hz, and 0.1 s / 0.033333 s =
    3.00003: without the tolerance the boxcar would be 4 samples for those files and 3 for
    exact times, which changes IdPhi by several per cent.
    """
    return max(1, int(math.ceil(span_s / dt - 1e-3)))


@njit(cache=True)
def _adaptive_slopes(xc: np.ndarray, n_w: int) -> np.ndarray:  # pragma: no cover (compiled)
    """:func:`dxdt`'s window search, compiled: minus the best window's slope per sample.

    Prefix sums make each window's mean squared residual O(1); the arithmetic is that of the
    vectorised form it replaced, term by term (``tests/test_vte.py`` checks them equal). A
    compiled loop because IdPhi runs once per recorded trial: thousands of short paths, where
    numpy's per-call cost was 0.8 ms a path.
    """
    n_x = xc.size
    p0 = np.zeros(n_x + 1)
    p1 = np.zeros(n_x + 1)
    p2 = np.zeros(n_x + 1)
    for j in range(n_x):
        p0[j + 1] = p0[j] + xc[j]
        p1[j + 1] = p1[j] + float(j) * xc[j]
        p2[j + 1] = p2[j] + xc[j] * xc[j]
    best = np.full(n_x, np.inf)
    out = np.full(n_x, np.nan)
    for n in range(3, min(n_w, n_x - 1) + 1):
        for i in range(n, n_x):
            xi = xc[i]
            s0 = p0[i] - p0[i - n]                     # sum of x[i-k], k = 1 ... n
            s2 = p2[i] - p2[i - n]                     # sum of x[i-k]^2
            sk = float(i) * s0 - (p1[i] - p1[i - n])   # sum of k x[i-k]
            b = (xc[i - n] - xi) / n                   # dxdt.m's sign: minus the slope
            sum_d2 = s2 - 2 * xi * s0 + n * xi * xi    # sum of (x[i-k] - x[i])^2
            sum_kd = sk - xi * n * (n + 1) / 2         # sum of k (x[i-k] - x[i])
            mse = (sum_d2 - 2 * b * sum_kd + b * b * n * (n + 1) * (2 * n + 1) / 6) / n
            prev = best[i]
            tol = 1e-12 * (1.0 + (0.0 if np.isinf(prev) else abs(prev)))
            if mse < prev - tol:
                best[i] = mse
                out[i] = -b
    return out


def dxdt(t: np.ndarray, x: np.ndarray, window_s: float = 0.5,
         smooth_s: float = 0.1) -> np.ndarray:
    """Adaptive-window velocity of a regularly sampled signal (the Redish lab's ``dxdt.m``).

    For each sample ``i`` and window ``n`` = 3 … N, N = max(3, ⌈``window_s`` / Δt⌉), the slope
    ``b = (x[i] − x[i−n]) / n`` defines the line through ``x[i]``; its mean squared residual over
    ``x[i−1] … x[i−n]`` is computed, and the window with the smallest residual gives the velocity
    ``b / Δt`` (Janabi-Sharifi, Hayward & Chen 2000, as the Redish lab's ``dxdt.m`` chooses it).
    Then a centred boxcar of ⌈``smooth_s`` / Δt⌉ samples (none when that is 1). Δt is the median
    sampling interval.

    Parameters
    ----------
    t : ndarray of float, shape (n,)
        Sample times in seconds, increasing, regularly spaced.
    x : ndarray of float, shape (n,)
        The signal (e.g. a position in cm, or an unwrapped heading in rad). Finite.
    window_s : float, default=0.5
        Longest window in seconds (``zIdPhi.m``: ``dxdtWindow``).
    smooth_s : float, default=0.1
        Boxcar width in seconds (``dxdtSmoothing``).

    Returns
    -------
    ndarray of float, shape (n,)
        Units of ``x`` per second. The first three samples have no backward window and are NaN
        before the smoothing; the boxcar averages the finite samples it covers (``dxdt.m``'s
        ``conv`` would spread the NaN), so only the very first samples stay NaN.

    Examples
    --------
    >>> t = np.arange(10) / 10
    >>> dxdt(t, 3 * t, smooth_s=0)[3:].round(6).tolist() == [3.0] * 7
    True
    """
    t, x = np.asarray(t, float), np.asarray(x, float)
    n_x = x.size
    out = np.full(n_x, np.nan)
    if n_x < 4:
        return out
    dt = float(np.median(np.diff(t)))
    n_w = max(3, _samples(window_s, dt))
    out = _adaptive_slopes(x - x.mean(), n_w) / dt
    n_s = _samples(smooth_s, dt) if smooth_s > 0 else 1
    if n_s > 1:
        ok = np.isfinite(out)
        kernel = np.ones(n_s)
        num = np.convolve(np.where(ok, out, 0.0), kernel, mode="same")
        den = np.convolve(ok.astype(float), kernel, mode="same")
        with np.errstate(invalid="ignore", divide="ignore"):
            out = np.where(den > 0, num / den, np.nan)
    return out


def angular_velocity(t: np.ndarray, x: np.ndarray, y: np.ndarray,
                     p: IdPhiParams | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Speed and dΦ/dt of a path (steps 1–2 of the pipeline).

    Returns
    -------
    speed : ndarray, shape (n,)
        |(ẋ, ẏ)| in the units of ``x`` per second (NaN where undefined).
    dphi : ndarray, shape (n,)
        dΦ/dt of the unwrapped heading Φ = atan2(ẏ, ẋ), rad/s (NaN where undefined).
    """
    p = p or IdPhiParams()
    vx = dxdt(t, x, p.window_s, p.smooth_s)
    vy = dxdt(t, y, p.window_s, p.smooth_s)
    speed = np.hypot(vx, vy)
    ok = np.isfinite(speed)
    dphi = np.full(speed.shape, np.nan)
    if ok.sum() >= 4:
        phi = np.unwrap(np.arctan2(vy[ok], vx[ok]))
        dphi[ok] = dxdt(np.asarray(t, float)[ok], phi, p.window_s, p.smooth_s)
    return speed, dphi


def choice_pass(in_zone: np.ndarray, in_arm: np.ndarray | None = None,
                rule: str = "to_choice") -> tuple[int, int] | None:
    """The first choice-point pass: first and last sample index (inclusive), or None.

    ``"to_choice"``: from the first sample in the zone to the last sample in the zone before the
    first arm sample that follows it (the choice; without arm samples, the last zone sample), so
    a step back into the stem and a return are one pass, as a rat's hesitation is.
    ``"first_exit"``: from the first zone sample to the last one before the first exit.
    """
    in_zone = np.asarray(in_zone, bool)
    inside = np.nonzero(in_zone)[0]
    if inside.size == 0:
        return None
    i0 = int(inside[0])
    if rule == "first_exit":
        out = np.nonzero(~in_zone[i0:])[0]
        return i0, (i0 + int(out[0]) - 1 if out.size else in_zone.size - 1)
    end = in_zone.size
    if in_arm is not None:
        arm = np.nonzero(np.asarray(in_arm, bool)[i0:])[0]
        if arm.size:
            end = i0 + int(arm[0])
    last = np.nonzero(in_zone[i0:end])[0]
    return i0, i0 + int(last[-1])


def idphi_of_pass(t: np.ndarray, x: np.ndarray, y: np.ndarray, in_zone: np.ndarray,
                  in_arm: np.ndarray | None = None,
                  p: IdPhiParams | None = None) -> tuple[float, float, float]:
    """IdPhi of one trial's path (step 3): ``(idphi, t_enter, t_exit)``; NaNs without a pass.

    The velocity and heading are computed over the whole path given, then summed over the pass.
    """
    t = np.asarray(t, float)
    out = idphi_trials(t, x, y, in_zone, in_arm, np.array([t[0] if t.size else 0.0]),
                       np.array([t[-1] if t.size else 0.0]), p)
    return float(out[0][0]), float(out[1][0]), float(out[2][0])


def idphi_trials(t: np.ndarray, x: np.ndarray, y: np.ndarray, in_zone: np.ndarray,
                 in_arm: np.ndarray | None, starts: np.ndarray, stops: np.ndarray,
                 p: IdPhiParams | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """IdPhi of every trial of one session: the velocity and heading once over the session.

    Parameters
    ----------
    t, x, y : ndarray, shape (n,)
        The session's samples (s, cm), regularly spaced.
    in_zone, in_arm : ndarray of bool, shape (n,)
        Samples inside the choice-point zone, and inside any arm zone (``in_arm`` may be None).
    starts, stops : ndarray, shape (m,)
        Each trial's first and last time (s, inclusive).
    p : IdPhiParams, optional

    Returns
    -------
    idphi, t_enter, t_exit : ndarray, shape (m,)
        IdPhi of each trial's first pass (:func:`choice_pass`) and the pass's first and last
        sample times; NaN for a trial without a pass.
    """
    p = p or IdPhiParams()
    t = np.asarray(t, float)
    m = len(starts)
    val, t_in, t_out = np.full(m, np.nan), np.full(m, np.nan), np.full(m, np.nan)
    if t.size < 4:
        return val, t_in, t_out
    speed, dphi = angular_velocity(t, x, y, p)
    rate = np.where(np.isfinite(dphi) & (speed >= p.min_speed), np.abs(dphi), 0.0)
    dt = float(np.median(np.diff(t))) if p.integrate else 1.0
    in_zone = np.asarray(in_zone, bool)
    arm = np.asarray(in_arm, bool) if in_arm is not None else None
    lo = np.searchsorted(t, np.asarray(starts, float) - 1e-9, side="left")
    hi = np.searchsorted(t, np.asarray(stops, float) + 1e-9, side="right")
    for k in range(m):
        a, b = int(lo[k]), int(hi[k])
        span = choice_pass(in_zone[a:b], None if arm is None else arm[a:b], p.pass_rule)
        if span is None:
            continue
        i0, i1 = a + span[0], a + span[1]
        val[k] = float(rate[i0:i1 + 1].sum()) * dt
        t_in[k], t_out[k] = t[i0], t[i1]
    return val, t_in, t_out


def grid_samples(cells: np.ndarray, p: IdPhiParams | None = None
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """A simulated rat's grid path as a tracked path.

    Cell centres are ``((col + 0.5) · cell, (row + 0.5) · cell)`` cm; the rat moves from one to
    the next in ``model_step_s`` (a diagonal too: one step), stays put for a step that does not
    move it (a collision), and is sampled at ``model_frame_rate`` by linear interpolation.

    Parameters
    ----------
    cells : ndarray, shape (n, 2)
        Cells (column, row) visited, in order.

    Returns
    -------
    t, x, y : ndarray
        Times (s) and positions (cm).
    cell : ndarray of int, shape (m, 2)
        The nearest cell (column, row) of each sample, for the zone and arm lookup.
    """
    p = p or IdPhiParams()
    c = np.asarray(cells, float).reshape(-1, 2)
    knots = np.arange(len(c)) * p.model_step_s
    t = np.arange(0.0, knots[-1] + 1e-9, 1.0 / p.model_frame_rate)
    gx, gy = np.interp(t, knots, c[:, 0]), np.interp(t, knots, c[:, 1])
    cell = np.floor(np.stack([gx, gy], axis=1) + 0.5).astype(int)
    return t, (gx + 0.5) * p.model_cell_cm, (gy + 0.5) * p.model_cell_cm, cell
