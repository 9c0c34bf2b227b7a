"""Provenance: what every dataset and run.json records about where it was computed; the
committed reference run refused from a modified checkout; ``--check`` against the committed
tables."""

from __future__ import annotations

import shutil
import subprocess

import numba
import numpy as np
import pandas as pd
import pytest
import xarray as xr

import hcvstr
from hcvstr import cli, provenance
from hcvstr.params import ConfigError
from hcvstr.studies import check, runner


def _git(root, *args):
    env = {"GIT_AUTHOR_NAME": "t", "GIT_AUTHOR_EMAIL": "t@t", "GIT_COMMITTER_NAME": "t",
           "GIT_COMMITTER_EMAIL": "t@t", "PATH": "/usr/bin:/bin:/usr/local/bin",
           "HOME": str(root)}
    subprocess.run(["git", *args], cwd=root, check=True, capture_output=True, env=env)


def test_environment_names_the_versions_the_cpu_and_the_checkout(root):
    env = provenance.environment()
    assert env["hcvstr_version"] == hcvstr.__version__
    assert env["versions"]["numpy"] == np.__version__
    assert env["versions"]["numba"] == numba.__version__
    assert env["versions"]["xarray"] == xr.__version__
    assert set(env["versions"]) == set(provenance.PACKAGES)
    assert env["python"].count(".") == 2 and env["cpu_model"] and env["platform"]
    head = subprocess.run(["git", "rev-parse", "HEAD"], cwd=root, capture_output=True,
                          text=True)
    if head.returncode == 0 and provenance.checkout_root() is not None:
        assert env["git_commit"] == head.stdout.strip()
        assert env["git_dirty"] in (True, False)


def test_git_state_counts_code_changes_not_outputs(tmp_path):
    (tmp_path / "pyproject.toml").write_text("[project]\n")
    for d in ("hcvstr", "reproduction/p"):
        (tmp_path / d).mkdir(parents=True)
    (tmp_path / "hcvstr" / "m.py").write_text("x = 1\n")
    (tmp_path / "reproduction" / "p" / "scorecard.csv").write_text("a\n1\n")
    _git(tmp_path, "init", "-q")
    _git(tmp_path, "add", ".")
    _git(tmp_path, "commit", "-q", "-m", "c")
    state = provenance.git_state(tmp_path)
    assert len(state["git_commit"]) == 40 and state["git_dirty"] is False
    (tmp_path / "reproduction" / "p" / "scorecard.csv").write_text("a\n2\n")   # an output
    (tmp_path / "notes.txt").write_text("scratch")                             # not code
    assert provenance.git_state(tmp_path)["git_dirty"] is False
    (tmp_path / "hcvstr" / "new.py").write_text("")                            # untracked code
    state = provenance.git_state(tmp_path)
    assert state["git_dirty"] is True and state["git_changes"] == ["hcvstr/new.py"]
    (tmp_path / "hcvstr" / "new.py").unlink()
    (tmp_path / "hcvstr" / "m.py").write_text("x = 2\n")                       # modified code
    assert provenance.git_state(tmp_path)["git_changes"] == ["hcvstr/m.py"]
    assert provenance.git_state(tmp_path / "nowhere")["git_dirty"] is None


def test_every_dataset_records_where_it_was_computed(mini):
    from hcvstr.cohort import run_protocol
    ds = run_protocol(mini)
    env = provenance.environment()
    assert set(provenance.DATASET_ATTRS) <= set(ds.attrs)
    assert ds.attrs["numpy_version"] == np.__version__
    assert ds.attrs["numba_version"] == numba.__version__
    assert ds.attrs["cpu_model"] == env["cpu_model"]
    assert ds.attrs["git_commit"] == env["git_commit"]
    assert ds.attrs["git_dirty"] in ("yes", "no", "unknown")
    assert all(isinstance(ds.attrs[k], str) for k in provenance.DATASET_ATTRS)   # netCDF text


# -- the committed reference run -----------------------------------------------------------------

CLEAN = {"git_commit": "0" * 40, "git_dirty": False, "git_changes": []}
DIRTY = {"git_commit": "0" * 40, "git_dirty": True, "git_changes": ["hcvstr/rat.py"]}


def test_a_committed_run_needs_a_clean_checkout(tmp_path):
    ref = runner.committed_dir()
    if ref is None:
        pytest.skip("not a checkout")
    runner.check_reference_run(ref, CLEAN)
    runner.check_reference_run(ref, DIRTY, allow_dirty=True)
    runner.check_reference_run(tmp_path, DIRTY)                   # an experiment elsewhere
    with pytest.raises(ConfigError, match=r"must be made from a commit.*hcvstr/rat\.py"):
        runner.check_reference_run(ref, DIRTY)
    with pytest.raises(ConfigError, match="git cannot tell"):
        runner.check_reference_run(ref, dict(DIRTY, git_dirty=None))
    with pytest.raises(ConfigError, match="--quick"):
        runner.check_reference_run(ref, CLEAN, quick=True)


