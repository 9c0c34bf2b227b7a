"""The ``hcvstr`` command line: exit codes, one-line errors, nothing written after a failure."""

import sys

import pytest
import xarray as xr
from _shared import run_hcvstr, run_main

from hcvstr.cli import main
from hcvstr.protocol import shipped_protocols

hcvstr = run_hcvstr


@pytest.mark.slow
def test_run_validate_info_exit_0(tmp_path, mini):
    out = tmp_path / "res" / "mini.nc"
    r = hcvstr("run", mini, "-o", out, "--quiet")
    assert (r.returncode, r.stdout, r.stderr) == (0, f"dataset written to {out}\n", "")
    assert out.is_file() and not (tmp_path / "res" / "mini.nc.parts").exists()
    r = hcvstr("validate", mini)
    assert r.returncode == 0 and r.stdout.startswith(f"{mini}: ok — mini: 2 groups")
    r = hcvstr("info", out)
    assert r.returncode == 0 and r.stdout.startswith(f"{out}: mini (mini.toml)")


@pytest.mark.parametrize("args", [
    ["validate", "{bad}"],
    ["run", "{bad}", "-o", "{out}"],
    ["run", "no_such_protocol", "-o", "{out}"],
    ["run", "{mini}", "-o", "{out}", "--jobs", "0"],
    ["run", "{mini}", "-o", "{out}", "--episodes-scale", "-1"],
    ["run", "{mini}", "-o", "{out}", "--subjects", "two"],
    ["run", "{mini}", "-o", "{out}", "--jobs", "2", "--scheduler", "tcp://127.0.0.1:9"],
    ["run", "{mini}", "-o", "{out}", "--scheduler", "not an address"],
    ["run"],
    ["frobnicate"],
    ["info", "{tmp}/missing.nc"],
    ["info", "{mini}"],
    ["analyze", "{tmp}/missing.nc", "-o", "{tmp}/report"],
], ids=["validate-bad", "run-bad", "run-missing", "jobs-0", "scale-negative", "subjects-word",
        "jobs-with-remote-scheduler", "scheduler-not-an-address", "run-no-protocol",
        "unknown-command", "info-missing",
        "info-not-netcdf", "analyze-missing"])
def test_bad_input_exits_2_with_one_line_and_writes_nothing(tmp_path, mini, bad, args, capsys):
    out = tmp_path / "out.nc"
    args = [a.format(bad=bad, mini=mini, out=out, tmp=tmp_path) for a in args]
    r = run_main(main, args, capsys)
    assert r.returncode == 2, r.stderr
    assert r.stdout == ""
    assert "Traceback" not in r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) <= 2 and lines[-1]              # argparse adds its usage line
    assert not out.exists() and not (tmp_path / "out.nc.parts").exists()
    assert not (tmp_path / "report").exists()


@pytest.mark.parametrize("args", [["validate", "{bad}"], ["frobnicate"]])
def test_the_entry_point_exits_2_with_one_line(tmp_path, bad, args):
    """The real ``python -m hcvstr``: what the in-process checks above cannot see (the exit
    status the shell gets, no traceback at interpreter exit)."""
    r = hcvstr(*[a.format(bad=bad) for a in args], cwd=tmp_path)
    assert (r.returncode, r.stdout) == (2, "")
    assert "Traceback" not in r.stderr and 1 <= len(r.stderr.strip().splitlines()) <= 2
    assert list(tmp_path.iterdir()) == [bad]


def test_bad_protocol_message_is_the_validators(bad, capsys):
    assert main(["validate", str(bad)]) == 2
    assert capsys.readouterr().err == (
        f"{bad}:21: phases[0].goal: expected a named place of the maze ('A', 'B'), got 'D' "
        '(e.g. goal = "A")\n')


def test_no_overwrite_without_force(tmp_path, mini, capsys):
    out = tmp_path / "mini.nc"
    out.write_text("precious")
    assert main(["run", str(mini), "-o", str(out), "--quiet"]) == 2
    assert capsys.readouterr().err == f"{out}: exists; pass --force to overwrite it\n"
    assert out.read_text() == "precious" and not (tmp_path / "mini.nc.parts").exists()
    assert main(["run", str(mini), "-o", str(out), "--quiet", "--force"]) == 0
    with xr.open_dataset(out) as ds:
        assert ds.attrs["protocol_name"] == "mini"


def test_overrides_reach_the_dataset(tmp_path, mini):
    out = tmp_path / "o.nc"
    assert main(["run", str(mini), "-o", str(out), "--quiet", "--subjects", "1", "--seed", "3",
                 "--episodes-scale", "0.5"]) == 0
    with xr.open_dataset(out) as ds:
        assert ds.sizes["subject"] == 2 and ds.sizes["episode"] == 2
        assert (ds.attrs["root_seed"], ds.attrs["subjects_per_group"],
                ds.attrs["episodes_scale"]) == (3, 1, 0.5)


def test_default_output_goes_to_results(tmp_path, mini, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    assert main(["run", str(mini), "--quiet"]) == 0
    assert capsys.readouterr().out == "dataset written to results/mini.nc\n"
    assert (tmp_path / "results" / "mini.nc").is_file()


def test_list_names_every_shipped_protocol(capsys):
    assert main(["list"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert [ln.split()[0] for ln in lines] == list(shipped_protocols())


def test_analyze_without_the_analysis_layer_exits_2(tmp_path, mini, monkeypatch, capsys):
    out = tmp_path / "mini.nc"
    assert main(["run", str(mini), "-o", str(out), "--quiet"]) == 0
    capsys.readouterr()
    monkeypatch.setitem(sys.modules, "hcvstr.analysis.report", None)     # import fails
    assert main(["analyze", str(out), "-o", str(tmp_path / "rep")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("hcvstr analyze: the analysis layer is not available (")
    assert err.count("\n") == 1 and not (tmp_path / "rep").exists()
