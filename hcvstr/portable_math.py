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

:func:`exp` is Tang's table-driven scheme (ACM TOMS 15:144, 1989) as the C libraries of ARM's
optimized-routines, musl and glibc ≥ 2.28 write it (128 table entries, a polynomial of degree 5,
no division; within 0.51 ulp for normal results), with the table computed by :mod:`decimal`;
:func:`log` follows fdlibm (Sun Microsystems, 1993; ``e_log.c``, as in FreeBSD's msun): a
reduction to [√2/2, √2) and a minimax polynomial. Both are written with ``+ - * /``,
comparisons, conversions between ``int`` and ``float``, bit manipulation and table reads only.
IEEE 754 fixes the result of each of those operations (round to nearest), so the result is the
same on every IEEE machine, provided the compiler neither fuses a multiply and an add (numba
does not, without ``fastmath``; ``tests/test_portable_math.py`` checks every compiled
function's source and the compiled decision helpers' machine code) nor reorders the arithmetic.
Both stay below 1 ulp; ``tests/test_portable_math.py`` checks that against correctly rounded
values (``decimal``) and checks that the compiled functions give the bits of the pure-Python
references :func:`exp_reference` and :func:`log_reference`, which are the same algorithms line
by line. In 0.2.0 :func:`exp` was fdlibm's too (``e_exp.c``); its division made it about twice
as slow as the C library's (27 against 14 ns a call; 10 ns now), which cost SARSA and
Q-learning about 12 % of their speed. The two differ in the last bit of some results, so runs
of later versions are not bit-identical to 0.2.0's (CHANGELOG.md).

The compiled :func:`exp` and :func:`log` are ordinary compiled functions called from compiled
loops (LLVM may inline them; numba's own IR inlining, ``inline="always"``, nearly tripled the
first compilation of the model: 278 s of CPU against 100 s for the T-maze's preset, with the same
bits); they can also be called from Python (one float at a time; :func:`exp_array` for arrays).
"""

from __future__ import annotations

# basic
import struct
from decimal import Decimal, localcontext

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
_U_THRESHOLD = float.fromhex("-0x1.74910d52d3051p+9")        # -745.1332191019411
_LN2_HI = float.fromhex("0x1.62e42fee00000p-1")              # 6.93147180369123816490e-01
_LN2_LO = float.fromhex("0x1.a39ef35793c76p-33")             # 1.90821492927058770002e-10
# exp: N = 2^7 table entries; N/ln 2; ln 2/N in two parts (the first with 17 trailing zero bits);
# the shift 1.5·2^52 that rounds x·N/ln 2 to an integer in the low bits of the sum
_EXP_TABLE_BITS = 7
_EXP_N = 1 << _EXP_TABLE_BITS
_N_OVER_LN2 = float.fromhex("0x1.71547652b82fep+7")
_NEG_LN2_HI_N = float.fromhex("-0x1.62e42fefa0000p-8")
_NEG_LN2_LO_N = float.fromhex("-0x1.cf79abc9e3b3ap-47")
_ROUND_SHIFT = float.fromhex("0x1.8p52")
_ROUND_SHIFT_BITS = 0x4338000000000000                       # its bits
_C2 = 1.0 / 2.0                                              # Taylor coefficients of e^r − 1
_C3 = 1.0 / 6.0
_C4 = 1.0 / 24.0
_C5 = 1.0 / 120.0
#: |x| below which e^x and every 2^m·2^(j/N) of the scheme are normal doubles.
_EXP_NORMAL = 704.0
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


def _exp_table(bits: int) -> tuple[np.ndarray, np.ndarray]:
    """2^(j/N), j = 0 … N−1, N = 2^bits, as nearest doubles and their relative rounding errors.

    From Python's :mod:`decimal` (correctly rounded ``exp`` and ``ln`` at 40 digits, then
    ``float()``, also correctly rounded): the same table on every machine, made at import
    (about 15 ms) instead of 256 hex literals; ``tests/test_portable_math.py`` checks it.
    """
    n = 1 << bits
    hi = np.empty(n)
    tail = np.empty(n)
    with localcontext() as ctx:
        ctx.prec = 40
        ln2 = Decimal(2).ln()
        for j in range(n):
            v = (ln2 * j / n).exp()
            hi[j] = float(v)
            tail[j] = float((v - Decimal(hi[j])) / Decimal(hi[j]))
    hi.setflags(write=False)
    tail.setflags(write=False)
    return hi, tail


#: 2^(j/N) ≈ _EXP_HI[j]·(1 + _EXP_TAIL[j]), compiled into the machine code as constants.
_EXP_HI, _EXP_TAIL = _exp_table(_EXP_TABLE_BITS)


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

@njit(cache=True)
def exp(x):
    """e^x to within 0.51 ulp, with the same bits on every IEEE 754 machine.

    x = (k/N)·ln 2 + r with k = round(x·N/ln 2), N = 128 and |r| ≤ ln 2/256 (a Cody–Waite
    reduction in two parts of ln 2/N), then e^x = 2^⌊k/N⌋ · 2^(j/N) · e^r with j = k mod N:
    2^(j/N) from a table as its nearest double times (1 + its relative rounding error), e^r − 1
    by its Taylor polynomial of degree 5 (the next term is below 2^-61 of the result). The
    scheme of Tang (1989), in the form of the C libraries of ARM's optimized-routines, musl and
    glibc ≥ 2.28 (without their fused multiply-adds); no division, one table read.

    Parameters
    ----------
    x : float

    Returns
    -------
    float
        NaN for NaN, inf above 709.78…, 0.0 below −745.13… (and for −inf), 1.0 for ±0.
    """
    if not (-_EXP_NORMAL < x < _EXP_NORMAL):      # the tails (and NaN) only
        if x != x:
            return x + x                              # NaN
        if x > _O_THRESHOLD:
            return np.inf
        if x < _U_THRESHOLD:
            return 0.0
    kd = _N_OVER_LN2 * x + _ROUND_SHIFT             # k in the low bits: rounded to nearest
    k = _bits(kd) - _ROUND_SHIFT_BITS
    kd -= _ROUND_SHIFT
    r = x + kd * _NEG_LN2_HI_N + kd * _NEG_LN2_LO_N
    j = k & (_EXP_N - 1)
    m = k >> _EXP_TABLE_BITS                          # floor(k / N)
    r2 = r * r
    tmp = _EXP_TAIL[j] + r + r2 * (_C2 + r * _C3) + r2 * r2 * (_C4 + r * _C5)
    if -_EXP_NORMAL < x < _EXP_NORMAL:
        scale = _from_bits(_bits(_EXP_HI[j]) + (m << 52))
        return scale + scale * tmp
    if x > 0.0:                                       # 2^m alone would overflow
        scale = _from_bits(_bits(_EXP_HI[j]) + ((m - 1) << 52))
        return 2.0 * (scale + scale * tmp)
    scale = _from_bits(_bits(_EXP_HI[j]) + ((m + 1000) << 52))    # a subnormal result
    return (scale + scale * tmp) * _TWOM1000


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
    if not (-_EXP_NORMAL < x < _EXP_NORMAL):
        if x != x:
            return x + x
        if x > _O_THRESHOLD:
            return float("inf")
        if x < _U_THRESHOLD:
            return 0.0
    kd = _N_OVER_LN2 * x + _ROUND_SHIFT
    k = _bits_py(kd) - _ROUND_SHIFT_BITS
    kd -= _ROUND_SHIFT
    r = x + kd * _NEG_LN2_HI_N + kd * _NEG_LN2_LO_N
    j = k & (_EXP_N - 1)
    m = k >> _EXP_TABLE_BITS
    r2 = r * r
    tmp = float(_EXP_TAIL[j]) + r + r2 * (_C2 + r * _C3) + r2 * r2 * (_C4 + r * _C5)
    hi = _bits_py(float(_EXP_HI[j]))
    if -_EXP_NORMAL < x < _EXP_NORMAL:
        scale = _from_bits_py(hi + (m << 52))
        return scale + scale * tmp
    if x > 0.0:
        scale = _from_bits_py(hi + ((m - 1) << 52))
        return 2.0 * (scale + scale * tmp)
    scale = _from_bits_py(hi + ((m + 1000) << 52))
    return (scale + scale * tmp) * _TWOM1000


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
