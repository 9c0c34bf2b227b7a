"""Ventral striatum: the decision-certainty critic of the forward sweep.

After each sweep depth the ventral striatum turns the n branch sums Q_i into a softmax with inverse
temperature β and reports the *decision certainty*, the largest minus the second-largest
probability (Huang et al. 2024, §3.2.1 step 3)::

    p_i  = exp(β·Q_i) / Σ_k exp(β·Q_k)
    cert = p_(1) − p_(2)            ∈ [0, 1)

The sweep stops once ``cert >= SweepCertThr`` (``sweep_cert_thr``); Stoianov et al. (2018) use the
same stop rule with a log-ratio certainty. A lesion of this area removes the signal: the certainty
is then NaN and the sweep always runs to ``max_depth`` (see :mod:`hcvstr.rat`).
"""

from __future__ import annotations

# framework
import numpy as np
from numba import njit

__all__ = ["certainty", "certainty_bound", "commits", "deliberates", "softmax", "sweep_should_stop"]


@njit(cache=True, inline="always")
def _top_two(values, valid):
    """How many entries are valid, and the largest and second-largest valid values."""
    n = 0
    m1 = -np.inf
    m2 = -np.inf
    for i in range(values.shape[0]):
        if not valid[i]:
            continue
        n += 1
        v = values[i]
        if v > m1:
            m2 = m1
            m1 = v
        elif v > m2:
            m2 = v
    return n, m1, m2


@njit(cache=True, inline="always")
def certainty(values, valid, beta):
    """Softmax certainty p1 − p2 of the valid entries of ``values``.

    Parameters
    ----------
    values : ndarray of float, shape (n,)
        Branch sums Q_i.
    valid : ndarray of bool, shape (n,)
        Which branches exist (choosable first actions).
    beta : float
        Inverse temperature β.

    Returns
    -------
    float
        Largest minus second-largest softmax probability; 1.0 when only one branch exists, 0.0
        when none does or the two best tie.
    """
    n, m1, m2 = _top_two(values, valid)
    if n == 0:
        return 0.0
    if n == 1:
        return 1.0
    z = 0.0
    for i in range(values.shape[0]):
        if valid[i]:
            z += np.exp(beta * (values[i] - m1))
    return (1.0 - np.exp(beta * (m2 - m1))) / z


@njit(cache=True, inline="always")
def certainty_bound(values, valid, beta):
    """An upper bound of :func:`certainty` from the two best branches only: tanh(β·Δ/2).

    p1 − p2 = (1 − e^(−βΔ)) / Z with Z ≥ 1 + e^(−βΔ), Δ = Q_(1) − Q_(2). One exponential instead
    of n: the sweep uses it to skip the exact value while it is certainly below threshold.
    """
    n, m1, m2 = _top_two(values, valid)
    if n < 2:
        return 1.0
    return np.tanh(0.5 * beta * (m1 - m2))


def softmax(values: np.ndarray, beta: float = 1.0) -> np.ndarray:
    """Softmax probabilities exp(β·v) / Σ exp(β·v) (numerically stable; for analysis and tests)."""
    v = np.asarray(values, dtype=float)
    e = np.exp(beta * (v - v.max()))
    return e / e.sum()


@njit(cache=True, inline="always")
def sweep_should_stop(cert, sweep_cert_thr):
    """The stop rule of Algorithm 1, line 16: stop once ``cert >= SweepCertThr``."""
    return cert >= sweep_cert_thr


@njit(cache=True, inline="always")
def commits(cert, gate, vstr_on, sweep_cert_thr):
    """Whether the sweep ended certain, so the rat takes the best branch (Algorithm 1, line 25).

    Only when certainty gates the decision (``gate``) and the ventral striatum is intact.
    """
    return gate and vstr_on and sweep_should_stop(cert, sweep_cert_thr)


@njit(cache=True, inline="always")
def deliberates(cert_first, vstr_on, sweep_cert_thr):
    """Whether a decision counts as deliberation (VTE): certainty after depth 1 below threshold.

    Without a ventral striatum (no certainty signal) every decision does.
    """
    return (not vstr_on) or cert_first < sweep_cert_thr
