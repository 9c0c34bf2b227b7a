"""What several test modules share: the repository's paths, a tiny protocol, the command line.

Fixtures built on these are in ``conftest.py``; synthetic datasets for the analysis tests are in
``_analysis_data.py``.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"
PROTOCOLS = ROOT / "protocols"

#: A tiny protocol: a 7 × 5 T-maze, two groups (sham, hippocampal lesion) × 2 rats × 4 episodes.
#: tests/test_protocols.py's expected messages cite its line numbers: keep its lines where
#: they are.
MINI = '''[protocol]
name = "mini"

[maze]
layout = """
#######
#A.C.B#
###.###
###S###
#######
"""
max_steps = 50

[agent]
algorithm = "vte-dyna-q"
alpha = 0.1

[[phases]]
name = "one"
episodes = 4
goal = "A"

[[groups]]
name = "sham"

[[groups]]
name = "lesion"
lesion = { hippocampus = 1.0 }

[cohort]
subjects = 2
seed = 7
'''



def run_hcvstr(*args, cwd=None, timeout=120) -> subprocess.CompletedProcess:
    """Run the command line in a subprocess (``python -m hcvstr``, as the entry point does)."""
    return subprocess.run([sys.executable, "-m", "hcvstr", *map(str, args)], cwd=cwd,
                          capture_output=True, text=True, timeout=timeout)


def run_main(main, args, capsys) -> subprocess.CompletedProcess:
    """Run a command line's ``main(argv)`` in this process, as the entry point would.

    The same result as :func:`run_hcvstr` (exit status, stdout, stderr) in a tenth of the
    time: no interpreter to start and no packages to import again. For checks of what a
    command says and writes; a crash, an import's side effects or the entry point itself need
    the subprocess. argparse's ``SystemExit`` becomes the exit status, as in the shell.
    """
    capsys.readouterr()                                  # what came before is not ours
    try:
        code = main([str(a) for a in args])
    except SystemExit as exit_:
        code = exit_.code if isinstance(exit_.code, int) else 1
    out, err = capsys.readouterr()
    return subprocess.CompletedProcess(list(map(str, args)), code, out, err)


#: Where the slow checks started in the background before the xdist workers write their
#: results (``tests/conftest.py``): a directory, one subdirectory per check.
BACKGROUND_ENV = "HCVSTR_TEST_BACKGROUND"


def bounds_matrix_command(cache: Path) -> tuple[list[str], dict]:
    """The bounds-checked matrix (``tests/_bounds_matrix.py``): its command and environment.

    ``NUMBA_OPT=0``: an index is checked whatever LLVM's optimisation level (at 0 none of the
    checks can be optimised away), and the matrix takes 77 s of CPU instead of 92. A cache of
    its own: bounds-checked machine code must never land in the normal cache.
    """
    import os

    env = {**os.environ, "NUMBA_BOUNDSCHECK": "1", "NUMBA_CACHE_DIR": str(cache),
           "NUMBA_OPT": "0",
           "PYTHONPATH": os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")])}
    return [sys.executable, str(ROOT / "tests" / "_bounds_matrix.py")], env
