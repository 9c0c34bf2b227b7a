"""The portable exp and log: accurate to 1 ulp, the same bits as their pure-Python references,
and the only exponentials and logarithms in the compiled model (no C-library call, no fused
multiply-add), so that a run gives the same bits on every machine."""

from __future__ import annotations

import math
import re
import struct
from decimal import Decimal, localcontext

import numpy as np
import pytest
from numba import njit

from hcvstr import portable_math as pm
from hcvstr.hippocampus import belief
from hcvstr.ventral_striatum import CERT_ENTROPY, CERT_MARGIN, certainty, certainty_bound

#: fdlibm's bound for exp and log, and what the tests hold them to: below one unit in the last
#: place of the true value (measured here: 0.85 ulp at worst on these inputs).
ULP_BOUND = 1.0

HAND_EXP = [0.0, -0.0, 1.0, -1.0, 0.5, -0.5, 0.34657359027997264, 0.3465735902799727,
            0.6931471805599453, -0.6931471805599453, 1.0397207708399179, 2.0, 10.0, 20.0, 100.0,
            -100.0, 700.0, 709.0, 709.78, 709.782712893384, -700.0, -708.39, -708.4, -709.0,
            -720.0, -740.0, -745.0, -745.13, 1e-300, -1e-300, 5e-324, 2.0 ** -28, -(2.0 ** -28),
            2.0 ** -30, 1e-10, -1e-10, 0.1, -0.1, 3.0, -3.0, 0.0005, -36.7]
HAND_LOG = [1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 0.5, 0.25, 1.5, math.e, 10.0, 0.1,
            1.0 + 2.0 ** -52, 1.0 - 2.0 ** -53, 1.0 + 2.0 ** -21, 1.0 + 2.0 ** -20,
            1.0 - 2.0 ** -21, 0.7071067811865476, 1.4142135623730951, 1.4142135623730950,
            1e-300, 1e300, 1.7976931348623157e308, 2.2250738585072014e-308, 5e-324, 1e-310,
            123456.789, 0.999, 1.001]


def _bits(x: float) -> int:
    return struct.unpack("<q", struct.pack("<d", x))[0]


def _ulp_error(value: float, true: Decimal) -> float:
    """|value − true| in units of the last place of the true value."""
    ulp = Decimal(math.ulp(float(true)))
    return float(abs(Decimal(value) - true) / ulp)


