"""Memory safety of the compiled loops: every index within bounds on every path of the matrix.

The matrix (``tests/_bounds_matrix.py``: every preset × parameters × 8 or 4 moves × a static
maze, moving obstacles or a phase's layout change × ``model_memory`` 0, 1, 2 × no lesion, each
lesion, each lesion from a later phase) runs in one subprocess under ``NUMBA_BOUNDSCHECK=1``,
which compiles the loops again with every array access checked (and negative indices refused),
in a cache directory of its own: the bounds-checked machine code never reaches the normal
cache. Compiling is most of its cost (about 4 minutes of CPU, 1764 short runs included).

How it was checked to catch a slip: with the store's first-try test of Dyna-Q+ put back as it
was (``total[s, a] == 1`` after ``forget``), 30 of the 252 ``dyna-q-plus`` runs failed with
``IndexError``, every one with ``model_memory = 1`` (where the unchecked loop crashed, exit
139); with the sweep's guard ``k >= 0`` removed before it records a branch's state
(``succ[x, -1]``, which numba's own check lets wrap around to the last slot), 234 of the 252
``vte-dyna-q`` runs failed.
"""

from __future__ import annotations

import os
import subprocess
import sys

import pytest
from _shared import ROOT


@pytest.mark.slow
def test_every_compiled_index_is_in_bounds_across_the_matrix(tmp_path):
    # NUMBA_OPT=0: an index is checked whatever LLVM's optimisation level (at 0 none of the
    # checks can be optimised away), and the matrix takes 77 s of CPU instead of 92
    env = {**os.environ, "NUMBA_BOUNDSCHECK": "1", "NUMBA_CACHE_DIR": str(tmp_path / "cache"),
           "NUMBA_OPT": "0",
           "PYTHONPATH": os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")])}
    done = subprocess.run([sys.executable, str(ROOT / "tests" / "_bounds_matrix.py")], cwd=ROOT,
                          env=env, capture_output=True, text=True, timeout=3600)
    assert done.returncode == 0, (f"exit {done.returncode}\n{done.stdout[-4000:]}"
                                  f"\n{done.stderr[-4000:]}")
    last = done.stdout.strip().splitlines()[-1]
    assert "checked 1764 runs (no wraparound)" in last and last.endswith("0 failed"), last
