"""Ventral striatum: the decision-certainty critic of the forward sweep.

After each sweep depth the ventral striatum turns the n branch sums Q_i into a softmax with inverse
temperature β and reports the *decision certainty*, the largest minus the second-largest
probability (Huang et al. 2024, §3.2.1 step 3)::

    p_i  = exp(β·Q_i) / Σ_k exp(β·Q_k)
    cert = p_(1) − p_(2)            ∈ [0, 1)

The sweep stops once ``cert >= SweepCertThr`` (``sweep_cert_thr``); Stoianov et al. (2018) use the
same stop rule with a log-ratio certainty. A lesion of this area removes the signal: the certainty
is then NaN and the sweep always runs to ``max_depth`` (see :mod:`hcvstr.rat`).

What a certain rat does is ``certain_choice`` (:func:`certain_rule`). Its outcome-confirmed
readings keep one more piece of the ventral striatum's state, the rat's *outcome memory*
(:func:`outcome_update`): m̄_T, the running mean of the rewards that ended its trials, and
whether the last trial paid (ended with a reward r > 0, r ≥ m̄_T): win-stay / lose-shift. It
lives here, not in the hippocampal model, so it survives a hippocampal lesion.
"""

from __future__ import annotations

# framework
import numpy as np
from numba import njit

# local
from .portable_math import exp, log, log_reference

__all__ = [
    "CERT_MARGIN",
    "CERT_ENTROPY",
    "certainty",
    "certainty_bound",
    "effective_beta",
    "scale_update",
    "softmax",
    "sweep_should_stop",
    "commits",
    "certain_rule",
    "outcome_update",
    "deliberates",
]

#: Certainty forms: p1 − p2 (the paper's) or 1 − H(p)/log n (tie-robust).
CERT_MARGIN, CERT_ENTROPY = 0, 1
#: log n for n branches (n ≤ 8), as :func:`~hcvstr.portable_math.log` gives it in compiled code.
_LOG_N = np.array([log_reference(n) if n > 0 else 0.0 for n in range(9)])


@njit(cache=True, inline="always")
def _top_two(values, valid):
    """How many entries are valid, and the largest and second-largest valid values."""
    n = 0
    m1 = -np.inf
    m2 = -np.inf
    for i in range(8):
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
def certainty(values, valid, beta, form):
    """Softmax certainty of the valid entries of ``values``.

    Parameters
    ----------
    values : ndarray of float, shape (8,)
        Branch sums Q_i, one per move (a literal length: the compiler unrolls the loops).
    valid : ndarray of bool, shape (8,)
        Which branches exist (choosable first actions).
    beta : float
        Inverse temperature β (the effective one, see :func:`effective_beta`).
    form : int
        :data:`CERT_MARGIN`: p_(1) − p_(2), the paper's; 0 whenever the two best tie.
        :data:`CERT_ENTROPY`: 1 − H(p)/log n, tie-robust: two equally good moves among eight
        poor ones give 1 − log 2/log 8 = 2/3, eight equal ones give 0.

    Returns
    -------
    float
        In [0, 1]; 1.0 when only one branch exists, 0.0 when none does.
    """
    n = 0
    m1 = -np.inf
    m2 = -np.inf
    for i in range(8):       # _top_two, written out (no second array binding)
        if not valid[i]:
            continue
        n += 1
        v = values[i]
        if v > m1:
            m2 = m1
            m1 = v
        elif v > m2:
            m2 = v
    if n == 0:
        return 0.0
    if n == 1:
        return 1.0
    # Exact shortcuts (finite β and m1): a branch at the maximum has exp(β·0) = 1 and adds
    # nothing to the entropy sum; exp(x) is 0.0 for x < -746 (below half the least subnormal);
    # a value equal to the previous valid one has its exponential. Each gives the bits the
    # plain formula gives, without calling exp.
    fast = np.isfinite(beta) and np.isfinite(m1)
    z = 0.0
    if form == CERT_MARGIN:
        if fast and m2 == m1:
            return 0.0                              # (1 − exp(0)) / z
        pv = np.nan
        pe = 0.0
        for i in range(8):
            if valid[i]:
                v = values[i]
                if fast and v == m1:
                    z += 1.0
                    continue
                if v != pv:
                    pv = v
                    pe = exp(beta * (v - m1))
                z += pe
        return (1.0 - exp(beta * (m2 - m1))) / z
    # H = log z − β·Σ p_i (v_i − m1), with p_i = exp(β(v_i − m1)) / z; one exp per branch
    acc = 0.0
    pv = np.nan
    px = 0.0
    pe = 0.0
    for i in range(8):
        if valid[i]:
            v = values[i]
            if fast and v == m1:
                z += 1.0
                continue
            if v != pv:
                pv = v
                px = beta * (v - m1)
                pe = 0.0 if fast and px < -746.0 else exp(px)
            z += pe
            if px > -700.0:
                acc += pe * px
    h = log(z) - acc / z
    c = 1.0 - h / (_LOG_N[n] if n < _LOG_N.shape[0] else log(float(n)))
    return min(1.0, max(0.0, c))


