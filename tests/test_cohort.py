"""Cohorts: the dataset round-trips, is the same serially, on processes and on Dask, and resumes."""

import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
import xarray as xr
from _shared import MINI

import hcvstr.cohort as cohort
from hcvstr import ConfigError
from hcvstr.cohort import run_cohort, subject_job
from hcvstr.dataset import PartStore, combine, read, run_key, write_atomic
from hcvstr.protocol import load_protocol, parse_protocol

RECORDED = MINI.replace("episodes = 4", "episodes = 12") + "\n[record]\nepisodes = [0, 5, -1]\n"


@pytest.fixture(scope="module")
def protocol():
    return parse_protocol(RECORDED, source="recorded.toml")


def without_created(ds):
    ds = ds.copy()
    del ds.attrs["created"], ds.attrs["history"]        # history starts with the created time
    return ds


def test_schema_round_trip(tmp_path, protocol):
    ds = combine([subject_job(protocol, s) for s in range(protocol.n_subjects)], protocol)
    path = tmp_path / "rt.nc"
    write_atomic(ds, path)
    back = read(path)
    xr.testing.assert_identical(without_created(ds), without_created(back))
    assert back.reached_goal.dtype == bool and back.event_vte.dtype == bool
    assert back.choice.dtype.kind == "U" and back.group.dtype.kind == "U"
    assert back.sizes["recorded"] == 3 and list(back.recorded.values) == [0, 5, 11]


def test_dataset_content_matches_the_contract(protocol):
    ds = combine([subject_job(protocol, s) for s in range(protocol.n_subjects)], protocol)
    assert list(ds.group.values) == ["sham", "sham", "lesion", "lesion"]
    assert list(ds.subject_in_group.values) == [0, 1, 0, 1]
    np.testing.assert_array_equal(ds.correct, ds.choice == ds.goal)
    counts = np.zeros((ds.sizes["subject"], ds.sizes["episode"]), dtype=int)
    np.add.at(counts, (ds.event_subject.values[ds.event_vte.values],
                       ds.event_episode.values[ds.event_vte.values]), 1)
    np.testing.assert_array_equal(ds.vte_count, counts)
    lesioned = ds.event_subject >= 2
    assert int(lesioned.sum()) > 0, "lesioned rats have choice-point events too"
    steps = ds.steps.sel(episode=ds.recorded).values
    taken = (ds.traj_action >= 0).sum("step").values
    np.testing.assert_array_equal(taken, steps)
    assert np.isnan(ds.sweep_x.values[2:]).all(), "no sweep without a hippocampus"
    assert set(ds.attrs) >= {"protocol", "protocol_name", "protocol_file", "hcvstr_version",
                             "root_seed", "created", "Conventions", "max_depth",
                             "sweep_cert_thr", "max_steps"}


@pytest.mark.slow
def test_serial_jobs_and_dask_give_identical_datasets(tmp_path, protocol):
    distributed = pytest.importorskip("dask.distributed")
    serial = run_cohort(protocol, tmp_path / "serial.nc", progress=False)
    jobs = run_cohort(protocol, tmp_path / "jobs.nc", jobs=2, progress=False)
    local = run_cohort(protocol, tmp_path / "local.nc", scheduler="local", progress=False)
    with distributed.LocalCluster(n_workers=1, processes=False, dashboard_address=None) as c:
        remote = run_cohort(protocol, tmp_path / "remote.nc", scheduler=c.scheduler_address,
                            progress=False)
    reference = without_created(read(serial))
    for path in (jobs, local, remote):
        xr.testing.assert_identical(reference, without_created(read(path)))


@pytest.mark.slow
def test_runs_sharing_a_worker_pool_give_the_datasets_of_serial_runs(tmp_path, protocol):
    other = protocol.shortened(seed=8)
    with cohort.local_workers(2) as workers:
        first = run_cohort(protocol, tmp_path / "a.nc", progress=False, workers=workers)
        after_first = workers.cpu_s
        second = run_cohort(other, tmp_path / "b.nc", progress=False, workers=workers)
        assert 0 < after_first < workers.cpu_s        # every finished subject reports its CPU
    for path, p in ((first, protocol), (second, other)):
        serial = run_cohort(p, tmp_path / f"serial-{path.name}", progress=False)
        xr.testing.assert_identical(without_created(read(serial)), without_created(read(path)))


