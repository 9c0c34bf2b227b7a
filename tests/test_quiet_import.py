"""`import hcvstr` is quiet: no environment variable, no file, no import hook; a checkout still
imports its own `hcvstr.analysis`; numba's stale cache is still dropped, at first use."""

import json
import os
import shutil
import subprocess
import sys

import numpy as np
from _shared import ROOT

#: What the probe records before and after the imports: the environment, the import system's
#: finders and path hooks (as type names), and where the subpackages come from.
PROBE = """
import json, os, sys
before = (dict(os.environ), [repr(type(f)) + repr(f) for f in sys.meta_path],
          [repr(h) for h in sys.path_hooks])
import hcvstr
{more}
after = (dict(os.environ), [repr(type(f)) + repr(f) for f in sys.meta_path],
         [repr(h) for h in sys.path_hooks])
changed = sorted(k for k in set(before[0]) | set(after[0]) if before[0].get(k) != after[0].get(k))
added = [type(f).__module__ for f in sys.meta_path if repr(type(f)) + repr(f) not in before[1]]
print(json.dumps({{"env": changed, "meta_path": before[1] == after[1], "added_finders": added,
                  "path_hooks": before[2] == after[2], "hcvstr": hcvstr.__file__,
                  "numba": "numba" in sys.modules, "numpy": "numpy" in sys.modules}}))
"""


def _checkout_copy(tmp_path):
    """A copy of the checkout's importable part (no caches), as another worktree would be."""
    dst = tmp_path / "checkout"
    ignore = shutil.ignore_patterns("__pycache__", "*.nbi", "*.nbc")
    for folder in ("hcvstr", "analysis", "protocols"):
        shutil.copytree(ROOT / folder, dst / folder, ignore=ignore)
    shutil.copy2(ROOT / "pyproject.toml", dst / "pyproject.toml")
    return dst


def _tree(root):
    """Every file under ``root`` with its modification time (ns), and every folder (``None``)."""
    return {str(p.relative_to(root)): None if p.is_dir() else p.stat().st_mtime_ns
            for p in sorted(root.rglob("*"))}


