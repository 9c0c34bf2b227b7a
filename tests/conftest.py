"""Shared fixtures. Plain data and helpers live in ``_shared.py`` and ``_analysis_data.py``.

``pytest -m "not slow"`` skips the end-to-end runs (reproduce, tuning, Dask, the wheel): the
quick loop while editing; the full suite is the README's ``python -m pytest``.
"""

from __future__ import annotations

from pathlib import Path

import pytest
from _shared import DOCS, MINI, ROOT, run_hcvstr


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
