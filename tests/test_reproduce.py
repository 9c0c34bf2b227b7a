"""``hcvstr reproduce``: the quick pipeline end to end, the doc tables, bad arguments."""

import json
import re

import pandas as pd
import pytest
from _shared import DOCS, ROOT, run_hcvstr, run_main
from hcvstr.analysis.findings import load_findings, scorecard
from hcvstr.analysis.synthetic import make_dataset

from hcvstr.cli import main as cli_main
from hcvstr.studies.reproduction_tables import (
    DEFAULT_DOC,
    DEFAULT_REPRODUCTION,
    EXPERIMENTS,
    SECTION_KEYS,
    experiment_verdict,
    main,
    render_sections,
    update_document,
)
from hcvstr.studies.runner import PAPERS, QUICK_SCALE, QUICK_SUBJECTS


def hcvstr(*args, cwd=None, timeout=300):
    return run_hcvstr(*args, cwd=cwd, timeout=timeout)


@pytest.fixture(scope="module")
def quick(tmp_path_factory):
    """One quick reproduction of both papers (serial: no process-pool start-up per protocol)."""
    out = tmp_path_factory.mktemp("repro") / "out"
    r = hcvstr("reproduce", "all", "--quick", "--jobs", "1", "-o", out)
    assert r.returncode == 0, r.stderr[-3000:]
    return out, r


@pytest.mark.slow
def test_quick_writes_every_output(quick):
    out, r = quick
    assert re.search(r"^total wall time \d+\.\d s$", r.stdout, re.M)
    for paper, spec in PAPERS.items():
        d = out / paper
        for name in ("summary.md", "scorecard.csv", "run.json"):
            assert (d / name).is_file(), f"{paper}/{name}"
        for stem in spec.protocols:
            assert (d / f"{stem}.nc").is_file()
            assert not (d / f"{stem}.nc.parts").exists()
            assert (d / stem / "report.md").is_file()
            assert f"{paper} {stem}: " in r.stdout
            assert f"[{paper} " in r.stderr and stem in r.stderr   # progress per protocol
        assert list((d / "figures").glob("*.png"))
        meta = json.loads((d / "run.json").read_text())
        assert meta["quick"] and meta["wall_s"] > 0 and meta["cpu_s"] > 0
        assert [p["protocol"] for p in meta["protocols"]] == list(spec.protocols)
        for p in meta["protocols"]:
            assert p["subjects"] == QUICK_SUBJECTS and p["episodes_scale"] == QUICK_SCALE
            assert p["run_cpu_s"] > 0 and p["analysis_cpu_s"] > 0          # CPU beside wall
            assert p["total_cpu_s"] == pytest.approx(p["run_cpu_s"] + p["analysis_cpu_s"],
                                                     abs=0.02)
            assert set(p["analysis_step_cpu_s"]) >= {"findings scorecard"}
            for f in p["figures"]:
                assert (d / f["path"]).is_file()
        assert "**Quick run**" in (d / "summary.md").read_text()


@pytest.mark.slow
def test_scorecards_have_every_finding_and_a_verdict(quick):
    out, _ = quick
    findings = load_findings()
    for paper, spec in PAPERS.items():
        card = pd.read_csv(out / paper / "scorecard.csv", keep_default_na=False)
        assert "reproduced" in card.columns
        assert set(card["reproduced"]) <= {"yes", "no", "not tested"}
        expected = {f.id for f in findings if f.protocol in spec.protocols}
        assert sorted(card["id"]) == sorted(expected)          # one row per finding
        assert {"first_mean", "first_sd", "second_mean", "protocol"} <= set(card.columns)
    paths = pd.read_csv(out / "huang2024" / "path_lengths.csv")
    assert len(paths) == 14 and set(paths["protocol"]) == {"huang2024_static",
                                                         "huang2024_dynamic"}
    assert (paths["shortest_path"] > 0).all() and (paths["final_mean"] >= paths[
        "shortest_path"] - 1e-9).all()
    checks = pd.read_csv(out / "huang2024" / "extra_checks.csv", keep_default_na=False)
    assert set(checks["reproduced"]) <= {"yes", "no", "not tested"} and len(checks) == 22
    assert (checks["role"] == "claim").sum() == 10                 # 12 controls beside them


