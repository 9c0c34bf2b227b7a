"""The findings scorecard says yes on data built to agree and no on data built to contradict."""


import numpy as np
import pytest
import tomllib
from _analysis_data import make_dataset
from _shared import DOCS, PROTOCOLS
from hcvstr.analysis import stats
from hcvstr.analysis.data import normalise_name
from hcvstr.analysis.findings import (
    FINDINGS_FILE,
    counted,
    load_findings,
    score_findings,
    scorecard,
)

from hcvstr import ConfigError

SHIPPED = ("tmaze_sweep_vs_nosweep", "tmaze_reversal", "bett2012_spatial_reversal",
           "bett2012_visual_discrimination", "huang2024_static", "huang2024_dynamic",
           "tolman1930_latent_learning", "tolman1930_detour", "hippocampal_dose_response")


def _verdicts(ds):
    card = scorecard(ds)
    return dict(zip(card["id"], card["reproduced"], strict=True)), card


def test_shipped_findings_cover_the_issue():
    found = load_findings()
    ids = {f.id for f in found}
    assert len(ids) == len(found) >= 24
    assert {normalise_name(f.protocol) for f in found} == set(SHIPPED)
    for must in ("bett2012-sr-sham-vte-pre-gt-post", "bett2012-sr-lesion-vte-pre-eq-post",
                 "bett2012-sr-lesion-less-accurate", "bett2012-vd-acquisition-equal",
                 "bett2012-vd-vte-equal", "bett2012-vd-third-choice-vte-sham",
                 "bett2012-vd-third-choice-accuracy-lesion", "vte-falls-with-learning",
                 "vte-rises-after-switch", "huang2024-fig10-path-shorter-with-sweeps",
                 "huang2024-fig11-path-steadier-with-sweeps",
                 "huang2024-static-final-path-vs-sarsa", "huang2024-dynamic-final-path-vs-dyna-q",
                 "huang2024-static-depth-falls", "huang2024-static-certainty-rises"):
        assert must in ids, must
    for f in found:
        assert f.citation and f.claim and f.rule and f.protocol_file


@pytest.mark.skipif(not PROTOCOLS.is_dir(), reason="no shipped protocols in this checkout")
def test_findings_name_the_shipped_protocols_by_their_protocol_name():
    for f in load_findings():
        path = PROTOCOLS.parent / f.protocol_file
        assert path.is_file(), f.protocol_file
        name = tomllib.loads(path.read_text())["protocol"]["name"]
        assert normalise_name(name) == normalise_name(f.protocol), (f.id, name)


# ---- Bett et al. 2012 ---------------------------------------------------------------------------

def test_spatial_reversal_agrees_when_built_to_agree():
    ds = make_dataset("bett2012_spatial_reversal", n_subjects=20, seed=0, record=(),
                      effects={"lesion": {"p_pre": 0.2, "p_post": 0.8}})
    verdicts, card = _verdicts(ds)
    assert set(verdicts.values()) == {"yes"}, card[["id", "estimate", "p", "note"]]


def test_spatial_reversal_says_no_when_built_to_contradict():
    contra = {"sham": {"vte_pre": 0.3, "vte_post": 1.5, "vte_learn": 0.0},   # post > pre
              "lesion": {"vte_pre": 3.0, "vte_post": 0.3, "p_pre": 0.5,       # big pre-post gap
                         "p_post": 0.98}}                                       # more accurate
    verdicts, card = _verdicts(make_dataset("bett2012_spatial_reversal", n_subjects=10,
                                            seed=1, record=(), effects=contra))
    assert set(verdicts.values()) == {"no"}, card[["id", "estimate", "p"]]
    row = card.set_index("id").loc["bett2012-sr-sham-vte-pre-gt-post"]
    assert row["estimate"] < 0 and row["p"] < 0.05  # significant, but the wrong way: still no


def test_visual_discrimination_agrees_and_contradicts():
    agree = make_dataset("bett2012_visual_discrimination", n_subjects=20, seed=2, record=(),
                         effects={"default": {"p_pre": 0.8}})
    verdicts, card = _verdicts(agree)
    assert set(verdicts.values()) == {"yes"}, card[["id", "estimate", "p", "margin"]]
    contra = {"default": {"vte_per_choice": -0.5, "p_per_choice": -0.3, "p_post": 0.6},
              "lesion": {"p_pre": 0.2, "p_post": 0.3, "vte_post": 2.0, "vte_learn": 2.0,
                         "vte_per_choice": -0.5, "p_per_choice": -0.3}}
    verdicts, card = _verdicts(make_dataset("bett2012_visual_discrimination", n_subjects=10,
                                            seed=3, record=(), effects=contra))
    assert set(verdicts.values()) == {"no"}, card[["id", "estimate", "p"]]