@pytest.mark.slow
def test_killed_run_resumes_to_the_same_result(tmp_path, monkeypatch):
    out = tmp_path / "killed.nc"
    parts = tmp_path / "killed.nc.parts"
    args = ["huang2024_static", "--subjects", "3", "--episodes-scale", "0.1", "--quiet"]
    proc = subprocess.Popen([sys.executable, "-m", "hcvstr", "run", *args, "-o", str(out)],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.monotonic() + 60
    while not list(parts.glob("subject-*.npz")) and time.monotonic() < deadline:
        time.sleep(0.01)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    kept = len(list(parts.glob("subject-*.npz")))
    protocol = load_protocol("huang2024_static").shortened(subjects=3, episodes_scale=0.1)
    assert 1 <= kept < protocol.n_subjects, "the run was not interrupted mid-way"
    assert not out.exists()

    calls = []
    monkeypatch.setattr(cohort, "subject_job",
                        lambda p, s, progress=None: calls.append(s) or subject_job(p, s, progress))
    run_cohort(protocol, out, progress=False)
    assert len(calls) == protocol.n_subjects - kept, "finished subjects were run again"
    assert not parts.exists()
    fresh = run_cohort(protocol, tmp_path / "fresh.nc", progress=False)
    xr.testing.assert_identical(without_created(read(fresh)), without_created(read(out)))


def test_a_part_reads_back_to_the_subject_it_kept(tmp_path, protocol):
    """Parts are written for speed (``.npz``); the run's file is the same whether a subject
    comes from memory or from its part (as when a run resumes)."""
    store = PartStore(tmp_path / "p.nc", run_key(protocol))
    fresh = [subject_job(protocol, s) for s in range(protocol.n_subjects)]
    for s, ds in enumerate(fresh):
        store.write(s, ds)
    xr.testing.assert_identical(without_created(combine(fresh, protocol)),
                                without_created(combine(store.read_all(protocol.n_subjects),
                                                        protocol)))


def test_a_broken_or_foreign_part_is_run_again(tmp_path, protocol):
    """A part cut short, or a file that is not a part (an older run's netCDF part), is deleted
    and its subject run again; a whole part is kept, and read without pickle."""
    out = tmp_path / "p.nc"
    store = PartStore(out, run_key(protocol))
    store.write(0, subject_job(protocol, 0))
    store.write(1, subject_job(protocol, 1))
    whole = (store.dir / "subject-00001.npz").read_bytes()
    (store.dir / "subject-00001.npz").write_bytes(whole[: len(whole) // 2])
    (store.dir / "subject-00002.nc").write_bytes(b"CDF\x01 not a part")
    assert PartStore(out, run_key(protocol)).done() == {0}
    assert sorted(p.name for p in store.dir.glob("subject-*")) == ["subject-00000.npz"]
    run_cohort(protocol, out, progress=False)
    fresh = run_cohort(protocol, tmp_path / "fresh.nc", progress=False)
    xr.testing.assert_identical(without_created(read(fresh)), without_created(read(out)))


def test_parts_of_another_run_are_refused_unless_forced(tmp_path, protocol):
    out = tmp_path / "x.nc"
    PartStore(out, "another-run")
    with pytest.raises(ConfigError, match=r"x\.nc\.parts: holds subjects of a different run"):
        run_cohort(protocol, out, progress=False)
    assert not out.exists()
    run_cohort(protocol, out, force=True, progress=False)
    assert out.exists() and not (tmp_path / "x.nc.parts").exists()


def test_run_key_changes_with_what_the_run_computes(protocol):
    assert run_key(protocol) == run_key(parse_protocol(RECORDED, source="elsewhere.toml"))
    assert run_key(protocol) != run_key(protocol.shortened(seed=8))
    assert run_key(protocol) != run_key(protocol.shortened(subjects=3))
    assert run_key(protocol) != run_key(protocol.shortened(episodes_scale=0.5))


def test_a_scheduler_that_cannot_be_reached_leaves_no_default_client_behind(tmp_path, protocol):
    """A failed Dask client used to stay dask's default scheduler for the whole process, so the
    next run's netCDF write (xarray asks dask for its lock) failed on the missing scheduler."""
    dask = pytest.importorskip("dask")
    pytest.importorskip("dask.distributed")
    with pytest.raises(ConfigError, match="cannot reach a Dask scheduler"):
        run_cohort(protocol, tmp_path / "remote.nc", scheduler="not an address",
                   progress=False)
    assert dask.config.get("scheduler", None) != "dask.distributed"
    out = run_cohort(protocol, tmp_path / "after.nc", progress=False)
    assert out.is_file()
