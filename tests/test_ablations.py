"""Controls of a claim: ablations and the model as printed, scored beside the claim, not counted.

A control (``ablates`` / ``variant_of`` in ``analysis/findings.toml``, or an extra check of
``hcvstr.studies.huang2024`` with a ``role``) is tested by the scorecard's rule and shown right
after its claim with its verdict in words, but it never enters "k of n reproduced", an
experiment's verdict, or the Holm family of a claim. The synthetic datasets here plant the
result the one-rat evidence measured: the gated rats without a sweep end where the model does.
"""

import json

import numpy as np
import pandas as pd
import pytest
from _analysis_data import make_dataset
from hcvstr.analysis import report, stats
from hcvstr.analysis.findings import (
    FINDINGS_FILE,
    counted,
    load_findings,
    reading,
    scorecard,
)
from hcvstr.analysis.measures import trial_table

from hcvstr import ConfigError
from hcvstr.studies import huang2024, scoring
from hcvstr.studies.reproduction_tables import (
    EXPERIMENTS,
    control_summary,
    experiment_verdict,
    load_reproduction,
    render_experiment,
    render_overview,
    render_path_table,
)

FIG10 = "huang2024-fig10-path-shorter-with-sweeps"
FIG11 = "huang2024-fig11-path-steadier-with-sweeps"
GATE = "ventral-striatal gate"
PRINTED = "the paper's model as printed"

#: Every shipped control: id -> (role, the claim it belongs to, component).
SHIPPED_CONTROLS = {
    "huang2024-fig10-path-shorter-than-gated-no-sweep": ("ablation", FIG10, GATE),
    "huang2024-fig10-path-shorter-with-sweeps-as-printed": ("variant", FIG10, PRINTED),
    "huang2024-fig11-path-steadier-than-gated-no-sweep": ("ablation", FIG11, GATE),
    "huang2024-fig11-path-steadier-with-sweeps-as-printed": ("variant", FIG11, PRINTED),
    "huang2024-static-final-path-vs-gated-dyna-q":
        ("ablation", "huang2024-static-final-path-vs-dyna-q", GATE),
    "huang2024-static-final-path-vs-gated-no-sweep":
        ("ablation", "huang2024-static-final-path-vs-dyna-q", GATE),
    "huang2024-static-final-path-as-printed-vs-sarsa":
        ("variant", "huang2024-static-final-path-vs-sarsa", PRINTED),
    "huang2024-static-final-path-as-printed-vs-dyna-q":
        ("variant", "huang2024-static-final-path-vs-dyna-q", PRINTED),
    "huang2024-static-depth-falls-as-printed":
        ("variant", "huang2024-static-depth-falls", PRINTED),
    "huang2024-static-certainty-rises-as-printed":
        ("variant", "huang2024-static-certainty-rises", PRINTED),
    "huang2024-dynamic-final-path-vs-gated-dyna-q":
        ("ablation", "huang2024-dynamic-final-path-vs-dyna-q", GATE),
    "huang2024-dynamic-final-path-vs-gated-no-sweep":
        ("ablation", "huang2024-dynamic-final-path-vs-dyna-q", GATE),
    "huang2024-dynamic-final-path-as-printed-vs-sarsa":
        ("variant", "huang2024-dynamic-final-path-vs-sarsa", PRINTED),
    "huang2024-dynamic-final-path-as-printed-vs-dyna-q":
        ("variant", "huang2024-dynamic-final-path-vs-dyna-q", PRINTED),
}


# -- the findings file --------------------------------------------------------------------------

def test_the_shipped_controls_name_their_claims():
    found = {f.id: f for f in load_findings()}
    controls = {i: (f.role, f.of, f.component) for i, f in found.items() if f.role != "claim"}
    assert controls == SHIPPED_CONTROLS
    for fid, (_, of, _) in controls.items():
        claim = found[of]
        assert claim.role == "claim" and claim.protocol == found[fid].protocol
        assert found[fid].family not in {f.family for f in found.values()
                                         if f.role == "claim" and f.family}
    # the ablations' claims say what their contrast cannot isolate
    assert "cannot separate" in found["huang2024-static-final-path-vs-gated-dyna-q"].claim
    assert "forward sweep alone" in found["huang2024-static-final-path-vs-gated-no-sweep"].claim


