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


def pytest_configure(config):
    """With pytest-xdist, compile the model once before the workers start.

    On an empty cache (a fresh clone, or after a compiled module changed) every worker would
    otherwise compile both episode loops itself, at the same time: the same minute of CPU per
    loop and worker, for one cache. Here the two loops compile side by side, one process each,
    and the workers load them. Without xdist the one process compiles on first use as before.
    """
    if hasattr(config, "workerinput") or not config.getoption("numprocesses", None):
        return
    if config.getoption("collectonly"):
        return
    from hcvstr.cohort import compiled_code_is_cold

    if not compiled_code_is_cold():
        return
    started = time.monotonic()
    path = os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")])
    env = {**os.environ, "PYTHONPATH": path}
    procs = [subprocess.Popen([sys.executable, "-c", WARM, MINI, loop], cwd=ROOT, env=env,
                              stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
             for loop in ("general", "habit")]
    for loop, proc in zip(("general", "habit"), procs, strict=True):
        out, _ = proc.communicate()
        if proc.returncode != 0:      # the tests that run the model will show what is wrong
            sys.stderr.write(f"compiling the {loop} loop before the workers failed:\n{out}\n")
    sys.stderr.write(f"compiled the model for the workers in {time.monotonic() - started:.0f} s\n")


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