def test_missing_group_is_not_tested_never_yes():
    ds = make_dataset("bett2012_spatial_reversal", n_subjects=4, seed=0, record=())
    ds = ds.isel(subject=np.nonzero(ds["group"].values == "sham")[0])
    verdicts, card = _verdicts(ds)
    assert verdicts["bett2012-sr-sham-vte-pre-gt-post"] in ("yes", "no")
    for fid in ("bett2012-sr-lesion-vte-pre-eq-post", "bett2012-sr-lesion-less-accurate"):
        assert verdicts[fid] == "not tested"
        assert "lesion" in card.set_index("id").loc[fid, "note"]


# ---- VTE over learning, Huang et al. 2024 -------------------------------------------------------

def test_tmaze_reversal_agrees_and_contradicts():
    verdicts, _ = _verdicts(make_dataset("tmaze_reversal", n_subjects=8, seed=4, record=()))
    assert set(verdicts.values()) == {"yes"}
    contra = {"default": {"vte_learn": -1.0, "vte_pre": 1.5, "vte_post": 1.5,
                          "depth_start": 1.0, "depth_final": 5.0,
                          "cert_start": 0.8, "cert_final": 0.2}}
    verdicts, card = _verdicts(make_dataset("tmaze_reversal", n_subjects=8, seed=5, record=(),
                                            effects=contra))
    assert set(verdicts.values()) == {"no"}, card[["id", "estimate", "p"]]


def test_obstacle_mazes_say_no_when_the_model_is_worse_and_use_holm():
    contra = {"vte-dyna-q": {"path_final": 25.0, "depth_start": 1.0, "depth_final": 4.0}}
    verdicts, card = _verdicts(make_dataset("huang2024_static", n_subjects=6, seed=6,
                                            record=(), effects=contra))
    assert verdicts["huang2024-static-final-path-vs-sarsa"] == "no"
    assert verdicts["huang2024-static-final-path-vs-dyna-q"] == "no"
    assert verdicts["huang2024-static-depth-falls"] == "no"
    verdicts, card = _verdicts(make_dataset("huang2024_dynamic", n_subjects=6, seed=6,
                                            record=()))
    assert verdicts["huang2024-dynamic-final-path-vs-sarsa"] == "yes"
    fam = card[card["id"].isin(["huang2024-dynamic-final-path-vs-sarsa",
                                "huang2024-dynamic-final-path-vs-dyna-q"])]
    assert np.allclose(fam["p_adjusted"], stats.holm(fam[["p"]])["p_holm"])
    assert (fam["p_adjusted"] >= fam["p"]).all()


def test_sweep_vs_no_sweep_contradicted():
    contra = {"vte-dyna-q": {"path_final": 20.0, "path_noise": 6.0},
              "no-sweep": {"path_final": 8.0, "path_noise": 1.0}}
    verdicts, card = _verdicts(make_dataset("tmaze_sweep_vs_nosweep", n_subjects=6, seed=7,
                                            record=(), effects=contra))
    claims = counted(card)
    assert set(claims["reproduced"]) == {"no"} and len(claims) == 2
    # without the control groups in the data their rows are not tested, never yes
    assert set(card.loc[card["role"] != "claim", "reproduced"]) == {"not tested"}


# ---- matching datasets, the findings file -----------------------------------------------------

def test_protocol_names_match_hyphenated_and_unknown_protocols_get_no_rows(tmp_path):
    ds = make_dataset("tmaze_reversal", n_subjects=2, seed=0, record=())
    ds.attrs.update(protocol_name="tmaze-reversal", protocol_file="elsewhere.toml")
    assert len(scorecard(ds)) == 6
    ds.attrs.update(protocol_name="my-own-task", protocol_file="my_own_task.toml")
    assert scorecard(ds).empty
    ds.to_netcdf(tmp_path / "own.nc")
    card = score_findings(tmp_path / "own.nc", include_unmatched=True)
    assert len(card) == len(load_findings()) and (card["reproduced"] == "not tested").all()


def test_bad_findings_files_raise_one_line_errors(tmp_path):
    good = FINDINGS_FILE.read_text()
    cases = {
        "unknown key": (good.replace('measure = "vte"\n', 'measur = "vte"\n', 1),
                        "unknown key 'measur' (did you mean 'measure'?)"),
        "bad test": (good.replace('test = "mixedlm"', 'test = "anova"', 1),
                     "test: expected one of mixedlm"),
        "equivalence without tost": (good.replace('test = "tost_paired"', 'test = "paired_t"'),
                                     "a tost_* test exactly when expected = 'equivalent'"),
    }
    for name, (text, message) in cases.items():
        p = tmp_path / f"{name.replace(' ', '_')}.toml"
        p.write_text(text)
        with pytest.raises(ConfigError) as err:
            load_findings(p)
        assert message in str(err.value) and str(p) in str(err.value), name
        assert "\n" not in str(err.value)
    with pytest.raises(ConfigError, match="no such findings file"):
        load_findings(tmp_path / "missing.toml")


def test_docs_list_every_finding():
    text = (DOCS / "analysis.md").read_text()
    for f in load_findings():
        assert f"| `{f.id}` |" in text, f"docs/analysis.md has no row for {f.id}"
