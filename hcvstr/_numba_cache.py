"""numba's on-disk cache of the compiled model, dropped when any compiled source changed.

numba keys a cached function on its own file only (modification time and size), but the episode
loops of :mod:`hcvstr.rat` (its general and habit variants), and the model functions of
:mod:`hcvstr.hippocampus`, inline helpers from the other brain-area modules: after an edit (or a
``git pull`` into an editable install) the loop's cache would silently keep the old helpers. A
stamp of all their sources, kept beside the cache in ``hcvstr/__pycache__``, guards against that.

The check runs once per process, when the work starts and before any compiled function can run:
:class:`hcvstr.hippocampus.Hippocampus` calls :func:`ensure_fresh` (every :class:`~hcvstr.rat.Rat`
builds one), and so do the cohort runner before it starts its workers and the CLI before it tells
whether the model must be compiled. ``import hcvstr`` does not: an import writes nothing. The
compiled step of :class:`hcvstr.worlds.GridWorld` (the Gymnasium environment's) uses
``worlds.py`` alone, which numba's own stamp covers.
"""

from __future__ import annotations

# basic
import hashlib
from pathlib import Path

__all__ = ["SOURCES", "LOOPS", "PACKAGE_DIR", "source_digest", "purge_if_stale", "ensure_fresh"]

#: The modules whose code the compiled functions contain (directly or inlined).
SOURCES = ("worlds.py", "hippocampus.py", "ventral_striatum.py", "dorsal_striatum.py",
           "_pipeline.py", "rat.py", "portable_math.py")

#: The compiled episode loops (``module.function``), the last functions a run compiles: their
#: cache entries tell a warm cache (``hcvstr.cohort.compiled_code_is_cold``); a test checks
#: that each is a cached numba function.
LOOPS = ("rat.run_block", "rat.run_block_habit")

#: The installed package's folder (numba's in-tree cache is its ``__pycache__``).
PACKAGE_DIR = Path(__file__).resolve().parent

#: The stamp's file name in ``__pycache__``.
STAMP = "compiled-sources.sha256"

_checked = False


def source_digest(package_dir: Path = PACKAGE_DIR) -> str:
    """SHA-256 of the compiled modules' sources, in the order of :data:`SOURCES`."""
    return hashlib.sha256(b"".join((package_dir / f).read_bytes() for f in SOURCES)).hexdigest()


def purge_if_stale(package_dir: Path = PACKAGE_DIR) -> bool:
    """Delete numba's cache files in ``package_dir/__pycache__`` unless the stamp matches.

    Returns
    -------
    bool
        Whether the cache was purged (and the new stamp written). A read-only install changes
        nothing (numba then caches elsewhere or not at all) and returns ``False``.
    """
    digest = source_digest(package_dir)
    cache = package_dir / "__pycache__"
    stamp = cache / STAMP
    try:
        if stamp.read_text() == digest:
            return False
    except OSError:
        pass
    try:
        cache.mkdir(exist_ok=True)
        for f in list(cache.glob("*.nbi")) + list(cache.glob("*.nbc")):
            f.unlink(missing_ok=True)
        stamp.write_text(digest)
    except OSError:
        return False
    return True


def ensure_fresh() -> None:
    """:func:`purge_if_stale` for the installed package, once per process (then a no-op)."""
    global _checked
    if not _checked:
        _checked = True
        purge_if_stale(PACKAGE_DIR)