_A = 'ablates = "huang2024-fig10-path-shorter-with-sweeps"\n'
_C = 'component = "ventral-striatal gate"\n'
_ME = "finding 'huang2024-fig10-path-shorter-than-gated-no-sweep'"
BAD = [  # (id, old, new, message with {f} for the file)
    ("unknown-id", _A, 'ablates = "huang2024-fig10-path-shorter-with-sweep"\n',
     "{f}: " + _ME + ": ablates: expected the id of a claim in this file, got "
     "'huang2024-fig10-path-shorter-with-sweep' (did you mean "
     "'huang2024-fig10-path-shorter-with-sweeps'?)"),
    ("a-control-of-a-control", _A,
     'ablates = "huang2024-fig10-path-shorter-with-sweeps-as-printed"\n',
     "{f}: " + _ME + ": ablates: expected the id of a claim (not of another ablation or "
     "variant), got 'huang2024-fig10-path-shorter-with-sweeps-as-printed' (e.g. ablates = "
     '"huang2024-fig10-path-shorter-with-sweeps")'),
    ("no-component", _A + _C, _A,
     "{f}: " + _ME + ": component: expected what the control keeps or varies, with ablates or "
     'variant_of, got no component key (e.g. component = "ventral-striatal gate")'),
    ("component-alone", _A + _C + 'isolates = "forward sweep"\n', _C,
     "{f}: " + _ME + ": component: expected no component without ablates or variant_of, got "
     "'ventral-striatal gate' (e.g. ablates = \"<id of the claim>\", component = "
     '"ventral-striatal gate")'),
    ("both", _A, _A + 'variant_of = "huang2024-fig11-path-steadier-with-sweeps"\n',
     "{f}: " + _ME + ": variant_of: expected either ablates or variant_of, not both, got "
     "'huang2024-fig11-path-steadier-with-sweeps' (e.g. ablates = \"<id of the claim>\")"),
    ("empty", _A, 'ablates = ""\n',
     "{f}: " + _ME + ": ablates: expected a non-empty string, got '' (e.g. ablates = "
     '"<id of the claim>")'),
    ("not-a-string", _C, "component = 3\n",
     "{f}: " + _ME + ": component: expected a non-empty string, got 3 (e.g. component = "
     '"ventral-striatal gate")'),
    ("another-protocol", _A, 'ablates = "huang2024-static-final-path-vs-dyna-q"\n',
     "{f}: " + _ME + ": protocol: expected the protocol of the claim it tests "
     "('huang2024_static'), got 'tmaze_sweep_vs_nosweep' (e.g. protocol = "
     '"huang2024_static")'),
    ("isolates-on-a-variant", 'variant_of = "huang2024-fig10-path-shorter-with-sweeps"\n',
     'variant_of = "huang2024-fig10-path-shorter-with-sweeps"\nisolates = "x"\n',
     "{f}: finding 'huang2024-fig10-path-shorter-with-sweeps-as-printed': isolates: expected "
     "isolates only with ablates (what the model has and the ablation's group lacks), got 'x' "
     '(e.g. ablates = "<id of the claim>", isolates = "forward sweep")'),
    ("a-claims-family", 'family = "huang2024-static-final-path-as-printed"\n',
     'family = "huang2024-static-final-path"\n',
     "{f}: finding 'huang2024-static-final-path-as-printed-vs-sarsa': family: expected a "
     "family of no counted finding (a control would change the claims' Holm adjustment), got "
     "'huang2024-static-final-path' (e.g. family = \"huang2024-static-final-path-controls\")"),
]


@pytest.mark.parametrize("old, new, message", [b[1:] for b in BAD], ids=[b[0] for b in BAD])
def test_bad_control_keys_are_one_line_errors(tmp_path, old, new, message):
    good = FINDINGS_FILE.read_text()
    assert old in good
    p = tmp_path / "findings.toml"
    p.write_text(good.replace(old, new, 1))
    with pytest.raises(ConfigError) as err:
        load_findings(p)
    assert str(err.value) == message.format(f=p)


# -- scoring ------------------------------------------------------------------------------------

def _card(**kw):
    ds = make_dataset("tmaze_sweep_vs_nosweep", n_subjects=6, seed=7, record=(), **kw)
    return ds, scorecard(ds).set_index("id", drop=False)


