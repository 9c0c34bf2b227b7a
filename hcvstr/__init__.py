"""hcvstr: brain-inspired models of rat navigation and deliberation.

The model of Huang, Zhang & Ruan (2024), *Biomimetics* 9:315 — Dyna-Q whose action selection runs
hippocampal forward sweeps (vicarious trial and error) whose depth is set by a ventral-striatal
decision-certainty signal, with a decaying ε-greedy fallback — and the baselines it is compared
with, built from one module per brain area:

- :mod:`hcvstr.worlds` — grid mazes, the eight moves, rewards, moving obstacles;
- :mod:`hcvstr.hippocampus` — place cells, the count transition model, replay store, theta sweeps;
- :mod:`hcvstr.ventral_striatum` — softmax decision certainty and the sweep's stop rule;
- :mod:`hcvstr.dorsal_striatum` — habit Q values, TD rules, ε-greedy action choice;
- :mod:`hcvstr.rat` — the areas wired into one agent (eight presets, lesions), compiled loop.
"""

from pathlib import Path as _Path
from typing import TYPE_CHECKING as _TYPE_CHECKING

# Importing hcvstr changes nothing outside the package: no environment variable, no file written,
# no import hook (a test checks it). What must be process-wide is set where the work starts
# (``hcvstr.cli.entry``, the cohort runner; docs/architecture.md, "Process-wide settings"), and
# numba's cache is checked for stale code when the first brain is built (hcvstr._numba_cache).


def _checkout_root() -> _Path | None:
    """The source checkout this package lies in, or ``None`` for an installed package.

    A checkout is a folder with ``pyproject.toml`` beside ``hcvstr/``, ``analysis/`` and
    ``protocols/`` (each with its ``__init__.py``).
    """
    root = _Path(__file__).resolve().parents[1]
    if (root / "pyproject.toml").is_file() and all(
            (root / d / "__init__.py").is_file() for d in ("analysis", "protocols")):
        return root
    return None


# An installed hcvstr (a wheel, or ``pip install -e .``, whose import finder follows the
# ``package-dir`` map of pyproject.toml) ships the top-level folders ``analysis/`` and
# ``protocols/`` as ``hcvstr.analysis`` and ``hcvstr.protocols``. Run from a checkout with
# PYTHONPATH set to it (or ``python -m`` from its root) instead, they are found through the
# package's own search path: the checkout's root is its second entry, after ``hcvstr/``. So a
# checkout imports its own analysis layer, never that of another checkout's editable install
# (whose finder comes after the path finder in sys.meta_path).
if (_root := _checkout_root()) is not None and str(_root) not in __path__:
    __path__.append(str(_root))
del _root

#: The public names, each imported from its module on first use (PEP 562): ``import hcvstr``
#: and ``hcvstr --help`` load neither numpy nor numba.
_EXPORTS = {
    "AgentParams": "params", "ConfigError": "params", "RewardParams": "params",
    "HcvstrWarning": "params", "UnreadParameterWarning": "params",
    "PRESETS": "rat", "Episode": "rat", "History": "rat", "Lesion": "rat", "Rat": "rat",
    "ACTIONS": "worlds", "GridWorld": "worlds", "Mover": "worlds", "parse_layout": "worlds",
}

if _TYPE_CHECKING:
    from .params import (
        AgentParams,
        ConfigError,
        HcvstrWarning,
        RewardParams,
        UnreadParameterWarning,
    )
    from .rat import PRESETS, Episode, History, Lesion, Rat
    from .worlds import ACTIONS, GridWorld, Mover, parse_layout


def __getattr__(name: str):
    """Import a public name (:data:`_EXPORTS`) from its module on first access."""
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    import importlib

    value = getattr(importlib.import_module(f"{__name__}.{module}"), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_EXPORTS))


__version__ = "0.3.0"

__all__ = [
    "ACTIONS",
    "AgentParams",
    "ConfigError",
    "Episode",
    "GridWorld",
    "HcvstrWarning",
    "History",
    "Lesion",
    "Mover",
    "PRESETS",
    "Rat",
    "RewardParams",
    "UnreadParameterWarning",
    "parse_layout",
    "__version__",
]
