"""hcvstr: brain-inspired models of rat navigation and deliberation.

The model of Huang, Zhang & Ruan (2024), *Biomimetics* 9:315 — Dyna-Q whose action selection runs
hippocampal forward sweeps (vicarious trial and error) whose depth is set by a ventral-striatal
decision-certainty signal, with a decaying ε-greedy fallback — and the baselines it is compared
with, built from one module per brain area:

- :mod:`hcvstr.worlds` — grid mazes, the eight moves, rewards, moving obstacles;
- :mod:`hcvstr.hippocampus` — place cells, the count transition model, replay store, theta sweeps;
- :mod:`hcvstr.ventral_striatum` — softmax decision certainty and the sweep's stop rule;
- :mod:`hcvstr.dorsal_striatum` — habit Q values, TD rules, ε-greedy action choice;
- :mod:`hcvstr.rat` — the areas wired into one agent (seven presets, lesions), compiled loop.
"""

import hashlib as _hashlib
import os as _os
import sys as _sys
from pathlib import Path as _Path

# OpenBLAS (numpy's BLAS) keeps each idle worker thread spinning for 2**28 cycles after a
# threaded call. Between the calls of a statistics fit that spin is pure CPU taken from the other
# processes (`hcvstr analyze --jobs`, the cohort's workers): the logistic GEE and mixed model of
# huang2024_static used 17.7 s of CPU with the default and 8.5 s with the shortest spin, their
# numbers identical bit for bit (the timeout sets how a thread waits, not what it computes).
# Read once, when numpy loads OpenBLAS; a value the user set is kept.
if "numpy" not in _sys.modules:
    _os.environ.setdefault("OPENBLAS_THREAD_TIMEOUT", "4")


def _purge_stale_compiled_code() -> None:
    """Drop numba's on-disk cache when any compiled module's source changed.

    numba keys a cached function on its own file only, but the episode loop inlines helpers
    from every brain-area module: after an edit (or a ``git pull`` into an editable install)
    the loop's cache would silently keep the old helpers. A stamp of all their sources guards
    against that.
    """
    here = _Path(__file__).resolve().parent
    sources = ("worlds.py", "hippocampus.py", "ventral_striatum.py", "dorsal_striatum.py",
               "_pipeline.py", "rat.py")
    digest = _hashlib.sha256(b"".join((here / f).read_bytes() for f in sources)).hexdigest()
    cache = here / "__pycache__"
    stamp = cache / "compiled-sources.sha256"
    try:
        if stamp.read_text() == digest:
            return
    except OSError:
        pass
    try:
        cache.mkdir(exist_ok=True)
        for f in list(cache.glob("*.nbi")) + list(cache.glob("*.nbc")):
            f.unlink(missing_ok=True)
        stamp.write_text(digest)
    except OSError:  # a read-only install: numba then caches elsewhere or not at all
        pass


_purge_stale_compiled_code()


def _source_checkout_subpackages() -> None:
    """In a source checkout, find ``hcvstr.analysis`` and ``hcvstr.protocols`` at the top level.

    An installed hcvstr (a wheel, or ``pip install -e .``, whose import finder follows the
    ``package-dir`` map of ``pyproject.toml``) ships ``analysis/`` and ``protocols/`` as
    ``hcvstr.analysis`` and ``hcvstr.protocols``. Run from a checkout with ``PYTHONPATH`` set to
    it instead, only ``hcvstr/`` itself would be found (or, worse, another checkout's editable
    install); a finder for exactly those two names maps them to this checkout's folders, and
    nothing else of the checkout becomes importable.
    """
    root = _Path(__file__).resolve().parents[1]
    mapped = {"hcvstr.analysis": root / "analysis", "hcvstr.protocols": root / "protocols"}
    if not ((root / "pyproject.toml").is_file()
            and all((d / "__init__.py").is_file() for d in mapped.values())):
        return
    import importlib.abc
    import importlib.util
    import sys

    class _CheckoutFinder(importlib.abc.MetaPathFinder):
        def find_spec(self, name, path=None, target=None):
            folder = mapped.get(name)
            if folder is None:
                return None
            return importlib.util.spec_from_file_location(
                name, folder / "__init__.py", submodule_search_locations=[str(folder)])

    sys.meta_path.insert(0, _CheckoutFinder())


_source_checkout_subpackages()

def _register_with_gymnasium() -> None:
    """Register ``hcvstr/GridMaze-v0`` with Gymnasium, without importing Gymnasium here.

    Importing gymnasium costs about 0.4 s, and Gymnasium ≥ 1.0 no longer loads plugins' entry
    points. So: if gymnasium is already imported, register now; otherwise a one-shot import
    hook registers it right after ``import gymnasium`` runs. The registration names the entry
    point as a string, so ``hcvstr.gym`` itself is imported only by ``gymnasium.make``.
    """
    import sys

    def register(gymnasium) -> None:
        if "hcvstr/GridMaze-v0" not in gymnasium.registry:
            gymnasium.register(id="hcvstr/GridMaze-v0", entry_point="hcvstr.gym:GridMazeEnv")

    if "gymnasium" in sys.modules:
        register(sys.modules["gymnasium"])
        return
    import importlib.abc
    import importlib.util

    class _AfterGymnasium(importlib.abc.MetaPathFinder):
        def find_spec(self, name, path=None, target=None):
            if name != "gymnasium":
                return None
            sys.meta_path.remove(self)
            spec = importlib.util.find_spec(name)
            if spec is None or spec.loader is None or not hasattr(spec.loader, "exec_module"):
                return spec
            run = spec.loader.exec_module

            def exec_module(module):
                run(module)
                register(module)

            spec.loader.exec_module = exec_module
            return spec

    sys.meta_path.insert(0, _AfterGymnasium())


_register_with_gymnasium()

from .params import AgentParams, ConfigError, RewardParams  # noqa: E402
from .rat import PRESETS, Episode, History, Lesion, Rat  # noqa: E402
from .worlds import ACTIONS, GridWorld, Mover, parse_layout  # noqa: E402

__version__ = "0.1.0"

__all__ = [
    "ACTIONS",
    "AgentParams",
    "ConfigError",
    "Episode",
    "GridWorld",
    "History",
    "Lesion",
    "Mover",
    "PRESETS",
    "Rat",
    "RewardParams",
    "parse_layout",
    "__version__",
]