def _random_exp_args(n: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return np.concatenate([rng.uniform(-745.0, 709.7, n), rng.uniform(-3.0, 3.0, n),
                           rng.uniform(-1e-6, 1e-6, n // 10),
                           -rng.exponential(2.0, n)])          # the softmax's β·(v − max) ≤ 0


def _random_log_args(n: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return np.concatenate([np.exp(rng.uniform(-700.0, 700.0, n)), rng.uniform(0.5, 2.0, n),
                           rng.uniform(1.0, 8.0, n),             # the entropy's log z, z ∈ [1, n]
                           rng.uniform(1e-320, 1e-308, n // 10)])  # subnormals


@njit
def _exp_loop(x):
    out = np.empty_like(x)
    for i in range(x.shape[0]):
        out[i] = pm.exp(x[i])
    return out


@njit
def _log_loop(x):
    out = np.empty_like(x)
    for i in range(x.shape[0]):
        out[i] = pm.log(x[i])
    return out


def test_exp_is_within_one_ulp_of_the_true_value():
    xs = HAND_EXP + list(_random_exp_args(1500, 1))
    with localcontext() as ctx:
        ctx.prec = 60
        worst = max(_ulp_error(pm.exp_reference(x), Decimal(x).exp()) for x in xs)
    assert worst < ULP_BOUND, worst


def test_log_is_within_one_ulp_of_the_true_value():
    xs = HAND_LOG + list(_random_log_args(1500, 2))
    with localcontext() as ctx:
        ctx.prec = 60
        worst = max(_ulp_error(pm.log_reference(x), Decimal(x).ln()) for x in xs)
    assert worst < ULP_BOUND, worst


def test_they_agree_with_the_c_library_to_one_ulp():
    for x in HAND_EXP + list(_random_exp_args(2000, 3)):
        m = math.exp(x)
        assert abs(pm.exp_reference(x) - m) <= math.ulp(m), x
    for x in HAND_LOG + list(_random_log_args(2000, 4)):
        m = math.log(x)
        assert abs(pm.log_reference(x) - m) <= math.ulp(m), x


@pytest.mark.parametrize("seed", [5, 6])
def test_compiled_functions_give_the_references_bits(seed):
    """Scalar calls, an inlined loop and exp_array: every bit as the pure-Python algorithm."""
    xe = np.concatenate([np.array(HAND_EXP), _random_exp_args(20000, seed)])
    xl = np.concatenate([np.array(HAND_LOG), _random_log_args(20000, seed)])
    ref_e = np.array([pm.exp_reference(x) for x in xe])
    ref_l = np.array([pm.log_reference(x) for x in xl])
    for got in (_exp_loop(xe), pm.exp_array(xe)):
        assert np.array_equal(got.view(np.int64), ref_e.view(np.int64))
    assert np.array_equal(_log_loop(xl).view(np.int64), ref_l.view(np.int64))
    for x in HAND_EXP:
        assert _bits(pm.exp(x)) == _bits(pm.exp_reference(x)), x
    for x in HAND_LOG:
        assert _bits(pm.log(x)) == _bits(pm.log_reference(x)), x


def test_special_values():
    inf, nan = math.inf, math.nan
    for f in (pm.exp, pm.exp_reference):
        assert f(0.0) == 1.0 and f(-0.0) == 1.0
        assert f(inf) == inf and f(-inf) == 0.0 and math.isnan(f(nan))
        assert f(709.79) == inf and f(-745.14) == 0.0 and f(-745.13) == 5e-324
        assert f(709.782712893384) == 1.7976931348622732e308        # the largest finite result
    for f in (pm.log, pm.log_reference):
        assert f(1.0) == 0.0 and f(0.0) == -inf and f(-0.0) == -inf
        assert f(inf) == inf and math.isnan(f(-1.0)) and math.isnan(f(nan))
        assert f(5e-324) == math.log(5e-324)
    assert pm.exp_array(np.zeros((2, 3))).shape == (2, 3)


def test_the_known_exact_values():
    """Powers of two and e's integer powers where the algorithm is exact or correctly rounded."""
    for k in range(-20, 21):
        assert pm.log_reference(2.0 ** k) == k * math.log(2.0) or \
            abs(pm.log_reference(2.0 ** k) - k * math.log(2.0)) <= math.ulp(k * math.log(2.0))
    assert pm.exp(1.0) == 2.718281828459045           # e, correctly rounded
    assert pm.exp(2.0) == math.exp(2.0)
    for j in range(-3, 4):                            # the table's exact powers of two
        assert pm.exp(j * math.log(2.0)) == 2.0 ** j or \
            abs(pm.exp(j * math.log(2.0)) - 2.0 ** j) <= math.ulp(2.0 ** j)


def test_the_exp_table_is_the_correctly_rounded_powers_of_two():
    """Every entry: the nearest double to 2^(j/N), and a tail that brings it within 2^-100."""
    with localcontext() as ctx:
        ctx.prec = 60
        ln2 = Decimal(2).ln()
        for j in range(pm._EXP_N):
            true = (ln2 * j / pm._EXP_N).exp()
            hi = Decimal(float(pm._EXP_HI[j]))
            assert abs(hi - true) <= Decimal(math.ulp(float(pm._EXP_HI[j]))) / 2, j
            tail = Decimal(float(pm._EXP_TAIL[j]))
            assert abs(hi * (1 + tail) - true) < true * Decimal(2) ** -100, j
    assert pm._EXP_HI[0] == 1.0 and pm._EXP_TAIL[0] == 0.0


# ----------------------------------------------------------------------------------------------
# The model's compiled code calls no C-library transcendental and fuses no multiply-add
# ----------------------------------------------------------------------------------------------

#: Calls the LLVM IR of a compiled function may not contain: libm's transcendentals.
_LIBM = re.compile(r"@(llvm\.)?(exp|exp2|expm1|log|log2|log10|log1p|pow|tanh|sinh|cosh|sin|cos|"
                   r"tan|atan|atan2|asin|acos|cbrt|hypot)(\.f64|\.f32|f)?\(")
#: x86 fused multiply-add instructions (FMA3 and FMA4).
_FMA = re.compile(r"\bv?f(n)?m(add|sub)[0-9]*[sp]d\b|\bvfmadd|\bvfmsub|\bvfnmadd|\bvfnmsub")


def _check_compiled(dispatcher) -> None:
    assert dispatcher.signatures, dispatcher
    for sig in dispatcher.signatures:
        llvm = dispatcher.inspect_llvm(sig)
        asm = dispatcher.inspect_asm(sig)
        assert not _LIBM.findall(llvm), (dispatcher, sorted(set(_LIBM.findall(llvm))))
        assert not _FMA.findall(asm), (dispatcher, sorted(set(_FMA.findall(asm))))
        assert not re.search(r"\b(fast|contract|reassoc|afn)\b", llvm.split("attributes #")[0]
                             .replace("fastcc", "")), dispatcher


@njit
def _decision_helpers(values, valid, beta, last_seen, vol, tau):
    a = certainty(values, valid, beta, CERT_MARGIN)
    b = certainty(values, valid, beta, CERT_ENTROPY)
    c = certainty_bound(values, valid, beta)
    d = belief(1.0, 0, 0, last_seen, vol, tau)
    return a + b + c + d


@pytest.mark.slow
def test_decision_helpers_compile_without_libm_or_fma():
    """The certainty (both forms), its bound and the volatility weight, inlined as in the loop
    (slow: about a minute to compile)."""
    values = np.array([0.5, 0.25, 0.0, -1.0, 0.5, 0.125, 0.3, 0.0])
    valid = np.array([True, True, True, False, True, True, True, False])
    out = _decision_helpers(values, valid, 2.0, np.zeros((1, 8)), np.array([50.0, 0.2, 1.0]),
                            100.0)
    assert np.isfinite(out)
    _check_compiled(_decision_helpers)
    for f in (pm.exp, pm.log):        # called from the helpers (not IR-inlined): their own code,
        fresh = njit(f.py_func)       # compiled here (machine code loaded from numba's cache
        fresh(0.75)                   # cannot be inspected: it would pass unseen)
        _check_compiled(fresh)


def test_a_multiply_add_is_not_fused():
    """numba without fastmath rounds a·b + c twice, as Python does (an FMA would round once)."""
    @njit
    def muladd(a, b, c):
        return a * b + c
    a, b, c = 1.0 + 2.0 ** -30, 1.0 - 2.0 ** -30, -1.0      # a·b = 1 − 2^-60: FMA gives −2^-60
    assert muladd(a, b, c) == a * b + c == 0.0
    _check_compiled(muladd)


#: Modules with compiled code; the numpy/math functions their compiled functions may not call.
_COMPILED_MODULES = ("worlds", "hippocampus", "ventral_striatum", "dorsal_striatum", "rat",
                     "portable_math")
_TRANSCENDENTAL = {"exp", "exp2", "expm1", "log", "log2", "log10", "log1p", "power", "pow",
                   "tanh", "sinh", "cosh", "sin", "cos", "tan", "arctan", "arctan2", "atan",
                   "atan2", "arcsin", "arccos", "asin", "acos", "cbrt", "hypot", "float_power"}


def test_no_compiled_function_calls_a_library_transcendental_or_asks_for_fastmath(root):
    """A source check of every compiled function: no ``np.exp``/``math.log``/… (the portable
    ones instead), no ``**`` with a non-integer exponent, no ``fastmath``."""
    import ast
    bad = []
    for name in _COMPILED_MODULES:
        path = root / "hcvstr" / f"{name}.py"
        if not path.exists():                    # a module folded into another
            continue
        tree = ast.parse(path.read_text())
        for fn in ast.walk(tree):
            if not isinstance(fn, ast.FunctionDef):
                continue
            decorators = [ast.unparse(d) for d in fn.decorator_list]
            if not any(d.startswith(("njit", "jit", "numba.")) for d in decorators):
                continue
            bad += [f"{name}.{fn.name}: {d}" for d in decorators if "fastmath" in d]
            for node in ast.walk(fn):
                if (isinstance(node, ast.Attribute) and node.attr in _TRANSCENDENTAL
                        and isinstance(node.value, ast.Name) and node.value.id in ("np", "math")):
                    bad.append(f"{name}.{fn.name}: {node.value.id}.{node.attr}")
                if isinstance(node, ast.BinOp) and isinstance(node.op, ast.Pow) and not (
                        isinstance(node.right, ast.Constant) and isinstance(node.right.value, int)):
                    bad.append(f"{name}.{fn.name}: ** {ast.unparse(node.right)}")
    assert not bad, bad


def test_the_reward_potential_uses_the_portable_exp():
    """Φ = λ·exp(−d²/2σ²) per cell, with the bits of the pure-Python reference."""
    from hcvstr.worlds import GridWorld
    world = GridWorld("#######\n#A...B#\n###C###\n###.###\n###S###\n#######")
    phi, _ = world.goal_arrays("A")
    rp = world.rewards
    g = world.cell("A")
    d2 = (world.cell_x - world.cell_x[g]) ** 2 + (world.cell_y - world.cell_y[g]) ** 2
    sigma = rp.sigma_for(world.width, world.height)
    want = np.array([rp.lam * pm.exp_reference(float(x)) for x in -d2 / (2.0 * sigma * sigma)])
    assert np.array_equal(phi.view(np.int64), want.view(np.int64))