def _probe(checkout, more="", cwd=None):
    env = {k: v for k, v in os.environ.items()
           if k not in ("OPENBLAS_THREAD_TIMEOUT", "NUMBA_CACHE_DIR")}
    env.update(PYTHONPATH=str(checkout), PYTHONDONTWRITEBYTECODE="1")   # no .pyc: Python's own
    r = subprocess.run([sys.executable, "-c", PROBE.format(more=more)], cwd=cwd or checkout,
                       env=env, capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr[-2000:]
    return json.loads(r.stdout.strip().splitlines()[-1])


def test_import_hcvstr_sets_no_variable_patches_no_finder_and_writes_nothing(tmp_path):
    checkout = _checkout_copy(tmp_path)
    before = _tree(checkout)
    out = _probe(checkout)
    assert out["hcvstr"] == str(checkout / "hcvstr" / "__init__.py")
    assert out["env"] == [], f"import hcvstr changed the environment: {out['env']}"
    assert out["meta_path"] and out["path_hooks"], "import hcvstr patched the import system"
    assert not out["numpy"] and not out["numba"], "the public names are imported on first use"
    assert _tree(checkout) == before, "import hcvstr wrote or touched a file"


def test_importing_the_model_the_runner_and_the_cli_is_quiet_too(tmp_path):
    checkout = _checkout_copy(tmp_path)
    before = _tree(checkout)
    # (not hcvstr.gym: gymnasium's own import sets PYGAME_HIDE_SUPPORT_PROMPT)
    out = _probe(checkout, "import hcvstr.rat, hcvstr.cohort, hcvstr.cli, hcvstr.studies\n"
                           "hcvstr.Rat, hcvstr.GridWorld")
    assert out["env"] == [] and out["path_hooks"] and out["numba"]
    # (xarray's dependencies bring six, whose importer adds itself to sys.meta_path)
    assert not [m for m in out["added_finders"] if m.split(".")[0] == "hcvstr"], out
    after = _tree(checkout)
    # numba's cache=True decorator makes sure its cache folder exists (and is writable): an
    # empty hcvstr/__pycache__ may appear, with nothing in it
    after.pop(os.path.join("hcvstr", "__pycache__"), None)
    assert after == before


def test_a_checkout_imports_its_own_analysis_and_protocols(tmp_path):
    """Run from another folder with PYTHONPATH set to a checkout (the way worktrees run), the
    subpackages come from that checkout, not from an editable install elsewhere."""
    checkout = _checkout_copy(tmp_path)
    r = subprocess.run([sys.executable, "-c",
                        "import hcvstr.analysis.findings as f, hcvstr.protocols as p\n"
                        "from importlib.resources import files\n"
                        "print(f.__file__); print(p.__file__)\n"
                        "print(sorted(x.name for x in files('hcvstr.protocols').iterdir()"
                        " if x.name.endswith('.toml'))[0])"],
                       cwd=tmp_path, env={**os.environ, "PYTHONPATH": str(checkout)},
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr[-2000:]
    findings, protocols, first = r.stdout.split()
    assert findings == str(checkout / "analysis" / "findings.py")
    assert protocols == str(checkout / "protocols" / "__init__.py")
    assert first.endswith(".toml")


def test_the_cli_sets_the_blas_thread_timeout_for_its_process_not_import(tmp_path):
    checkout = _checkout_copy(tmp_path)
    env = {k: v for k, v in os.environ.items() if k != "OPENBLAS_THREAD_TIMEOUT"}
    code = ("import os\nfrom hcvstr import cli\n"
            "print(os.environ.get('OPENBLAS_THREAD_TIMEOUT'))\n"
            "cli.process_settings()\n"
            "print(os.environ.get('OPENBLAS_THREAD_TIMEOUT'))")
    for user, expected in ((None, ["None", "4"]), ("0", ["0", "0"])):    # the user's value kept
        run_env = {**env, "PYTHONPATH": str(checkout)}
        if user is not None:
            run_env["OPENBLAS_THREAD_TIMEOUT"] = user
        r = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, capture_output=True,
                           text=True, timeout=120, env=run_env)
        assert r.returncode == 0 and r.stdout.split() == expected, r.stderr[-2000:]


def _package_copy(tmp_path):
    from hcvstr import _numba_cache

    pkg = tmp_path / "hcvstr"
    shutil.copytree(_numba_cache.PACKAGE_DIR, pkg,
                    ignore=shutil.ignore_patterns("*.nbi", "*.nbc", "*.sha256"))
    (pkg / "__pycache__").mkdir(exist_ok=True)
    return pkg


def test_compiled_code_cache_is_purged_when_a_brain_area_changes(tmp_path):
    """numba keys a cache on one file; the loop inlines helpers of every area module."""
    from hcvstr import _numba_cache

    pkg = _package_copy(tmp_path)
    cached = pkg / "__pycache__" / "rat.run_block-1.py311.nbi"
    assert _numba_cache.purge_if_stale(pkg)                # no stamp: purged, stamp written
    cached.write_text("x")
    assert not _numba_cache.purge_if_stale(pkg)            # unchanged sources: kept
    assert cached.exists()
    for name in _numba_cache.SOURCES:                      # any inlined helper's module counts
        cached.write_text("x")
        src = pkg / name
        src.write_text(src.read_text() + "\n# edited\n")
        assert _numba_cache.purge_if_stale(pkg), name
        assert not cached.exists(), name


def test_the_purge_runs_when_the_first_brain_is_built_once_per_process(tmp_path, monkeypatch):
    from hcvstr import _numba_cache, cohort
    from hcvstr.hippocampus import Hippocampus
    from hcvstr.worlds import GridWorld

    pkg = _package_copy(tmp_path)
    cached = pkg / "__pycache__" / "rat.run_block-1.py311.nbi"
    cached.write_text("stale")
    monkeypatch.setattr(_numba_cache, "PACKAGE_DIR", pkg)
    monkeypatch.setattr(_numba_cache, "_checked", False)
    world = GridWorld("#####\n#A.B#\n##S##\n#####")
    assert cached.exists()                                 # a world alone compiles no loop
    Hippocampus(world, silenced=np.zeros(world.n_cells, dtype=bool))
    assert not cached.exists()                             # stale: dropped before any loop runs
    cached.write_text("stale")
    Hippocampus(world)
    assert cached.exists()                                 # checked once per process
    monkeypatch.setattr(_numba_cache, "_checked", False)
    monkeypatch.setattr(cohort, "_cache_dirs", lambda: [pkg / "__pycache__"])
    (pkg / "ventral_striatum.py").write_text("# edited\n")
    assert cohort.compiled_code_is_cold()                  # the CLI's check purges first
    assert not cached.exists()


def test_the_loops_that_tell_a_warm_cache_are_the_cached_compiled_loops():
    import importlib

    from hcvstr import _numba_cache

    for name in _numba_cache.LOOPS:
        module, function = name.split(".")
        f = getattr(importlib.import_module(f"hcvstr.{module}"), function)
        assert f.__module__ == f"hcvstr.{module}" and f._cache is not None, name
        assert type(f._cache).__name__ == "FunctionCache", name      # cache=True