def test_a_control_is_scored_by_the_same_rule_beside_its_claim_and_not_counted():
    ds, card = _card(controls=True)
    _, bare = _card()
    # the claims are the same with or without the control groups (the paper's rats come first)
    cols = ["estimate", "ci_low", "ci_high", "p", "p_adjusted", "reproduced"]
    pd.testing.assert_frame_equal(card.loc[[FIG10, FIG11], cols], bare.loc[[FIG10, FIG11], cols])
    # the ablation: the Welch test of the per-rat means from episode 20, model − gated-no-sweep
    t = trial_table(ds)
    late = t[t["episode"] >= 20].groupby(["algorithm", "subject"])["path_length"].mean()
    want = stats.welch(late["vte-dyna-q"], late["gated-no-sweep"]).iloc[0]
    abl = card.loc["huang2024-fig10-path-shorter-than-gated-no-sweep"]
    assert abl["estimate"] == pytest.approx(want["estimate"], abs=1e-12)
    assert abl["p"] == pytest.approx(want["p"], abs=1e-12) and abl["p_adjusted"] == abl["p"]
    # planted: the claims hold, the gated rat without a sweep does as well (not shorter)
    assert card.loc[[FIG10, FIG11], "reproduced"].tolist() == ["yes", "yes"]
    assert abl["reproduced"] == "no" and abl["role"] == "ablation" and abl["of"] == FIG10
    assert abl["reading"] == ("carried by the ventral-striatal gate, not the forward sweep: not "
                              "reproduced against gated-no-sweep, which has it")
    printed = card.loc["huang2024-fig10-path-shorter-with-sweeps-as-printed"]
    assert (printed["reproduced"], printed["reading"]) == ("yes", "holds for " + PRINTED)
    assert counted(card)["id"].tolist() == [FIG10, FIG11]
    assert card.loc[FIG10, "role"] == "claim" and card.loc[FIG10, "reading"] == ""
    # the run's report: 2 of 2, the controls listed after their claim and not counted
    md = report._findings_md(card.reset_index(drop=True))
    assert md[2].startswith("2 of 2 tested findings reproduced (0 not tested).")
    assert "Beside them, 4 controls" in md[2]
    rows = [line.split(" | ")[0].lstrip("| ") for line in md[6:] if line.startswith("| ")]
    assert rows == [FIG10, "↳ huang2024-fig10-path-shorter-than-gated-no-sweep",
                    "↳ huang2024-fig10-path-shorter-with-sweeps-as-printed", FIG11,
                    "↳ huang2024-fig11-path-steadier-than-gated-no-sweep",
                    "↳ huang2024-fig11-path-steadier-with-sweeps-as-printed"]
    # the control's reading is too long for its cell: a numbered note under the table
    assert md[7].endswith("| no (note 1) |")
    assert any(line.startswith("1. *carried by the ventral-striatal gate, not the forward sweep")
               for line in md)


def test_a_sweep_effect_beyond_the_gate_is_reported_as_such():
    beyond = {"gated-no-sweep": {"path_final": 14.0, "path_noise": 5.0, "tau": 15.0}}
    _, card = _card(controls=True, effects=beyond)
    abl = card.loc["huang2024-fig10-path-shorter-than-gated-no-sweep"]
    assert abl["reproduced"] == "yes"
    assert abl["reading"] == ("not carried by the ventral-striatal gate alone, the forward sweep "
                              "adds to it: reproduced against gated-no-sweep too")


def test_an_exact_difference_is_decided_by_its_sign():
    """Every gated rat on the 9-step path from episode 20, SD 0: no p exists, the sign decides."""
    ds = make_dataset("tmaze_sweep_vs_nosweep", n_subjects=6, seed=7, record=(), controls=True)
    t = trial_table(ds)
    late = t["episode"] >= 20
    for algorithm, path in (("vte-dyna-q", 9.0), ("gated-no-sweep", 9.0),
                            ("vte-dyna-q-printed", 10.0)):
        t.loc[late & (t["algorithm"] == algorithm), "path_length"] = path
    card = scorecard(ds, trials=t).set_index("id")
    shorter = card.loc["huang2024-fig10-path-shorter-than-gated-no-sweep"]
    assert shorter["estimate"] == 0.0 and np.isnan(shorter["p"])
    assert shorter["note"].startswith("no variance")
    assert shorter["reproduced"] == "no"                   # an exact 0 is not < 0
    assert shorter["reading"].startswith("carried by the ventral-striatal gate")
    steadier = card.loc["huang2024-fig11-path-steadier-than-gated-no-sweep"]
    assert steadier["estimate"] == 0.0 and steadier["reproduced"] == "no"
    # the model (SD 0) against the ungated no-sweep rat (SD > 0): a t test as before
    assert np.isfinite(card.loc[FIG11, "p"]) and card.loc[FIG11, "reproduced"] == "yes"
    # an exact difference of the expected sign is yes: model 9 against printed 10, every rat
    t.loc[late & (t["algorithm"] == "no-sweep"), "path_length"] = 10.0
    card = scorecard(ds, trials=t).set_index("id")
    assert card.loc[FIG10, "estimate"] == -1.0 and np.isnan(card.loc[FIG10, "p"])
    assert card.loc[FIG10, "reproduced"] == "yes"
    assert card.loc["huang2024-fig10-path-shorter-with-sweeps-as-printed",
                    "reproduced"] == "no"                  # printed 10 − no-sweep 10 = 0


