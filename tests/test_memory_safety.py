"""Memory safety of the compiled loops: every index within bounds on every path of the matrix.

The matrix (``tests/_bounds_matrix.py``: every preset × parameters × 8 or 4 moves × a static
maze, moving obstacles or a phase's layout change × ``model_memory`` 0, 1, 2 × no lesion, each
lesion, each lesion from a later phase) runs in one subprocess under ``NUMBA_BOUNDSCHECK=1``,
which compiles the loops again with every array access checked (and negative indices refused),
in a cache directory of its own: the bounds-checked machine code never reaches the normal
cache. Compiling is most of its cost (about 85 s of CPU, 252 short runs a preset included).
With pytest-xdist on the full suite it starts in the background before the workers
(``tests/conftest.py``) and the test reads its result.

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
import time
from pathlib import Path

import pytest
from _shared import BACKGROUND_ENV, ROOT, bounds_matrix_command


@pytest.mark.slow
def test_every_compiled_index_is_in_bounds_across_the_matrix(tmp_path):
    returncode, stdout, stderr = _matrix_result(tmp_path)
    assert returncode == 0, f"exit {returncode}\n{stdout[-4000:]}\n{stderr[-4000:]}"
    last = stdout.strip().splitlines()[-1]
    from hcvstr.rat import PRESETS

    # 252 runs a preset: {defaults, flipped} × lesions, × moves × mazes × model_memory
    assert f"checked {252 * len(PRESETS)} runs (no wraparound)" in last, last
    assert last.endswith("0 failed"), last


def _matrix_result(tmp_path: Path) -> tuple[int, str, str]:
    """The matrix's exit status, stdout and stderr: from the run ``tests/conftest.py`` started
    in the background before the xdist workers (when it did), else run here."""
    background = os.environ.get(BACKGROUND_ENV)
    job = Path(background) / "bounds-matrix" if background else None
    if job is not None and (job / "started").exists():
        deadline = time.monotonic() + 3600
        while not (job / "returncode").exists():
            assert time.monotonic() < deadline, "the background bounds matrix did not finish"
            time.sleep(0.5)
        return (int((job / "returncode").read_text()), (job / "stdout").read_text(),
                (job / "stderr").read_text())
    argv, env = bounds_matrix_command(tmp_path / "cache")
    done = subprocess.run(argv, cwd=ROOT, env=env, capture_output=True, text=True, timeout=3600)
    return done.returncode, done.stdout, done.stderr
