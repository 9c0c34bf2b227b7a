"""write_report writes the full report, says what is missing, and rejects bad input."""

import re

import numpy as np
import pandas as pd
import pytest
import xarray as xr
from _analysis_data import make_dataset
from hcvstr.analysis.report import write_report

from hcvstr import ConfigError

FIGURES = ("learning_curves", "accuracy_curves", "sweep_certainty", "vte_by_group",
           "vte_around_switch", "behavioural_vte", "maze_paths", "theta_sweep")
TABLES = ("summary", "final_path_length", "episodes_to_criterion",
          "episodes_to_criterion_tests", "vte_mixed_model", "vte_anova_rm", "accuracy_gee",
          "vte_switch_mixed_model")


def _links(md: str) -> list[str]:
    return re.findall(r"\]\(([^)]+)\)", md)


@pytest.mark.slow
def test_full_report_on_a_complete_dataset(tmp_path):
    path = tmp_path / "sr.nc"
    make_dataset("bett2012_spatial_reversal", n_subjects=4, seed=2).to_netcdf(path)
    lines = []
    result = write_report(path, tmp_path / "report", progress=lines.append)
    md_path = result.path
    out = tmp_path / "report"
    assert md_path == out / "report.md"
    assert result.skipped == () and result.failed == ()
    for name in FIGURES:
        for ext in ("png", "pdf"):
            assert (out / "figures" / f"{name}.{ext}").stat().st_size > 1000, name
    for name in TABLES:
        table = pd.read_csv(out / "tables" / f"{name}.csv")
        assert len(table), name
    assert (out / "tables" / "trials.csv.gz").is_file()
    card = pd.read_csv(out / "scorecard.csv")
    assert len(card) == 4 and set(card["reproduced"]) <= {"yes", "no", "not tested"}
    md = md_path.read_text()
    for link in _links(md):
        assert (out / link).is_file(), link
    assert "Not in this report" not in md and not (out / "errors.log").exists()
    assert "bett2012-sr-sham-vte-pre-gt-post" in md
    steps = [ln for ln in lines if re.match(r"\[\s*\d+/\d+ done\]", ln)]
    assert len(steps) == 19 and lines[-1].startswith("wrote ")
    # a running count in completion order: 1, 2, ..., 19 whatever order the steps finish in
    # (the two grid steps, on a dataset without grids, say "no numeric grid axis")
    assert [int(re.match(r"\[\s*(\d+)/", ln).group(1)) for ln in steps] == list(range(1, 20))
    stats_table = pd.read_csv(out / "tables" / "vte_mixed_model.csv")
    for col in ("estimate", "ci_low", "ci_high", "statistic", "df", "p", "effect_size",
                "formula"):
        assert stats_table[col].notna().all(), col


@pytest.mark.slow
def test_steps_on_worker_processes_write_the_same_report(tmp_path):
    path = tmp_path / "sr.nc"
    make_dataset("bett2012_spatial_reversal", n_subjects=3, seed=5).to_netcdf(path)
    one = write_report(path, tmp_path / "one", progress=lambda _: None, jobs=1)
    two = write_report(path, tmp_path / "two", progress=lambda _: None, jobs=2)
    assert one.skipped == two.skipped and one.failed == two.failed == ()
    assert [s for s, _ in one.step_cpu_s] == [s for s, _ in two.step_cpu_s]
    assert all(c >= 0 for _, c in two.step_cpu_s)
    a, b = tmp_path / "one", tmp_path / "two"
    files = sorted(p.relative_to(a) for p in a.rglob("*") if p.is_file())
    assert files == sorted(p.relative_to(b) for p in b.rglob("*") if p.is_file())
    for f in files:
        if f.suffix == ".csv":
            assert (a / f).read_bytes() == (b / f).read_bytes(), f
        if f.suffix == ".png":     # every figure, the rats' jittered points too (seeded)
            assert (a / f).read_bytes() == (b / f).read_bytes(), f
    strip = re.compile(r"in \d+\.\d s")
    assert (strip.sub("", (a / "report.md").read_text())
            == strip.sub("", (b / "report.md").read_text()))
    assert (pd.read_csv(a / "tables" / "trials.csv.gz")
            .equals(pd.read_csv(b / "tables" / "trials.csv.gz")))


@pytest.mark.slow
def test_report_on_a_bare_dataset_names_what_to_add(tmp_path):
    ds = make_dataset("huang2024_static", n_subjects=3, seed=1, record=())
    ds = ds.isel(subject=np.nonzero(ds["algorithm"].values == "vte-dyna-q")[0])
    path = tmp_path / "bare.nc"
    ds.to_netcdf(path)
    lines = []
    result = write_report(path, tmp_path / "out", progress=lines.append)
    md = result.path.read_text()
    assert result.failed == () and len(result.skipped) >= 3
    assert all(f"{step}: skipped — {why}" in "\n".join(lines) for step, why in result.skipped)
    notes = md.split("## Not in this report")[1]
    assert "add a [record] table" in notes and "`episodes = [0, 49, 99]`" in notes
    assert "add a second [[groups]] table" in notes
    assert "add a second [[phases]] table" in notes
    assert "failed" not in notes
    assert (tmp_path / "out" / "figures" / "learning_curves.png").is_file()
    assert (tmp_path / "out" / "tables" / "final_path_length.csv").is_file()
    card = pd.read_csv(tmp_path / "out" / "scorecard.csv")
    assert (card.set_index("id").loc["huang2024-static-final-path-vs-sarsa", "reproduced"]
            == "not tested")
    assert any("skipped" in ln and "[record]" in ln for ln in lines)


def test_bad_input_raises_one_line_config_errors(tmp_path):
    with pytest.raises(ConfigError, match="no such file") as err:
        write_report(tmp_path / "missing.nc", tmp_path / "out")
    assert "missing.nc" in str(err.value) and "\n" not in str(err.value)
    text = tmp_path / "notes.nc"
    text.write_text("not a netCDF file")
    with pytest.raises(ConfigError, match="cannot be read as netCDF") as err:
        write_report(text, tmp_path / "out")
    assert "notes.nc" in str(err.value)
    other = tmp_path / "other.nc"
    xr.Dataset({"x": ("t", np.arange(3))}).to_netcdf(other)
    with pytest.raises(ConfigError, match="not an hcvstr dataset") as err:
        write_report(other, tmp_path / "out")
    assert "other.nc" in str(err.value) and "hcvstr run" in str(err.value)
    assert not (tmp_path / "out").exists()
