"""A built wheel works anywhere: it holds the protocols and the analysis under ``hcvstr``.

Builds the wheel from a copy of the sources (the checkout stays clean), installs it into a fresh
virtual environment (``--no-deps``: offline and quick) that sees the running environment's
packages, and runs the console script from another directory.
"""

import importlib.util
import os
import shutil
import site
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest
from _shared import MINI, ROOT

pytestmark = pytest.mark.slow

SOURCES = ("hcvstr", "analysis", "protocols", "pyproject.toml", "README.md")


def _can_build_wheels() -> bool:
    """setuptools builds wheels itself from 70.1; older ones need the ``wheel`` package."""
    import setuptools

    major, minor = (int(x) for x in setuptools.__version__.split(".")[:2])
    return (major, minor) >= (70, 1) or importlib.util.find_spec("wheel") is not None


def _run(cmd, cwd, env=None, timeout=600):
    r = subprocess.run([str(c) for c in cmd], cwd=cwd, capture_output=True, text=True,
                       timeout=timeout, env=env)
    assert r.returncode == 0, f"{' '.join(map(str, cmd))}\n{r.stdout[-2000:]}\n{r.stderr[-3000:]}"
    return r


@pytest.fixture(scope="module")
def wheel(tmp_path_factory):
    if not _can_build_wheels():
        pytest.skip("building a wheel offline needs the `wheel` package (pip install wheel) "
                    "or setuptools >= 70.1")
    src = tmp_path_factory.mktemp("src")
    for name in SOURCES:
        if (ROOT / name).is_dir():
            shutil.copytree(ROOT / name, src / name,
                            ignore=shutil.ignore_patterns("__pycache__", "*.pyc"))
        else:
            shutil.copy2(ROOT / name, src / name)
    dist = tmp_path_factory.mktemp("dist")
    _run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation",
          "--disable-pip-version-check", "-w", dist, src], cwd=src)
    (path,) = dist.glob("hcvstr-*.whl")
    return path


@pytest.fixture(scope="module")
def venv(wheel, tmp_path_factory):
    env_dir = tmp_path_factory.mktemp("venv")
    _run([sys.executable, "-m", "venv", env_dir], cwd=env_dir)
    bindir = env_dir / ("Scripts" if os.name == "nt" else "bin")
    # the dependencies come from the environment running the tests. `venv
    # --system-site-packages` would not do: run inside a virtual environment, it exposes the
    # base interpreter's site-packages, not this environment's (numba missing, say). A .pth
    # file in the new environment appends this one's site directories to its path instead,
    # after its own site-packages, where the wheel goes.
    inner = _run([bindir / "python", "-c",
                  "import sysconfig; print(sysconfig.get_path('purelib'))"],
                 cwd=env_dir).stdout.strip()
    outer = [*site.getsitepackages(),
             *([site.getusersitepackages()] if site.ENABLE_USER_SITE else [])]
    (Path(inner) / "_hcvstr_test_outer_env.pth").write_text(
        "".join(f"{d}\n" for d in outer if Path(d).is_dir()))
    # --ignore-installed: an hcvstr of the base environment (e.g. an editable checkout) must not
    # stand in for the wheel
    _run([bindir / "python", "-m", "pip", "install", "--no-deps", "--no-index",
          "--ignore-installed", "--disable-pip-version-check", wheel], cwd=env_dir)
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "PYTHONHOME")}
    return bindir, env


def test_wheel_holds_the_package_data_under_one_name(wheel):
    names = zipfile.ZipFile(wheel).namelist()
    tops = {n.split("/")[0] for n in names}
    assert tops == {"hcvstr", wheel.name.split("-py")[0] + ".dist-info"}, tops
    shipped = sorted(p.name for p in (ROOT / "protocols").glob("*.toml"))
    assert sorted(n.split("/")[-1] for n in names
                  if n.startswith("hcvstr/protocols/") and n.endswith(".toml")) == shipped
    assert "hcvstr/analysis/findings.toml" in names
    assert "hcvstr/studies/runner.py" in names
    assert any(n.startswith("hcvstr/studies/tuning_tasks/") for n in names)


def test_installed_wheel_lists_and_runs_from_another_directory(venv, tmp_path):
    bindir, env = venv
    where = _run([bindir / "python", "-c",
                  "import hcvstr, hcvstr.analysis, hcvstr.protocol; print(hcvstr.__file__); "
                  "print(hcvstr.analysis.__file__); print(hcvstr.protocol.SHIPPED_DIR)"],
                 cwd=tmp_path, env=env).stdout.split("\n")
    site = Path(where[0]).resolve().parents[1]
    assert site.name == "site-packages" and ROOT not in Path(where[0]).resolve().parents, where
    assert Path(where[1]).resolve().parents[2] == site and Path(where[2]).parent == site / "hcvstr"
    listed = _run([bindir / "hcvstr", "list"], cwd=tmp_path, env=env).stdout
    assert len(listed.splitlines()) == len(list((ROOT / "protocols").glob("*.toml")))
    assert "tmaze_reversal" in listed
    _run([bindir / "hcvstr", "validate", "tmaze_reversal"], cwd=tmp_path, env=env)
    # A run compiles the installed copy's loop (its own cache, about a minute of CPU for the
    # general loop): a SARSA protocol of the user's own compiles only the habit loop, half that
    (tmp_path / "own.toml").write_text(MINI.replace('algorithm = "vte-dyna-q"',
                                                    'algorithm = "sarsa"'))
    _run([bindir / "hcvstr", "run", "own.toml", "-o", "out.nc", "--quiet"], cwd=tmp_path,
         env=env)
    assert (tmp_path / "out.nc").stat().st_size > 0