@pytest.mark.parametrize("claim, control, words", [
    ("yes", "yes", "not carried by the C alone: reproduced against g too"),
    ("no", "yes", "not carried by the C alone: reproduced against g too (the claim itself is "
                  "not reproduced)"),
    ("yes", "no", "carried by the C: not reproduced against g, which has it"),
    ("no", "no", "not reproduced against g either"),
    ("not tested", "no", "not reproduced against g"),
    ("yes", "not tested", "not tested"),
])
def test_the_words_of_an_ablation(claim, control, words):
    assert reading("ablation", "C", "g", control, claim) == words
    assert reading("claim", "", "", "yes", "yes") == ""


def test_the_words_name_what_an_ablation_isolates():
    assert reading("ablation", "C", "g", "no", "yes", "S") == ("carried by the C, not the S: not "
                                                               "reproduced against g, which has it")
    assert reading("ablation", "C", "g", "yes", "yes", "S") == ("not carried by the C alone, the S "
                                                                "adds to it: reproduced against g "
                                                                "too")
    assert reading("ablation", "C", "g", "no", "no", "S") == "not reproduced against g either"
    found = {f.id: f for f in load_findings()}
    assert found["huang2024-static-final-path-vs-gated-dyna-q"].isolates == (
        "forward sweep with the model's own learning rules")
    assert {f.isolates for f in found.values() if f.role == "ablation"} == {
        "forward sweep", "forward sweep with the model's own learning rules"}


# -- the paper's tables -------------------------------------------------------------------------

@pytest.fixture(scope="module")
def reproduction(tmp_path_factory):
    """A huang2024 reproduction directory from synthetic runs with the control groups."""
    d = tmp_path_factory.mktemp("repro") / "huang2024"
    d.mkdir()
    findings = {f.id: f for f in load_findings()}
    cards, tables, bare = [], huang2024.Tables(), huang2024.Tables()
    for stem in ("tmaze_sweep_vs_nosweep", "huang2024_static", "huang2024_dynamic"):
        for controls, tab in ((True, tables), (False, bare)):
            ds = make_dataset(stem, n_subjects=6, seed=11, record=(), controls=controls)
            t = trial_table(ds)
            tab.add(stem, ds, t)
            if controls:
                card = scorecard(ds, trials=t)
                sides = pd.DataFrame([scoring.finding_sides(findings[i], t) for i in card["id"]])
                card = pd.concat([card, sides], axis=1)
                card.insert(0, "protocol", stem)
                cards.append(card)
    pd.concat(cards, ignore_index=True).to_csv(d / "scorecard.csv", index=False)
    tables.write(d)
    (d / "run.json").write_text(json.dumps({"paper": "huang2024", "protocols": []}))
    bare_dir = d.parent / "bare"
    bare_dir.mkdir()
    bare.write(bare_dir)
    return load_reproduction(d), bare_dir


def _experiment(key):
    return next(e for e in EXPERIMENTS if e.key == key)


def test_the_tables_show_each_control_beside_its_claim(reproduction):
    rep, _ = reproduction
    text = render_experiment(rep, _experiment("fig10-11"))
    ids = [line.split("`")[1] for line in text.splitlines() if line.startswith("| ")
           and "`" in line and "huang2024-" in line]
    assert ids == [FIG10, "huang2024-fig10-path-shorter-than-gated-no-sweep",
                   "huang2024-fig10-path-shorter-with-sweeps-as-printed", FIG11,
                   "huang2024-fig11-path-steadier-than-gated-no-sweep",
                   "huang2024-fig11-path-steadier-with-sweeps-as-printed"]
    assert "| ↳ ablation: `huang2024-fig10-path-shorter-than-gated-no-sweep`" in text
    assert ("no: *carried by the ventral-striatal gate, not the forward sweep: not reproduced "
            "against gated-no-sweep, which has it*") in text
    assert "**not counted** in the verdict" in text
    # the verdict counts the claims only
    assert "**Scorecard verdict: reproduced.**" in text
    overview = render_overview({"huang2024": rep})
    row = next(line for line in overview.splitlines() if "`tmaze_sweep_vs_nosweep`" in line)
    assert row.endswith("| 2 of 2 | **reproduced** | ablations, ventral-striatal gate: 2 "
                        "carried by it; as printed: 2 of 2 hold |")


