"""IdPhi on hand-computed paths (hcvstr.analysis.vte): the one definition for rats and model."""

import math

import numpy as np
import pytest
from hcvstr.analysis import vte as V

FRAME = 30.0
DT = 1.0 / FRAME
PI = math.pi


def _scan_path(amplitude: float, frequency: float, seconds: float, speed: float = 20.0):
    """Constant speed, heading pi/2 + amplitude * sin(2 pi f t): positions integrated finely."""
    fine = 100
    tf = np.arange(0.0, seconds + 1e-9, DT / fine)
    phi = PI / 2 + amplitude * np.sin(2 * PI * frequency * tf)
    vx, vy = speed * np.cos(phi), speed * np.sin(phi)
    # trapezoid integration on the fine grid, then every fine-th sample (30 Hz)
    x = np.concatenate([[0.0], np.cumsum((vx[1:] + vx[:-1]) / 2 * np.diff(tf))])
    y = np.concatenate([[0.0], np.cumsum((vy[1:] + vy[:-1]) / 2 * np.diff(tf))])
    return tf[::fine], x[::fine], y[::fine]


def test_dxdt_of_a_line_is_its_slope():
    t = np.arange(0, 2, DT)
    v = V.dxdt(t, 3.0 + 12.5 * t)
    assert np.isnan(v[0])            # no backward window at the first samples
    assert np.allclose(v[3:], 12.5, atol=1e-9)


def test_a_straight_pass_scores_zero():
    t = np.arange(0, 4, DT)
    value, t_in, t_out = V.idphi_of_pass(t, np.full(t.size, 10.0), 20.0 * t,
                                         np.ones(t.size, bool))
    assert abs(value) < 1e-9 and t_in == 0.0 and t_out == pytest.approx(t[-1])


def test_a_head_scan_scores_its_analytic_integral_within_2_percent():
    # heading pi/2 + a sin(2 pi f t): |dPhi/dt| integrates to 4 a f per second over whole
    # periods; a = 0.5 rad, f = 0.5 Hz, the pass = 4 s (two periods) in the middle of an 8 s
    # path: 4 rad.
    t, x, y = _scan_path(0.5, 0.5, 8.0)
    zone = (t >= 2.0 - 1e-9) & (t < 6.0 - 1e-9)
    value = V.idphi_of_pass(t, x, y, zone)[0]
    exact = 4 * 0.5 * 0.5 * 4.0
    assert value == pytest.approx(exact, rel=0.02)
    # zIdPhi.m's raw convention (no * dt) is ours times the frame rate
    raw = V.idphi_of_pass(t, x, y, zone, p=V.IdPhiParams(integrate=False))[0]
    assert raw == pytest.approx(value * FRAME, rel=1e-9)


def test_jitter_of_a_still_rat_is_gated_out():
    # 0.2 cm of tracking noise (about a pixel) on a rat that does not move for 3 s: without the
    # speed gate its "heading" spins (tens of rad); with the 5 cm/s gate almost nothing counts.
    rng = np.random.default_rng(7)
    t = np.arange(0, 3, DT)
    x, y = 50 + rng.normal(0, 0.2, t.size), 50 + rng.normal(0, 0.2, t.size)
    zone = np.ones(t.size, bool)
    ungated = V.idphi_of_pass(t, x, y, zone, p=V.IdPhiParams(min_speed=0.0))[0]
    gated = V.idphi_of_pass(t, x, y, zone)[0]
    assert ungated > 30.0
    assert gated < 1.0


def test_grid_paths_turns_and_reversals():
    def score(cells):
        t, x, y, _ = V.grid_samples(np.array(cells, float))
        return V.idphi_of_pass(t, x, y, np.ones(t.size, bool))[0]

    up = [(4, 9), (4, 8), (4, 7)]
    assert score(up + [(5, 7), (6, 7), (7, 7)]) == pytest.approx(PI / 2, rel=0.05)
    assert score(up + [(5, 6), (6, 5), (7, 4)]) == pytest.approx(PI / 4, rel=0.05)
    one = score(up + [(4, 6), (4, 7), (4, 8), (4, 9)])
    two = score(up + [(4, 6), (4, 7), (4, 8), (4, 7), (4, 6), (4, 5)])
    assert one == pytest.approx(0.75 * PI, rel=0.02)   # the gated samples at the standstill
    assert two == pytest.approx(2 * one, rel=1e-6)


def test_choice_pass_rules():
    zone = np.array([0, 1, 1, 0, 1, 1, 0, 0], bool)
    arm = np.array([0, 0, 0, 0, 0, 0, 1, 1], bool)
    assert V.choice_pass(zone, arm) == (1, 5)                  # back out and in: one pass
    assert V.choice_pass(zone, arm, "first_exit") == (1, 2)
    assert V.choice_pass(np.zeros(4, bool)) is None


def test_parameters_round_trip_through_attributes():
    p = V.IdPhiParams(min_speed=3.0, integrate=False, z_within="session")
    assert V.params_of(V.params_attrs(p)) == p
    assert V.params_of({}) == V.IdPhiParams()
    assert set(V.PARAMETERS) == {f for f in V.IdPhiParams.__dataclass_fields__}
    assert all(m["source"] and m["doc"] for m in V.PARAMETERS.values())


def _dxdt_vectorised(t, x, window_s=0.5):
    """The window search as first written (numpy over all samples per window, before the
    compiled loop): the reference the compiled one must equal."""
    t, x = np.asarray(t, float), np.asarray(x, float)
    n_x = x.size
    out = np.full(n_x, np.nan)
    dt = float(np.median(np.diff(t)))
    n_w = max(3, V._samples(window_s, dt))
    xc = x - x.mean()
    j = np.arange(n_x, dtype=float)
    p0 = np.concatenate([[0.0], np.cumsum(xc)])
    p1 = np.concatenate([[0.0], np.cumsum(j * xc)])
    p2 = np.concatenate([[0.0], np.cumsum(xc * xc)])
    best = np.full(n_x, np.inf)
    for n in range(3, min(n_w, n_x - 1) + 1):
        i = np.arange(n, n_x)
        xi = xc[i]
        s0 = p0[i] - p0[i - n]
        s2 = p2[i] - p2[i - n]
        sk = i * s0 - (p1[i] - p1[i - n])
        b = (xc[i - n] - xi) / n
        sum_d2 = s2 - 2 * xi * s0 + n * xi * xi
        sum_kd = sk - xi * n * (n + 1) / 2
        mse = (sum_d2 - 2 * b * sum_kd + b * b * n * (n + 1) * (2 * n + 1) / 6) / n
        prev = best[i]
        tol = 1e-12 * (1.0 + np.abs(np.where(np.isinf(prev), 0.0, prev)))
        better = mse < prev - tol
        best[i[better]] = mse[better]
        out[i[better]] = -b[better] / dt
    return out


@pytest.mark.parametrize("rate, n", [(30.0, 200), (60.0, 50), (500.0, 1200), (30.0, 5)])
def test_the_compiled_window_search_equals_the_vectorised_one(rate, n):
    rng = np.random.default_rng(int(rate) + n)
    t = np.arange(n) / rate
    x = np.cumsum(rng.normal(0.0, 1.0, n)) + 3.0 * np.sin(2.0 * t)
    np.testing.assert_array_equal(V.dxdt(t, x, smooth_s=0), _dxdt_vectorised(t, x))
