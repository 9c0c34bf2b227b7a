"""``exp`` and ``log`` from IEEE basic arithmetic: the same bits on every machine.

The model's decisions read a softmax (:func:`hcvstr.ventral_striatum.certainty`), a volatility
weight (:func:`hcvstr.hippocampus.belief`) and the reward potential
(:meth:`hcvstr.worlds.GridWorld.goal_arrays`). With the platform's ``exp``/``log`` their last bit
depends on where the program runs: numba compiles ``np.exp`` to a call of the C library's
``exp``, whose result differs in the last bit between C library versions (glibc rewrote ``exp``
and ``log`` in 2.28) and, within one version, between the variants it picks for the CPU at load
time (glibc's FMA and non-FMA builds of the same routine); numpy's own ``np.exp`` on arrays uses
its AVX-512 code on CPUs that have it and the C library elsewhere. A last bit is enough: two
values that tie on one machine and not on another send a rat down another path, and from there
its whole history differs.

The functions here follow the algorithms of fdlibm (Sun Microsystems, 1993; ``e_exp.c`` and
``e_log.c``, as in FreeBSD's msun): a Cody–Waite argument reduction and a minimax polynomial,
written with ``+ - * /``, comparisons, conversions between ``int`` and ``float`` and bit
manipulation only. IEEE 754 fixes the result of each of those operations (round to nearest), so
the result is the same on every IEEE machine, provided the compiler neither fuses a multiply and
an add (numba does not, without ``fastmath``; ``tests/test_portable_math.py`` checks every
compiled function's source and the compiled decision helpers' machine code) nor reorders the
arithmetic. fdlibm's error bound is below
1 ulp; ``tests/test_portable_math.py`` checks it against correctly rounded values (``decimal``)
and checks that the compiled functions give the bits of the pure-Python references
:func:`exp_reference` and :func:`log_reference`, which are the same algorithm line by line.

The compiled :func:`exp` and :func:`log` are ordinary compiled functions called from compiled
loops (LLVM may inline them; numba's own IR inlining, ``inline="always"``, nearly tripled the
first compilation of the model: 278 s of CPU against 100 s for the T-maze's preset, with the same
bits); they can also be called from Python (one float at a time; :func:`exp_array` for arrays).
"""

from __future__ import annotations

# basic
import struct

# framework
import numpy as np
from llvmlite import ir
from numba import njit, types
from numba.extending import intrinsic

__all__ = ["exp", "log", "exp_array", "exp_reference", "log_reference"]

# ----------------------------------------------------------------------------------------------
# Constants (fdlibm's, written as their exact binary values)
# ----------------------------------------------------------------------------------------------

#: Above this, exp overflows to inf (the largest x with exp(x) finite, rounded down).
_O_THRESHOLD = float.fromhex("0x1.62e42fefa39efp+9")         # 709.782712893384
#: Below this, exp underflows to 0 (exp(x) is below half the least subnormal).
_U_THRESHOLD = float.fromhex("-0x1.74910d52d3051p+9")        # -745.1332191019411
#: log 2 in two parts: the high part has 32 trailing zero bits, so k·ln2_hi is exact for |k| < 2^20.
_LN2_HI = float.fromhex("0x1.62e42fee00000p-1")              # 6.93147180369123816490e-01
_LN2_LO = float.fromhex("0x1.a39ef35793c76p-33")             # 1.90821492927058770002e-10
_INV_LN2 = float.fromhex("0x1.71547652b82fep+0")             # 1.44269504088896338700e+00
#: |x| at or below this (0.5·ln 2, high word 0x3fd62e42) needs no reduction.
_HALF_LN2_HIGH_WORD = 0x3FD62E42
#: exp's polynomial: R(r²) ≈ r·(e^r + 1)/(e^r − 1) on |r| ≤ 0.5·ln 2 (fdlibm P1..P5).
_P1 = float.fromhex("0x1.555555555553ep-3")
_P2 = float.fromhex("-0x1.6c16c16bebd93p-9")
_P3 = float.fromhex("0x1.1566aaf25de2cp-14")
_P4 = float.fromhex("-0x1.bbd41c5d26bf1p-20")
_P5 = float.fromhex("0x1.6376972bea4d0p-25")
#: 2^54 (scales a subnormal argument of log into the normal range) and 2^-1000 (exp's last step
#: for results below 2^-1021, so that the only rounding is the final multiplication).
_TWO54 = float.fromhex("0x1p+54")
_TWOM1000 = float.fromhex("0x1p-1000")
#: log's polynomial in s² with s = f/(2 + f) (fdlibm Lg1..Lg7).
_LG1 = float.fromhex("0x1.5555555555593p-1")
_LG2 = float.fromhex("0x1.999999997fa04p-2")
_LG3 = float.fromhex("0x1.2492494229359p-2")
_LG4 = float.fromhex("0x1.c71c51d8e78afp-3")
_LG5 = float.fromhex("0x1.7466496cb03dep-3")
_LG6 = float.fromhex("0x1.39a09d078c69fp-3")
_LG7 = float.fromhex("0x1.2f112df3e5244p-3")
_MASK32 = 0xFFFFFFFF