def test_the_extra_checks_carry_the_same_controls(reproduction):
    rep, bare_dir = reproduction
    checks = rep.checks.set_index("id")
    bare = pd.read_csv(bare_dir / "extra_checks.csv", keep_default_na=False,
                       na_values=["", "nan"]).set_index("id")
    claims = checks[checks["role"] == "claim"]
    # without the control groups the controls are not tested; the claims are the same
    assert set(bare.loc[bare["role"] != "claim", "reproduced"]) == {"not tested"}
    bare = bare[bare["role"] == "claim"]
    assert sorted(claims.index) == sorted(bare.index) and len(bare) == 8   # no reversal run
    cols = ["estimate", "p", "p_adjusted", "reproduced", "family"]
    pd.testing.assert_frame_equal(claims.loc[bare.index, cols], bare[cols])
    for prefix in ("huang2024-static-converges-faster", "huang2024-static-steadier",
                   "huang2024-dynamic-steadier"):
        for g in ("gated-dyna-q", "gated-no-sweep"):
            row = checks.loc[f"{prefix}-vs-{g}"]
            assert (row["role"], row["of"], row["component"]) == ("ablation",
                                                                  f"{prefix}-vs-dyna-q", GATE)
            assert row["second_label"] == g and pd.isna(row["family"])     # no family
        for other in ("sarsa", "dyna-q"):
            row = checks.loc[f"{prefix}-as-printed-vs-{other}"]
            assert (row["role"], row["of"], row["first_label"]) == (
                "variant", f"{prefix}-vs-{other}", "vte-dyna-q-printed")
            assert row["family"] == f"{prefix}-as-printed"
    assert "cannot separate" in checks.loc["huang2024-static-steadier-vs-gated-dyna-q", "claim"]
    # shown beside the claim in Table 3's section, counted nowhere
    text = render_experiment(rep, _experiment("table3"))
    order = [line.split("`")[1] for line in text.splitlines()
             if line.startswith("| ") and "converges-faster" in line]
    assert order == ["huang2024-static-converges-faster-vs-sarsa",
                     "huang2024-static-converges-faster-as-printed-vs-sarsa",
                     "huang2024-static-converges-faster-vs-dyna-q",
                     "huang2024-static-converges-faster-vs-gated-dyna-q",
                     "huang2024-static-converges-faster-vs-gated-no-sweep",
                     "huang2024-static-converges-faster-as-printed-vs-dyna-q"]
    rows = [r for r in (rep.scorecard.to_dict("records")
                        + rep.checks.to_dict("records")) if r["id"].startswith("huang2024-stat")]
    assert experiment_verdict(rows) == experiment_verdict([r for r in rows
                                                           if r["role"] == "claim"])


def test_the_path_tables_keep_the_papers_holm_family(reproduction):
    rep, bare_dir = reproduction
    bare = pd.read_csv(bare_dir / "path_lengths.csv")
    for protocol in ("huang2024_static", "huang2024_dynamic"):
        t = rep.paths[rep.paths["protocol"] == protocol].set_index("group")
        b = bare[bare["protocol"] == protocol].set_index("group")
        assert list(t.index) == [*b.index, "gated-dyna-q", "gated-no-sweep",
                                 "vte-dyna-q-printed"]
        cols = ["final_mean", "vs_reference_estimate", "vs_reference_p_holm"]
        pd.testing.assert_frame_equal(t.loc[b.index, cols], b[cols])
        # the controls Holm-adjusted among themselves
        ctl = list(huang2024.CONTROLS)
        p = [stats.welch(rep_final(rep, protocol, g), rep_final(rep, protocol, "vte-dyna-q"))
             .iloc[0]["p"] for g in ctl]
        want = stats.holm(pd.DataFrame({"p": p}))["p_holm"].to_numpy()
        assert t.loc[ctl, "vs_reference_p_holm"].to_numpy() == pytest.approx(want, abs=1e-12)
    table = render_path_table(rep, "huang2024_static")
    assert "| `gated-dyna-q` | – (ablation) |" in table
    assert "| `vte-dyna-q-printed` | 78.26 (its model) |" in table


def rep_final(rep, protocol, group):
    """A group's per-rat final path, recomputed from the synthetic run (seed 11, controls)."""
    ds = make_dataset(protocol, n_subjects=6, seed=11, record=(), controls=True)
    t = trial_table(ds)
    n = t["episode"].nunique()
    w = huang2024._final_window(n)
    last = t[(t["episode"] > t["episode"].max() - w) & (t["group"] == group)]
    return last.groupby("subject")["path_length"].mean()


def test_control_summary_without_controls_is_a_dash():
    assert control_summary([{"reproduced": "yes"}]) == "–"
    assert control_summary([{"role": "ablation", "reproduced": "not tested"}]) == "1 not tested"