@pytest.mark.slow
def test_doc_tables_from_the_quick_outputs(quick, tmp_path):
    out, _ = quick
    sections = render_sections(out, link_base=tmp_path)
    assert set(sections) == set(SECTION_KEYS)
    assert "78.26" in sections["table3-paths"] and "Shortest possible path" in \
        sections["table3-paths"]
    for exp in EXPERIMENTS:
        assert "Scorecard verdict:" in sections[exp.key]
    for link in re.findall(r"\]\(([^)#]+\.png)\)", "\n".join(sections.values())):
        assert (tmp_path / link).resolve().is_file(), link
    doc = tmp_path / "doc.md"
    doc.write_text("# t\n\nprose stays\n\n" + "\n".join(
        f"<!-- BEGIN GENERATED: {k} -->\nold\n<!-- END GENERATED: {k} -->\n"
        for k in SECTION_KEYS))
    assert main(["--reproduction", str(out), "--doc", str(doc), "--check"]) == 1
    assert update_document(doc, out) is True
    text = doc.read_text()
    assert "prose stays" in text and "\nold\n" not in text and "| `vte-dyna-q` | 78.26 |" in text
    assert update_document(doc, out, check=True) is False
    assert main(["--reproduction", str(out), "--doc", str(doc), "--check"]) == 0
    doc.write_text(text.replace("<!-- BEGIN GENERATED: timing -->", "")
                   .replace("<!-- END GENERATED: timing -->", ""))
    assert main(["--reproduction", str(out), "--doc", str(doc)]) == 2


@pytest.mark.slow
def test_existing_outputs_need_force(quick):
    out, _ = quick
    before = (out / "bett2012" / "scorecard.csv").stat().st_mtime_ns
    r = hcvstr("reproduce", "bett2012", "--quick", "-o", out, timeout=120)
    assert r.returncode == 2 and r.stdout == ""
    assert r.stderr.count("\n") == 1 and "exists; pass --force" in r.stderr
    assert (out / "bett2012" / "scorecard.csv").stat().st_mtime_ns == before


@pytest.mark.slow
def test_quiet_prints_the_summary_only(tmp_path):
    """--quiet: no progress line or bar on stderr; the closing summary on stdout."""
    r = hcvstr("reproduce", "tolman1930", "--quick", "--quiet", "-o", tmp_path / "out",
               timeout=300)
    assert r.returncode == 0 and r.stderr == "", r.stderr
    assert "tolman1930: " in r.stdout and "total wall time" in r.stdout
    assert (tmp_path / "out" / "tolman1930" / "summary.md").is_file()


@pytest.mark.parametrize("args", [
    ["reproduce", "huang2025"],
    ["reproduce"],
    ["reproduce", "all", "--jobs", "0"],
    ["reproduce", "all", "--quick", "--frobnicate"],
    ["reproduce", "all", "--quick", "-o", "{file}"],
], ids=["unknown-paper", "no-paper", "jobs-0", "unknown-option", "output-is-a-file"])
def test_bad_arguments_exit_2_with_one_line(args, tmp_path, monkeypatch, capsys):
    f = tmp_path / "file.txt"
    f.write_text("x")
    monkeypatch.chdir(tmp_path)
    r = run_main(cli_main, [a.format(file=f) for a in args], capsys)
    assert (r.returncode, r.stdout) == (2, "")
    assert r.stderr.count("\n") == 1, r.stderr
    assert list(tmp_path.iterdir()) == [f]                     # nothing written


def test_scorecard_when_no_finding_can_be_tested():
    ds = make_dataset("tmaze_sweep_vs_nosweep", n_subjects=2, n_episodes=10, seed=0, record=())
    card = scorecard(ds)
    assert len(card) == 6 and set(card["reproduced"]) == {"not tested"}   # need >= 22 episodes
    assert (card["role"] == "claim").sum() == 2               # and 4 controls, not tested
    assert card["p"].isna().all()


def test_experiment_verdict_words():
    yes, no, nt = ({"reproduced": v} for v in ("yes", "no", "not tested"))
    assert experiment_verdict([yes, yes, nt]) == "reproduced"
    assert experiment_verdict([yes, no]) == "partly (1 of 2)"
    assert experiment_verdict([no]) == "not reproduced"
    assert experiment_verdict([nt]) == "not tested" and experiment_verdict([]) == "not run"


def test_default_paths_are_the_checkouts():
    assert DEFAULT_DOC == DOCS / "reproduction.md" and DEFAULT_REPRODUCTION == ROOT / "reproduction"


@pytest.mark.skipif(not (DEFAULT_REPRODUCTION / "huang2024" / "run.json").is_file(),
                    reason="no committed reproduction")
def test_docs_reproduction_md_is_up_to_date():
    assert update_document(DEFAULT_DOC, DEFAULT_REPRODUCTION, check=True) is False, (
        "docs/reproduction.md is out of date: run `python -m hcvstr.studies.reproduction_tables`")
