"""Clean failures: unwritable outputs, Ctrl-C, an existing report directory, failed report steps,
a closed pipe — one line, the right exit status, nothing half-written, no traceback."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from _analysis_data import make_dataset
from _shared import ROOT

from hcvstr.cli import main


@pytest.fixture()
def result(tmp_path):
    path = tmp_path / "sr.nc"
    make_dataset("bett2012_spatial_reversal", n_subjects=3, seed=1).to_netcdf(path)
    return path


def _unwritable(tmp_path, kind: str) -> Path:
    if kind == "proc":                 # root may write almost anywhere, but not under /proc
        return Path("/proc/hcvstr-no-such-dir")
    blocker = tmp_path / "somefile.txt"   # a file where a directory is expected
    blocker.write_text("x")
    return blocker / "sub"


def _listing(tmp_path):
    return sorted(str(p.relative_to(tmp_path)) for p in tmp_path.rglob("*"))


@pytest.mark.parametrize("kind", ["proc", "file-as-directory"])
@pytest.mark.parametrize("command", ["run", "analyze", "reproduce"])
def test_an_unwritable_output_is_one_line_and_exit_2(tmp_path, mini, result, capsys, command,
                                                     kind):
    where = _unwritable(tmp_path, kind)
    args = {"run": ["run", str(mini), "-o", str(where / "out.nc"), "--quiet"],
            "analyze": ["analyze", str(result), "-o", str(where / "report")],
            "reproduce": ["reproduce", "bett2012", "--quick", "-o", str(where)]}[command]
    before = _listing(tmp_path)
    assert main(args) == 2
    out, err = capsys.readouterr()
    assert out == "" and err.count("\n") == 1, err
    assert str(where) in err and "expected" in err
    assert _listing(tmp_path) == before


@pytest.mark.slow
def test_analyze_refuses_an_existing_report_directory_without_force(tmp_path, result, capsys):
    rep = tmp_path / "rep"
    rep.mkdir()
    assert main(["analyze", str(result), "-o", str(rep), "--quiet"]) == 2
    assert "exists; pass --force" in capsys.readouterr().err
    assert list(rep.iterdir()) == []
    assert main(["analyze", str(result), "-o", str(rep), "--quiet", "--force"]) == 0
    assert (rep / "report.md").is_file()


def test_analyze_exits_1_naming_a_failed_step(tmp_path, result, capsys, monkeypatch):
    from hcvstr.analysis import report

    def broken(ds, t, r):
        raise ValueError("planted failure")

    monkeypatch.setattr(report, "_STEPS", [*report._STEPS[:2], ("table: broken", broken)])
    assert main(["analyze", str(result), "-o", str(tmp_path / "rep"), "--quiet"]) == 1
    err = capsys.readouterr().err
    assert "report step failed: table: broken (ValueError: planted failure)" in err
    assert str(tmp_path / "rep" / "errors.log") in err


def test_reproduce_names_the_failed_step_and_its_log(tmp_path, capsys, monkeypatch):
    from hcvstr.studies import runner

    pdir = tmp_path / "bett2012"
    pdir.mkdir()
    meta = {"wall_s": 1.0, "protocols": [
        {"protocol": "bett2012_spatial_reversal", "total_s": 1.0, "run_s": 0.5,
         "analysis_s": 0.5, "failed": ["figure: accuracy: FAILED — ValueError: x"]}]}
    (pdir / "run.json").write_text(json.dumps(meta))
    monkeypatch.setattr(runner, "reproduce", lambda *a, **k: {"bett2012": pdir / "summary.md"})
    assert main(["reproduce", "bett2012", "--quick", "-o", str(tmp_path)]) == 1
    err = capsys.readouterr().err
    assert "<protocol>" not in err
    assert ("bett2012 bett2012_spatial_reversal: figure: accuracy: FAILED — ValueError: x; "
            f"traceback in {pdir / 'bett2012_spatial_reversal' / 'errors.log'}") in err


def test_a_closed_pipe_is_quiet():
    r = subprocess.run(f"{sys.executable} -m hcvstr list | head -1", shell=True, cwd=ROOT,
                       capture_output=True, text=True, timeout=60,
                       env={**os.environ, "PYTHONPATH": str(ROOT)})
    assert r.stdout.count("\n") == 1 and r.stderr == "", r.stderr


def _ctrl_c_once_a_part_exists(p, where, pattern=""):
    """Press Ctrl-C (the process group) once a subject's part exists in ``where``; a second one
    0.3 s later if it still runs (a second Ctrl-C never hangs). Returns (stderr, seconds)."""
    try:
        deadline = time.monotonic() + 240
        while not list(where.glob(pattern + "subject-*.npz")) and time.monotonic() < deadline:
            time.sleep(0.1)
        assert list(where.glob(pattern + "subject-*.npz")), "no subject finished in time"
        t0 = time.monotonic()
        os.killpg(p.pid, signal.SIGINT)
        time.sleep(0.3)
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGINT)
        _, err = p.communicate(timeout=30)
        return err, time.monotonic() - t0
    finally:
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGKILL)
            p.communicate()


@pytest.mark.slow
@pytest.mark.parametrize("where", [["--jobs", "1"], ["--jobs", "2"],
                                   ["--jobs", "2", "--scheduler", "local"]],
                         ids=["jobs1", "jobs2", "dask"])
def test_ctrl_c_returns_within_2_s_keeping_finished_subjects(tmp_path, where):
    if "--scheduler" in where:
        pytest.importorskip("dask.distributed")
    out = tmp_path / "run.nc"
    parts = tmp_path / "run.nc.parts"
    p = subprocess.Popen([sys.executable, "-m", "hcvstr", "run", "huang2024_static", "-o",
                          str(out), "--quiet", *where], cwd=ROOT,
                         env={**os.environ, "PYTHONPATH": str(ROOT)}, stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE, text=True, start_new_session=True)
    err, elapsed = _ctrl_c_once_a_part_exists(p, parts)
    # 130; or killed by the second SIGINT in the last instants of the interpreter's exit, once
    # its handlers are gone (a shell reports that as 130 too)
    assert p.returncode in (130, -signal.SIGINT), err
    assert elapsed < 2.0, elapsed
    assert "Traceback" not in err and "interrupted" in err
    assert list(parts.glob("subject-*.npz")) and not out.exists()
    _assert_no_process_left(p)


def _assert_no_process_left(p, within=3.0):
    """No process of the run's group (workers, a Dask cluster, a lane) still runs."""
    deadline = time.monotonic() + within          # zombies aside
    while time.monotonic() < deadline:
        ps = subprocess.run(["ps", "-o", "stat=,cmd=", "-g", str(p.pid)], capture_output=True,
                            text=True).stdout.splitlines()
        alive = [line for line in ps if not line.lstrip().startswith("Z")]
        if not alive:
            return
        time.sleep(0.1)
    raise AssertionError(f"processes of the run still alive: {alive}")


@pytest.mark.slow
def test_ctrl_c_stops_reproduce_and_its_shared_workers_within_2_s(tmp_path):
    """``reproduce`` runs every protocol on one pool of workers and analyses in a forked lane."""
    p = subprocess.Popen([sys.executable, "-m", "hcvstr", "reproduce", "huang2024", "--quick",
                          "-o", str(tmp_path), "--jobs", "2"], cwd=ROOT,
                         env={**os.environ, "PYTHONPATH": str(ROOT)}, stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE, text=True, start_new_session=True)
    err, elapsed = _ctrl_c_once_a_part_exists(p, tmp_path / "huang2024", "*.nc.parts/")
    assert p.returncode in (130, -signal.SIGINT), err
    assert elapsed < 2.0, elapsed
    assert "Traceback" not in err and "interrupted" in err
    _assert_no_process_left(p)                 # the workers and the lane go too