# ----------------------------------------------------------------------------------------------
# Bit manipulation in compiled code (an exact reinterpretation, no arithmetic)
# ----------------------------------------------------------------------------------------------

@intrinsic
def _bits(typingctx, x):
    """The IEEE 754 bits of a float (as float64), as an int64: a bit cast, no arithmetic."""
    if not isinstance(x, (types.Float, types.Integer)):
        return None

    def codegen(context, builder, signature, args):
        v = context.cast(builder, args[0], signature.args[0], types.float64)
        return builder.bitcast(v, ir.IntType(64))

    return types.int64(x), codegen


@intrinsic
def _from_bits(typingctx, i):
    """The float64 whose IEEE 754 bits are the integer ``i``: a bit cast, no arithmetic."""
    if not isinstance(i, types.Integer):
        return None

    def codegen(context, builder, signature, args):
        v = context.cast(builder, args[0], signature.args[0], types.int64)
        return builder.bitcast(v, ir.DoubleType())

    return types.float64(i), codegen


# ----------------------------------------------------------------------------------------------
# exp
# ----------------------------------------------------------------------------------------------

@njit(cache=True, inline="always")
def _pow2(k):
    """2^k exactly, for -1022 <= k <= 1023 (the biased exponent written into the bits)."""
    return _from_bits(np.int64(k + 1023) << 52)


@njit(cache=True)
def exp(x):
    """e^x to within 1 ulp, with the same bits on every IEEE 754 machine.

    Parameters
    ----------
    x : float

    Returns
    -------
    float
        NaN for NaN, inf above 709.78…, 0.0 below −745.13… (and for −inf), 1.0 for ±0.
    """
    if x != x:
        return x + x                                  # NaN
    if x > _O_THRESHOLD:
        return np.inf
    if x < _U_THRESHOLD:
        return 0.0
    hx = (_bits(x) >> 32) & 0x7FFFFFFF                # |x|'s high word
    k = 0
    hi = 0.0
    lo = 0.0
    if hx > _HALF_LN2_HIGH_WORD:
        # x = k·ln2 + r, |r| <= 0.5·ln2: k rounded to nearest, r = hi − lo with hi exact
        if x < 0.0:
            k = int(_INV_LN2 * x - 0.5)
        else:
            k = int(_INV_LN2 * x + 0.5)
        t = float(k)
        hi = x - t * _LN2_HI
        lo = t * _LN2_LO
        x = hi - lo
    t = x * x
    c = x - t * (_P1 + t * (_P2 + t * (_P3 + t * (_P4 + t * _P5))))
    if k == 0:
        return 1.0 - ((x * c) / (c - 2.0) - x)
    y = 1.0 - ((lo - (x * c) / (2.0 - c)) - hi)
    if k >= -1021:
        if k == 1024:
            return y * 2.0 * _pow2(1023)
        return y * _pow2(k)
    return y * _pow2(k + 1000) * _TWOM1000


@njit(cache=True)
def exp_array(x):
    """:func:`exp` of every element of a float64 array (a new array of the same shape)."""
    flat = x.ravel()
    out = np.empty(flat.shape[0])
    for i in range(flat.shape[0]):
        out[i] = exp(flat[i])
    return out.reshape(x.shape)


# ----------------------------------------------------------------------------------------------
# log
# ----------------------------------------------------------------------------------------------

@njit(cache=True)
def log(x):
    """The natural logarithm of x to within 1 ulp, with the same bits on every IEEE 754 machine.

    Parameters
    ----------
    x : float

    Returns
    -------
    float
        −inf for ±0, NaN for x < 0 and NaN, inf for inf, 0.0 for 1.
    """
    bits = _bits(x)
    hx = bits >> 32                                   # the high word, signed
    lx = bits & _MASK32
    k = 0
    if hx < 0x00100000:                               # x < 2^-1022, or negative
        if ((hx & 0x7FFFFFFF) | lx) == 0:
            return -np.inf                            # log(±0)
        if hx < 0:
            return np.nan                             # log(negative)
        k -= 54
        x *= _TWO54                                   # subnormal: scale into the normal range
        bits = _bits(x)
        hx = bits >> 32
        lx = bits & _MASK32
    if hx >= 0x7FF00000:
        return x + x                                  # inf or NaN
    k += (hx >> 20) - 1023
    hx &= 0x000FFFFF
    i = (hx + 0x95F64) & 0x100000
    # x or x/2 normalised into [sqrt(2)/2, sqrt(2)): x = 2^k·(1 + f)
    x = _from_bits(((hx | (i ^ 0x3FF00000)) << 32) | lx)
    k += i >> 20
    f = x - 1.0
    dk = float(k)
    if (0x000FFFFF & (2 + hx)) < 3:                   # -2^-20 <= f < 2^-20
        if f == 0.0:
            if k == 0:
                return 0.0
            return dk * _LN2_HI + dk * _LN2_LO
        r = f * f * (0.5 - 0.33333333333333333 * f)
        if k == 0:
            return f - r
        return dk * _LN2_HI - ((r - dk * _LN2_LO) - f)
    s = f / (2.0 + f)
    z = s * s
    i = hx - 0x6147A
    w = z * z
    j = 0x6B851 - hx
    t1 = w * (_LG2 + w * (_LG4 + w * _LG6))
    t2 = z * (_LG1 + w * (_LG3 + w * (_LG5 + w * _LG7)))
    i |= j
    r = t2 + t1
    if i > 0:
        hfsq = 0.5 * f * f
        if k == 0:
            return f - (hfsq - s * (hfsq + r))
        return dk * _LN2_HI - ((hfsq - (s * (hfsq + r) + dk * _LN2_LO)) - f)
    if k == 0:
        return f - s * (f - r)
    return dk * _LN2_HI - ((s * (f - r) - dk * _LN2_LO) - f)


