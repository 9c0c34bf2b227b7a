"""Where a result was computed: software versions, the CPU, the platform and the git state.

Every dataset (:func:`hcvstr.dataset.combine`) and every reproduction's ``run.json``
(:mod:`hcvstr.studies.runner`) records :func:`environment`, so that two results that differ can be
told apart by what produced them. The simulation's bits do not depend on the CPU or the C library
(:mod:`hcvstr.portable_math`); the statistics' last digits may (``docs/reproduction.md``,
"What is guaranteed across machines").

The git state is that of the checkout hcvstr is imported from (``hcvstr/`` next to a
``pyproject.toml`` at a git work tree's top level); an installed wheel has none.
"""

from __future__ import annotations

# basic
import functools
import platform
import subprocess
import sys
from importlib import metadata
from pathlib import Path

# hcvstr
from . import __version__

__all__ = ["PACKAGES", "OUTPUT_DIRS", "checkout_root", "environment", "git_state",
           "dataset_attrs", "DATASET_ATTRS"]

#: The distributions whose versions are recorded (name as pip knows it).
PACKAGES = ("numpy", "numba", "llvmlite", "scipy", "statsmodels", "pandas", "xarray", "netCDF4")
#: Folders of a checkout whose changes are outputs, not code: ignored by :func:`git_state`'s
#: ``dirty`` (a rerun of ``hcvstr reproduce --update-committed`` rewrites them).
OUTPUT_DIRS = ("reproduction/",)
#: Folders whose untracked files can change what runs (imported code, shipped protocols).
_CODE_DIRS = ("hcvstr/", "analysis/", "protocols/")


def checkout_root() -> Path | None:
    """The git checkout hcvstr runs from, or None (an installed wheel, or no git)."""
    root = Path(__file__).resolve().parents[1]
    if not (root / "pyproject.toml").is_file() or not (root / ".git").exists():
        return None
    return root


def _git(root: Path, *args: str) -> str | None:
    try:
        out = subprocess.run(["git", *args], cwd=root, capture_output=True, text=True,
                             timeout=20)
    except (OSError, subprocess.SubprocessError):
        return None
    return out.stdout if out.returncode == 0 else None


def git_state(root: Path | None = None) -> dict[str, object]:
    """The checkout's commit and whether its code differs from it.

    Parameters
    ----------
    root : Path, optional
        A git work tree (default: :func:`checkout_root`).

    Returns
    -------
    dict
        ``git_commit``: the full hash ("" outside a checkout); ``git_dirty``: True if a tracked
        file outside :data:`OUTPUT_DIRS` is modified (staged or not) or an untracked file lies in
        ``hcvstr/``, ``analysis/`` or ``protocols/``; None when unknown; ``git_changes``: those
        paths (at most 20).
    """
    root = checkout_root() if root is None else root
    head = _git(root, "rev-parse", "HEAD") if root is not None else None
    if head is None:
        return {"git_commit": "", "git_dirty": None, "git_changes": []}
    status = _git(root, "status", "--porcelain", "--untracked-files=all")
    if status is None:
        return {"git_commit": head.strip(), "git_dirty": None, "git_changes": []}
    changes = []
    for line in status.splitlines():
        code, path = line[:2], line[3:].split(" -> ")[-1].strip('"')
        if code == "??":
            if path.startswith(_CODE_DIRS):
                changes.append(path)
        elif code != "!!" and not path.startswith(OUTPUT_DIRS):
            changes.append(path)
    return {"git_commit": head.strip(), "git_dirty": bool(changes), "git_changes": changes[:20]}


def _version(dist: str) -> str:
    try:
        return metadata.version(dist)
    except metadata.PackageNotFoundError:
        return "not installed"


@functools.lru_cache(maxsize=1)
def _cpu_model() -> str:
    try:
        with open("/proc/cpuinfo", encoding="utf-8", errors="replace") as f:
            for line in f:
                if line.startswith(("model name", "Model", "cpu model", "Hardware")):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine() or "unknown"


@functools.lru_cache(maxsize=1)
def _static() -> dict[str, object]:
    libc, libc_version = platform.libc_ver()
    return {"hcvstr_version": __version__,
            "python": platform.python_version(),
            "python_implementation": platform.python_implementation(),
            "versions": {p: _version(p) for p in PACKAGES},
            "cpu_model": _cpu_model(),
            "machine": platform.machine(),
            "platform": platform.platform(),
            "libc": f"{libc} {libc_version}".strip() or "unknown"}


def environment(*, git: bool = True) -> dict[str, object]:
    """Versions, CPU, platform and (with ``git``) the git state of this process.

    Returns
    -------
    dict
        ``hcvstr_version``, ``python``, ``python_implementation``, ``versions`` (each of
        :data:`PACKAGES`; "not installed" if absent), ``cpu_model`` (``/proc/cpuinfo``'s model
        name, else :func:`platform.processor`), ``machine``, ``platform``, ``libc`` (e.g.
        ``"glibc 2.36"``), and :func:`git_state`'s keys.
    """
    env = dict(_static())
    env["versions"] = dict(env["versions"])
    if git:
        env.update(git_state())
    return env


#: The dataset attributes :func:`dataset_attrs` writes: where and with what a run was made.
#: They differ between machines and checkouts but not between two runs on one machine, so
#: comparisons of datasets across machines leave them out (``docs/datasets.md``).
DATASET_ATTRS = ("python_version", *(f"{p.lower()}_version" for p in PACKAGES), "cpu_model",
                 "platform", "libc", "git_commit", "git_dirty")


def dataset_attrs() -> dict[str, str]:
    """:func:`environment` as netCDF attributes (text only): see :data:`DATASET_ATTRS`.

    ``git_dirty`` is ``"yes"``, ``"no"`` or ``"unknown"`` (``"unknown"`` with an empty
    ``git_commit`` outside a checkout).
    """
    env = environment()
    attrs = {"python_version": f"{env['python']} ({env['python_implementation']})"}
    attrs.update({f"{p.lower()}_version": v for p, v in env["versions"].items()})
    dirty = env["git_dirty"]
    attrs.update(cpu_model=env["cpu_model"], platform=env["platform"], libc=env["libc"],
                 git_commit=env["git_commit"],
                 git_dirty="unknown" if dirty is None else "yes" if dirty else "no")
    return attrs


def _main() -> int:  # pragma: no cover - a convenience for bug reports
    import json
    print(json.dumps(environment(), indent=2))
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(_main())
