"""A full disk (any write error) and a worker process that dies: one line on stderr naming the
path or the subject, exit status 1, no traceback, finished subjects kept, and the same command
resumes."""

from __future__ import annotations

import errno
import os
import signal
import time
from pathlib import Path

import numpy as np
import pytest
import xarray as xr

from hcvstr import cohort, dataset
from hcvstr.cli import main

FULL = OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))


def _err_lines(capfd) -> list[str]:
    return [line for line in capfd.readouterr().err.splitlines() if line.strip()]


def _same_data(a: Path, b: Path) -> None:
    with xr.open_dataset(a) as x, xr.open_dataset(b) as y:
        assert sorted(x.data_vars) == sorted(y.data_vars)
        for name in x.data_vars:
            np.testing.assert_array_equal(x[name].values, y[name].values, err_msg=name)


def test_a_full_disk_while_writing_a_part_is_one_line_and_the_rerun_resumes(
        tmp_path, mini, capfd, monkeypatch):
    out = tmp_path / "mini.nc"
    real, calls = dataset._write_part, []

    def second_is_full(ds, path):
        calls.append(path)
        if len(calls) == 2:
            raise FULL
        real(ds, path)

    monkeypatch.setattr(dataset, "_write_part", second_is_full)
    assert main(["run", str(mini), "-o", str(out), "--quiet"]) == 1
    lines = _err_lines(capfd)
    assert len(lines) == 1, lines
    parts = Path(f"{out}.parts")
    assert lines[0] == (f"hcvstr run: {parts}: cannot be written ([Errno 28] No space left on "
                        f"device); the finished subjects are kept in {parts}/ — free space (or "
                        "fix the cause) and rerun the same command to resume")
    assert sorted(p.name for p in parts.glob("subject-*")) == ["subject-00000.npz"]
    assert not out.exists()
    monkeypatch.undo()
    assert main(["run", str(mini), "-o", str(out), "--quiet"]) == 0
    assert not parts.exists()
    assert main(["run", str(mini), "-o", str(tmp_path / "whole.nc"), "--quiet"]) == 0
    _same_data(out, tmp_path / "whole.nc")


def test_a_full_disk_while_writing_the_dataset_keeps_every_part(tmp_path, mini, capfd,
                                                                 monkeypatch):
    out = tmp_path / "mini.nc"

    def full(ds, path):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(path))

    monkeypatch.setattr(cohort, "write_atomic", full)
    assert main(["run", str(mini), "-o", str(out), "--quiet"]) == 1
    lines = _err_lines(capfd)
    assert len(lines) == 1 and "Traceback" not in lines[0]
    assert lines[0].startswith(f"hcvstr run: {out}: cannot be written ([Errno 28] No space")
    assert "rerun the same command to resume" in lines[0]
    assert len(list(Path(f"{out}.parts").glob("subject-*.npz"))) == 4


def test_a_full_disk_in_analyze_is_one_line(tmp_path, mini, capfd, monkeypatch):
    out = tmp_path / "mini.nc"
    assert main(["run", str(mini), "-o", str(out), "--quiet"]) == 0
    real = Path.write_text

    def full(self, *args, **kwargs):
        if self.name == "report.md":
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(self))
        return real(self, *args, **kwargs)

    monkeypatch.setattr(Path, "write_text", full)
    capfd.readouterr()
    rep = tmp_path / "rep"
    assert main(["analyze", str(out), "-o", str(rep), "--quiet", "--jobs", "1"]) == 1
    lines = _err_lines(capfd)
    assert lines == [f"hcvstr analyze: {rep / 'report.md'}: cannot be written ([Errno 28] No "
                     "space left on device); free space (or fix the cause) and rerun the same "
                     "command with --force to write the report again (the dataset is not "
                     "changed)"]


def test_a_full_disk_in_reproduce_is_one_line(tmp_path, capfd, monkeypatch):
    from hcvstr.studies import runner

    nc = tmp_path / "tolman1930" / "tolman1930_detour.nc"

    def full(*args, **kwargs):
        raise cohort.OutputError(nc, FULL, Path(f"{nc}.parts"))

    monkeypatch.setattr(runner, "reproduce", full)
    assert main(["reproduce", "tolman1930", "-o", str(tmp_path)]) == 1
    lines = [line for line in _err_lines(capfd) if not line.startswith("compiling")]
    assert lines == [f"hcvstr reproduce: {nc}: cannot be written ([Errno 28] No space left on "
                     "device); free space (or fix the cause) and rerun the same command with "
                     "--force to resume (finished subjects are kept in the datasets' .parts/ "
                     "directories)"]


def _killed_in_subject_1(protocol, subject):
    """A pool job (run in the worker) whose process is killed in subject 1, once subject 0's
    part is on disk (so that which subjects finished does not depend on timing)."""
    if subject != 1:
        return cohort._timed_job(protocol, subject)
    cohort._announce(subject)
    first = Path(os.environ["HCVSTR_TEST_FIRST_PART"])
    deadline = time.monotonic() + 300
    while not first.exists() and time.monotonic() < deadline:
        time.sleep(0.02)
    os.kill(os.getpid(), signal.SIGKILL)


@pytest.mark.slow
def test_a_worker_killed_by_a_signal_is_one_line_naming_the_subject(tmp_path, mini, capfd,
                                                                    monkeypatch):
    out = tmp_path / "mini.nc"
    parts = Path(f"{out}.parts")
    monkeypatch.setenv("HCVSTR_TEST_FIRST_PART", str(parts / "subject-00000.npz"))
    monkeypatch.setattr(cohort, "_timed_job", _killed_in_subject_1)
    args = ["run", str(mini), "-o", str(out), "--quiet", "--jobs", "2", "--subjects", "1"]
    assert main(args) == 1
    lines = _err_lines(capfd)
    assert len(lines) == 1, lines
    assert lines[0].startswith("hcvstr run: subject 1 (lesion rat 0): its worker process (pid ")
    assert "died of signal SIGKILL (Killed); the system may have run out of memory" in lines[0]
    assert lines[0].endswith(f"the finished subjects are kept in {parts}/ — rerun the same "
                             "command to resume")
    assert sorted(p.name for p in parts.glob("subject-*")) == ["subject-00000.npz"]
    monkeypatch.undo()
    assert main(args) == 0
    assert out.exists() and not parts.exists()


def test_the_netcdf_librarys_full_disk_error_is_one_line_too(tmp_path, mini, capfd, monkeypatch):
    """netCDF4 reports a full disk while closing the file as ``RuntimeError("NetCDF: HDF
    error")`` (seen on a 9.3 MB tmpfs with tmaze_reversal: its parts fit, the dataset not)."""
    out = tmp_path / "mini.nc"

    def hdf_error(ds, path):
        raise RuntimeError("NetCDF: HDF error")

    monkeypatch.setattr(cohort, "write_atomic", hdf_error)
    assert main(["run", str(mini), "-o", str(out), "--quiet"]) == 1
    lines = _err_lines(capfd)
    assert len(lines) == 1
    assert lines[0].startswith(f"hcvstr run: {out}: cannot be written (NetCDF: HDF error; ")
    assert "MB free on its file system)" in lines[0]
    assert "rerun the same command to resume" in lines[0]