# ----------------------------------------------------------------------------------------------
# Pure-Python references (the same algorithms, for tests: Python floats are IEEE doubles)
# ----------------------------------------------------------------------------------------------

def _bits_py(x: float) -> int:
    return struct.unpack("<q", struct.pack("<d", x))[0]


def _from_bits_py(i: int) -> float:
    return struct.unpack("<d", struct.pack("<q", i))[0]


def exp_reference(x: float) -> float:
    """:func:`exp` in plain Python, operation for operation (the compiled one's bits)."""
    x = float(x)
    if x != x:
        return x + x
    if x > _O_THRESHOLD:
        return float("inf")
    if x < _U_THRESHOLD:
        return 0.0
    hx = (_bits_py(x) >> 32) & 0x7FFFFFFF
    k = 0
    hi = lo = 0.0
    if hx > _HALF_LN2_HIGH_WORD:
        k = int(_INV_LN2 * x - 0.5) if x < 0.0 else int(_INV_LN2 * x + 0.5)
        t = float(k)
        hi = x - t * _LN2_HI
        lo = t * _LN2_LO
        x = hi - lo
    t = x * x
    c = x - t * (_P1 + t * (_P2 + t * (_P3 + t * (_P4 + t * _P5))))
    if k == 0:
        return 1.0 - ((x * c) / (c - 2.0) - x)
    y = 1.0 - ((lo - (x * c) / (2.0 - c)) - hi)
    if k >= -1021:
        if k == 1024:
            return y * 2.0 * _from_bits_py((1023 + 1023) << 52)
        return y * _from_bits_py((k + 1023) << 52)
    return y * _from_bits_py((k + 1000 + 1023) << 52) * _TWOM1000


def log_reference(x: float) -> float:
    """:func:`log` in plain Python, operation for operation (the compiled one's bits)."""
    x = float(x)
    bits = _bits_py(x)
    hx = bits >> 32
    lx = bits & _MASK32
    k = 0
    if hx < 0x00100000:
        if ((hx & 0x7FFFFFFF) | lx) == 0:
            return float("-inf")
        if hx < 0:
            return float("nan")
        k -= 54
        x *= _TWO54
        bits = _bits_py(x)
        hx = bits >> 32
        lx = bits & _MASK32
    if hx >= 0x7FF00000:
        return x + x
    k += (hx >> 20) - 1023
    hx &= 0x000FFFFF
    i = (hx + 0x95F64) & 0x100000
    x = _from_bits_py(((hx | (i ^ 0x3FF00000)) << 32) | lx)
    k += i >> 20
    f = x - 1.0
    dk = float(k)
    if (0x000FFFFF & (2 + hx)) < 3:
        if f == 0.0:
            if k == 0:
                return 0.0
            return dk * _LN2_HI + dk * _LN2_LO
        r = f * f * (0.5 - 0.33333333333333333 * f)
        if k == 0:
            return f - r
        return dk * _LN2_HI - ((r - dk * _LN2_LO) - f)
    s = f / (2.0 + f)
    z = s * s
    i = hx - 0x6147A
    w = z * z
    j = 0x6B851 - hx
    t1 = w * (_LG2 + w * (_LG4 + w * _LG6))
    t2 = z * (_LG1 + w * (_LG3 + w * (_LG5 + w * _LG7)))
    i |= j
    r = t2 + t1
    if i > 0:
        hfsq = 0.5 * f * f
        if k == 0:
            return f - (hfsq - s * (hfsq + r))
        return dk * _LN2_HI - ((hfsq - (s * (hfsq + r) + dk * _LN2_LO)) - f)
    if k == 0:
        return f - s * (f - r)
    return dk * _LN2_HI - ((s * (f - r) - dk * _LN2_LO) - f)