@njit(cache=True, inline="always")
def effective_beta(beta, scale, floor, scaled):
    """The inverse temperature the softmax uses: β, or β / max(ū, κ·ρ̄) when ``scaled``.

    ``scale`` holds the rat's running scales (see :func:`scale_update`): ``scale[0]`` = ū, the
    running mean of |δ| over real steps; ``scale[1]`` = ρ̄, the running mean of |r|. Both are in
    reward units and start at the rat's first nonzero |r|, so multiplying every reward by c
    multiplies ū and ρ̄ by c and leaves β_eff·ΔQ unchanged. The floor κ·ρ̄ keeps β finite once
    the values have converged (ū → 0). Before any nonzero reward every value is 0 and β itself
    is used (it multiplies zeros).
    """
    if not scaled or scale[1] <= 0.0:
        return beta
    u = scale[0]
    lo = floor * scale[1]
    if u < lo:
        u = lo
    return beta / u


@njit(cache=True, inline="always")
def scale_update(scale, delta, r, rate):
    """One real step's update of the running scales: ρ̄ ← ρ̄ + η(|r| − ρ̄), ū ← ū + η(|δ| − ū).

    Both start at the first nonzero |r| (the rat's own reward scale; never an absolute constant).
    """
    ar = abs(r)
    if scale[1] <= 0.0:
        if ar > 0.0:
            scale[1] = ar
            scale[0] = ar
        return
    scale[1] += rate * (ar - scale[1])
    scale[0] += rate * (abs(delta) - scale[0])


@njit(cache=True, inline="always")
def certainty_bound(values, valid, beta):
    """An upper bound of :func:`certainty` from the two best branches only: tanh(β·Δ/2).

    p1 − p2 = (1 − e^(−βΔ)) / Z with Z ≥ 1 + e^(−βΔ), Δ = Q_(1) − Q_(2). One exponential instead
    of n: the sweep uses it to skip the exact value while it is certainly below threshold.
    Computed as (1 − e^(−βΔ)) / (1 + e^(−βΔ)) with the portable :func:`~hcvstr.portable_math.exp`
    (no C-library ``tanh``, whose last bit differs between machines; the sweep compares the
    bound with a margin of 1e-12, far above either's rounding error).
    """
    n, m1, m2 = _top_two(values, valid)
    if n < 2:
        return 1.0
    e = exp(-(beta * (m1 - m2)))
    return (1.0 - e) / (1.0 + e)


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
def certain_rule(certain, cert, epsilon, paid, greedy, scaled, needs_paid):
    """How a decision follows the gate's verdict: ``(commit, ε)`` for ``choose``.

    The pair goes to :func:`~hcvstr.dorsal_striatum.choose`. Uncertain, or certain after a
    trial that did not pay where payment is needed: ``(False, ε_k)``, the choice of an
    uncertain rat.

    Parameters
    ----------
    certain : bool
        The gate's verdict (:func:`commits`, or the same rule on a gated preset's Q(s_t, ·)).
    cert : float
        The certainty c it was given.
    epsilon : float
        ε_k, this episode's exploration probability.
    paid : bool
        Whether the rat's last trial paid (:func:`outcome_update`).
    greedy, scaled, needs_paid : bool
        ``certain_choice``: ``"greedy"`` (greedy), ``"epsilon-greedy"`` (none),
        ``"greedy-if-paid"`` (greedy, needs_paid), ``"scaled-epsilon"`` (scaled),
        ``"scaled-epsilon-if-paid"`` (scaled, needs_paid).

    Returns
    -------
    commit : bool
        Take the best branch (no exploration draw).
    eps : float
        ε of the ε-greedy choice otherwise: ε_k, or ε_k·(1 − c) when certain and ``scaled``.
    """
    if not certain or (needs_paid and not paid):
        return False, epsilon
    if scaled:
        return False, epsilon * (1.0 - cert)
    return greedy, epsilon


@njit(cache=True, inline="always")
def outcome_update(outcome, ended, r, rate):
    """The end of a trial in the ventral striatum's outcome memory: did it pay, and m̄_T.

    ``outcome[0]`` is m̄_T, the running mean of the rewards that ended trials (rate η,
    ``td_scale_rate``; it starts at the first one, like the hippocampal model's m̄_T),
    ``outcome[1]`` how many trials ended in a place, ``outcome[2]`` 1.0 if the last trial paid,
    else 0.0 (all 0 before the first trial: nothing has paid yet).

    A trial that ended in a place (``ended``) with reward ``r`` pays when it brought a reward,
    ``r > 0``, no smaller than the mean of the *earlier* trial-end rewards, ``r ≥ m̄_T`` (the
    first one: ``r > 0`` alone). A trial cut off at ``max_steps`` (not ``ended``) does not pay
    and leaves m̄_T as it was. ``r > 0`` keeps a rat whose trials have all ended on an empty arm
    (r = 0 = m̄_T) from taking each of them as a win and staying there; multiplying every
    reward by c > 0 multiplies m̄_T by c and keeps every verdict.
    """
    if not ended:
        outcome[2] = 0.0
        return
    if outcome[1] == 0.0:
        paid = r > 0.0
        outcome[0] = r
    else:
        paid = r > 0.0 and r >= outcome[0]
        outcome[0] += rate * (r - outcome[0])
    outcome[1] += 1.0
    outcome[2] = 1.0 if paid else 0.0


@njit(cache=True, inline="always")
def deliberates(cert_first, depth, vstr_on, sweep_cert_thr, needs_sweep):
    """Whether a decision counts as deliberation (VTE): certainty after depth 1 below threshold.

    Without a ventral striatum (no certainty signal) every decision does. With ``needs_sweep``
    (``vte_measure = "sweep"``) only if the sweep also went beyond depth 1 (``depth >= 2``).
    """
    uncertain = (not vstr_on) or cert_first < sweep_cert_thr
    return uncertain and (depth >= 2 or not needs_sweep)