def test_the_cli_refuses_a_dirty_reference_run_in_one_line(monkeypatch, capsys):
    ref = runner.committed_dir()
    if ref is None:
        pytest.skip("not a checkout")
    before = sorted((p, p.stat().st_mtime_ns) for p in ref.rglob("*") if p.is_file())
    monkeypatch.setattr(runner, "environment", lambda: dict(provenance.environment(), **DIRTY))
    assert cli.main(["reproduce", "huang2024", "--update-committed"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--allow-dirty" in err and "Traceback" not in err
    assert sorted((p, p.stat().st_mtime_ns) for p in ref.rglob("*") if p.is_file()) == before


@pytest.mark.parametrize("args, message", [
    (["--update-committed", "-o", "x"], "not both"),
    (["--check", "--quick"], "--quick"),
], ids=["update-and-output", "check-quick"])
def test_bad_reproduce_flags_are_one_line(args, message, tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    assert cli.main(["reproduce", "huang2024", *args]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and message in err
    assert list(tmp_path.iterdir()) == []


def test_the_default_output_is_not_the_committed_tree():
    assert runner.DEFAULT_OUTPUT == "reproduction-run"
    ref = runner.committed_dir()
    assert ref is None or ref.name == "reproduction"
    parser = cli._parser()
    args = parser.parse_args(["reproduce", "huang2024"])
    assert args.output is None and not args.update_committed


# -- --check ---------------------------------------------------------------------------------------

@pytest.fixture
def committed_copy(tmp_path):
    """The committed huang2024 tables, copied as a reference and as a run."""
    src = runner.committed_dir()
    if src is None or not (src / "huang2024" / "scorecard.csv").is_file():
        pytest.skip("no committed tables")
    for d in ("ref", "run"):
        (tmp_path / d / "huang2024").mkdir(parents=True)
        for name in check.TABLES:
            if (src / "huang2024" / name).is_file():
                shutil.copy(src / "huang2024" / name, tmp_path / d / "huang2024" / name)
    return tmp_path / "ref", tmp_path / "run"


def _edit(path, row, col, fn):
    t = pd.read_csv(path, dtype=str, keep_default_na=False)
    t.loc[row, col] = fn(t.loc[row, col])
    t.to_csv(path, index=False)


def test_check_passes_identical_tables_and_last_digit_noise(committed_copy):
    ref, run = committed_copy
    committed = check.load_committed(ref, ["huang2024"])
    assert set(committed["huang2024"]) == set(check.TABLES)
    assert check.compare_paper("huang2024", committed["huang2024"], run) == []
    _edit(run / "huang2024" / "scorecard.csv", 0, "estimate",
          lambda v: repr(float(v) * (1 + 1e-9)))                     # BLAS-sized noise
    assert check.compare_paper("huang2024", committed["huang2024"], run) == []
    assert check.main([str(run), "huang2024", "--reference", str(ref)]) == 0


def test_check_reports_changed_numbers_verdicts_and_rows(committed_copy, capsys):
    ref, run = committed_copy
    committed = check.load_committed(ref, ["huang2024"])["huang2024"]
    _edit(run / "huang2024" / "path_lengths.csv", 1, "final_mean",
          lambda v: repr(float(v) * (1 + 1e-4)))
    _edit(run / "huang2024" / "scorecard.csv", 0, "reproduced",
          lambda v: "yes" if v == "no" else "no")
    t = pd.read_csv(run / "huang2024" / "extra_checks.csv", dtype=str, keep_default_na=False)
    t.iloc[1:].to_csv(run / "huang2024" / "extra_checks.csv", index=False)
    diffs = check.compare_paper("huang2024", committed, run)
    kinds = {(d.table, d.column, d.verdict) for d in diffs}
    assert ("path_lengths.csv", "final_mean", False) in kinds
    assert ("scorecard.csv", "reproduced", True) in kinds
    assert ("extra_checks.csv", "(row)", True) in kinds
    assert len(diffs) == 3
    text = check.format_differences(diffs)
    assert text.splitlines()[0].split()[:4] == ["paper", "table", "row", "column"]
    assert "verdict" in text and "0.0001" in text
    assert check.main([str(run), "--reference", str(ref)]) == 1
    out = capsys.readouterr().out
    assert "2 verdict or row difference(s), 1 number or text difference(s)" in out


def test_check_compares_the_numbers_in_a_note_as_numbers():
    """A note's words must match; its numbers within the tolerances (an optimizer's zero)."""
    note = "random-intercept variance at 0 ({} of the total, on the boundary); t on {} df"
    assert check._same(note.format("1e-10", 8), note.format("8e-10", 8))
    assert not check._same(note.format("1e-10", 8), note.format("1e-10", 9))
    assert not check._same(note.format("1e-10", 8), "another note 1e-10 8")
    assert check._same("0.0500000001", "0.05") and not check._same("0.051", "0.05")
    assert check._same("nan", "nan") and not check._same("nan", "0.0")


def test_check_without_a_reference_is_exit_2(tmp_path, capsys):
    assert check.main([str(tmp_path), "huang2024", "--reference", str(tmp_path / "none")]) == 2
    assert capsys.readouterr().err.count("\n") == 1


def test_run_json_keys_are_documented(docs):
    text = (docs / "reproduction.md").read_text()
    for key in ("cpu_model", "versions", "libc", "git_dirty", "--update-committed", "--check",
                "--allow-dirty", "reproduction-run"):
        assert key in text, key


# -- versions ----------------------------------------------------------------------------------

def test_version_is_one_number_everywhere(root, capsys):
    """``hcvstr --version``, ``__version__``, pyproject.toml and the newest CHANGELOG entry."""
    import re
    try:
        import tomllib
    except ModuleNotFoundError:              # Python 3.10
        import tomli as tomllib
    with pytest.raises(SystemExit) as exit_:
        cli._parser().parse_args(["--version"])
    assert exit_.value.code == 0
    assert capsys.readouterr().out.strip() == f"hcvstr {hcvstr.__version__}"
    project = tomllib.loads((root / "pyproject.toml").read_text())["project"]
    assert project["version"] == hcvstr.__version__
    versions = re.findall(r"^## (\d+\.\d+\.\d+)", (root / "CHANGELOG.md").read_text(), re.M)
    assert versions and versions[0] == hcvstr.__version__, versions
    assert versions == sorted(versions, key=lambda v: tuple(map(int, v.split("."))),
                              reverse=True)
