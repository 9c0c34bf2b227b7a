"""The copy-propagation pipeline cannot break hcvstr: when numba's internals are not what
``hcvstr/_pipeline.py`` expects, the loops compile with numba's standard pipeline, with one
warning, and the results are the same bit for bit.

Each case runs in a fresh interpreter (the pipeline is chosen when hcvstr is imported, and
numba compiles a loop once per process); the internals are broken there before hcvstr is
imported.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap

import numpy as np
import pytest
from _shared import MINI, ROOT

#: Prints what the pipeline module chose and the warnings it gave, as JSON.
REPORT = """
import json, warnings
warnings.simplefilter("always")
with warnings.catch_warnings(record=True) as caught:
    warnings.simplefilter("always")
    {body}
from hcvstr import _pipeline
print(json.dumps(dict(
    pipeline=_pipeline.Propagating.__module__ + "." + _pipeline.Propagating.__qualname__,
    propagates=_pipeline.propagates(), result=locals().get("result"),
    warnings=[[w.category.__name__, str(w.message)] for w in caught
              if w.category.__name__ == "PipelineFallbackWarning"])))
"""

#: A small loop with an inlined helper that binds an array argument: what the pass removes.
PROBE = """
import numpy as np
from numba import njit
from hcvstr._pipeline import Propagating

@njit(inline="always")
def twice(values, i):
    copy = values
    return copy[i] * 2.0

@njit(pipeline_class=Propagating)
def total(values):
    acc = 0.0
    for i in range(values.shape[0]):
        acc += twice(values, i)
    return acc

result = total(np.arange(5.0))
"""

#: apply_copy_propagate with numba's signature, failing when the pass calls it.
FAILING_PASS = """
import numba.core.ir_utils as iu
def apply_copy_propagate(blocks, in_copies, name_var_table, typemap, calltypes,
                         save_copies=None):
    raise RuntimeError("planted failure")
iu.apply_copy_propagate = apply_copy_propagate
"""


def _run(setup: str, body: str = "import hcvstr", env: dict | None = None,
         timeout: float = 120) -> dict:
    code = setup + REPORT.format(body=textwrap.indent(body, "    ").strip())
    full_env = {k: v for k, v in os.environ.items() if k != "HCVSTR_STANDARD_PIPELINE"}
    full_env.update(env or {})
    done = subprocess.run([sys.executable, "-c", code], cwd=ROOT, env=full_env,
                          capture_output=True, text=True, timeout=timeout)
    assert done.returncode == 0, done.stderr
    return json.loads(done.stdout.strip().splitlines()[-1])


def test_with_numbas_internals_as_expected_the_pass_is_used_without_a_warning():
    got = _run("", PROBE)
    assert got["propagates"] and got["warnings"] == [] and got["result"] == 20.0
    assert got["pipeline"].startswith("hcvstr._pipeline.")


@pytest.mark.parametrize("broken, named", [
    ("import numba.core.typed_passes as m\ndel m.PreLowerStripPhis\n",
     "numba.core.typed_passes.PreLowerStripPhis is missing"),
    ("import numba.core.ir_utils as m\nm.copy_propagate = lambda blocks: None\n",
     "ir_utils.copy_propagate(blocks) is not (blocks, typemap, ...)"),
])
def test_missing_or_changed_internals_fall_back_at_import_with_one_warning(broken, named):
    got = _run(broken, "import hcvstr\nimport hcvstr.rat")
    assert got["pipeline"] == "numba.core.compiler.Compiler" and not got["propagates"]
    assert len(got["warnings"]) == 1
    category, message = got["warnings"][0]
    assert named in message and "results are identical, only slower" in message


def test_a_pass_failing_at_compile_time_falls_back_to_the_standard_pipeline():
    got = _run(FAILING_PASS, PROBE)
    assert got["result"] == 20.0 and not got["propagates"]
    assert len(got["warnings"]) == 1
    assert "compiling total" in got["warnings"][0][1]
    assert "planted failure" in got["warnings"][0][1]


def test_the_environment_variable_chooses_the_standard_pipeline_quietly():
    got = _run("", PROBE, env={"HCVSTR_STANDARD_PIPELINE": "1"})
    assert got["pipeline"] == "numba.core.compiler.Compiler"
    assert got["warnings"] == [] and got["result"] == 20.0


#: Both compiled loops: dyna-q runs the habit loop, vte-dyna-q the general one.
#: The general loop only (every wiring): the sweeping rat of the tiny protocol, its lesioned
#: group (which runs the habit loop) left out.
GENERAL_LOOP = MINI.replace('[[groups]]\nname = "lesion"\nlesion = { hippocampus = 1.0 }\n', '')

RUN = """
import numpy as np
from hcvstr.cohort import run_protocol
from hcvstr.protocol import parse_protocol
ds = run_protocol(parse_protocol({text!r}, source="general-loop.toml"))
np.savez({out!r}, **{{name: ds[name].values for name in ds.data_vars
                     if ds[name].dtype.kind in "biuf"}})
result = sorted(ds.data_vars)
"""


@pytest.mark.slow
def test_the_standard_pipeline_gives_the_same_bits(tmp_path):
    """The general loop compiled by numba's standard pipeline (in its own cache) against this
    process's (the pass): every numeric variable equal, NaN where NaN.

    The standard pipeline is chosen by the environment variable: it is the pipeline a fallback
    compiles with (the tests above show that a failing pass or changed internals end there;
    a planted failure here would type the loop twice for nothing). The general loop is the
    one with every wiring; the habit loop is the same source specialised at compile time
    (the bounds-checked matrix compiles both). Compiled at ``NUMBA_OPT=0``: without fastmath
    LLVM's optimisation level changes no result, so the comparison shows that too, at about
    half the compilation's CPU.
    """
    from hcvstr.cohort import run_protocol
    from hcvstr.protocol import parse_protocol

    assert "lesion" not in GENERAL_LOOP and 'algorithm = "vte-dyna-q"' in GENERAL_LOOP
    out = tmp_path / "standard.npz"
    got = _run("", RUN.format(text=GENERAL_LOOP, out=str(out)), timeout=1200,
               env={"NUMBA_CACHE_DIR": str(tmp_path / "cache"), "HCVSTR_STANDARD_PIPELINE": "1",
                    "NUMBA_OPT": "0"})
    assert got["pipeline"] == "numba.core.compiler.Compiler" and not got["propagates"]
    mine = run_protocol(parse_protocol(GENERAL_LOOP, source="general-loop.toml"))
    with np.load(out) as standard:
        assert sorted(standard.files) and set(standard.files) <= set(got["result"])
        for name in standard.files:
            np.testing.assert_array_equal(standard[name], mine[name].values, err_msg=name)
