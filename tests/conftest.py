"""Shared fixtures. Plain data and helpers live in ``_shared.py`` and ``_analysis_data.py``.

``pytest -m "not slow"`` skips the end-to-end runs (reproduce, tuning, Dask, the wheel): the
quick loop while editing; the full suite is the README's ``python -m pytest``.
"""

from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path

import pytest
from _shared import DOCS, MINI, ROOT, run_hcvstr

#: Compiles one of the two episode loops into numba's cache (``general`` or ``habit``).
WARM = """
import sys
from hcvstr.cohort import warm_up
from hcvstr.protocol import parse_protocol
text = sys.argv[1]
if sys.argv[2] == "habit":
    text = text.replace('algorithm = "vte-dyna-q"', 'algorithm = "sarsa"')
warm_up(parse_protocol(text, source="warm-up.toml"))
"""


#: Runs a background check's command, then writes its exit status (the test waits for it).
JOB = """
import os, subprocess, sys
job, argv = sys.argv[1], sys.argv[2:]
with open(os.path.join(job, "stdout"), "w") as out, open(os.path.join(job, "stderr"), "w") as err:
    code = subprocess.run(argv, stdout=out, stderr=err).returncode
with open(os.path.join(job, "returncode.tmp"), "w") as f:
    f.write(str(code))
os.replace(os.path.join(job, "returncode.tmp"), os.path.join(job, "returncode"))
"""

_background: list[subprocess.Popen] = []


def _whole_suite(config) -> bool:
    """Whether this run is the full suite (no -m, -k or paths): the background checks' tests
    are then collected for sure."""
    return (not config.getoption("markexpr") and not config.getoption("keyword")
            and config.args_source == pytest.Config.ArgsSource.TESTPATHS)


def _start_background(config) -> None:
    """Start the bounds-checked matrix (its own cache, its own compilation) in the background.

    Its test (``tests/test_memory_safety.py``) waits for the result instead of running it; on
    two cores the matrix then fills the core the habit loop's compilation leaves free, and the
    longest test no longer ends the run on one worker.
    """
    import tempfile

    from _shared import BACKGROUND_ENV, bounds_matrix_command

    root = Path(tempfile.mkdtemp(prefix="hcvstr-tests-background-"))
    config._hcvstr_background = root
    os.environ[BACKGROUND_ENV] = str(root)     # the workers inherit it
    job = root / "bounds-matrix"
    job.mkdir()
    argv, env = bounds_matrix_command(root / "bounds-cache")
    _background.append(subprocess.Popen([sys.executable, "-c", JOB, str(job), *argv], cwd=ROOT,
                                        env=env, start_new_session=True))
    (job / "started").touch()


def pytest_configure(config):
    """With pytest-xdist, compile the model once before the workers start.

    On an empty cache (a fresh clone, or after a compiled module changed) every worker would
    otherwise compile both episode loops itself, at the same time: the same minute of CPU per
    loop and worker, for one cache. Here the two loops compile side by side, one process each,
    and the workers load them. Without xdist the one process compiles on first use as before.
    On the full suite the bounds-checked matrix starts in the background as soon as a core is
    free (:func:`_start_background`).
    """
    if hasattr(config, "workerinput") or not config.getoption("numprocesses", None):
        return
    if config.getoption("collectonly"):
        return
    from hcvstr.cohort import compiled_code_is_cold

    background = _whole_suite(config)
    if not compiled_code_is_cold():
        if background:
            _start_background(config)
        return
    started = time.monotonic()
    path = os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")])
    env = {**os.environ, "PYTHONPATH": path}
    procs = {loop: subprocess.Popen([sys.executable, "-c", WARM, MINI, loop], cwd=ROOT, env=env,
                                    stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
             for loop in ("general", "habit")}
    # the habit loop compiles in about half the general loop's time: the matrix takes its core
    out = procs["habit"].communicate()[0]
    if procs["habit"].returncode != 0:      # the tests that run the model will show what is wrong
        sys.stderr.write(f"compiling the habit loop before the workers failed:\n{out}\n")
    if background:
        _start_background(config)
    out = procs["general"].communicate()[0]
    if procs["general"].returncode != 0:
        sys.stderr.write(f"compiling the general loop before the workers failed:\n{out}\n")
    sys.stderr.write(f"compiled the model for the workers in {time.monotonic() - started:.0f} s\n")


def pytest_unconfigure(config):
    """Stop a background check that is still running (an interrupted run) and clean up."""
    import shutil
    import signal

    for proc in _background:
        if proc.poll() is None:           # the wrapper and the matrix: one process group
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    root = getattr(config, "_hcvstr_background", None)
    if root is not None:
        shutil.rmtree(root, ignore_errors=True)


def pytest_collection_modifyitems(config, items):
    """The slow tests first (stable order otherwise), so that xdist's workers do not end on one.

    Deterministic, as xdist requires: every worker collects the same order.
    """
    items.sort(key=lambda item: item.get_closest_marker("slow") is None)


@pytest.fixture(scope="session")
def root() -> Path:
    """The repository's root directory."""
    return ROOT


@pytest.fixture(scope="session")
def docs() -> Path:
    """The ``docs/`` directory."""
    return DOCS


@pytest.fixture
def mini(tmp_path) -> Path:
    """The tiny protocol (``_shared.MINI``) written to ``mini.toml``."""
    path = tmp_path / "mini.toml"
    path.write_text(MINI)
    return path


@pytest.fixture
def bad(tmp_path) -> Path:
    """The tiny protocol with a goal the maze does not have (``bad.toml``)."""
    path = tmp_path / "bad.toml"
    path.write_text(MINI.replace('goal = "A"', 'goal = "D"'))
    return path


@pytest.fixture(scope="session")
def cli():
    """Run ``python -m hcvstr ARGS`` in a subprocess: ``cli("list", cwd=..., timeout=...)``."""
    return run_hcvstr
