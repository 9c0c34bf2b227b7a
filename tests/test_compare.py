"""Rats beside the model (analysis.compare): the rules by hand, and the comparison's verdicts.

A "lab cohort" here is a synthetic dataset (analysis.synthetic) of the Bett et al. spatial
reversal with every trial's path recorded; the "model" is another cohort of the same generator
(other seed). Planted: a sham rat makes more head turns at the choice point before it has
found the reward's place than after (zIdPhi pre − post ≈ 1.1 within-rat SD); reversed cohort:
fewer before than after (≈ −1.0).
"""

import dataclasses

import numpy as np
import pandas as pd
import pytest
from hcvstr.analysis.compare import (
    CONTRASTS,
    CompareParams,
    compare,
    per_subject_effects,
    simulate_cohorts,
    verdict,
)
from hcvstr.analysis.synthetic import make_dataset

from hcvstr import ConfigError

N_EPISODES = 150
REVERSED = {"sham": {"vte_pre": 0.4, "vte_post": 1.5}}


def _cohort(seed, n, effects=None):
    return make_dataset("bett2012_spatial_reversal", n_subjects=n, seed=seed,
                        record=list(range(N_EPISODES)), n_episodes=N_EPISODES, effects=effects)


#: The verdicts' tests score no published finding (the command-line tests do): faster.
_FAST = dict(params=CompareParams(seed=3, contrasts=("discovery",)), findings=())


@pytest.fixture(scope="module")
def model():
    return _cohort(1, 10)


@pytest.fixture(scope="module")
def same(model):
    return compare(_cohort(2, 10), model, **_FAST)


@pytest.fixture(scope="module")
def reversed_(model):
    return compare(_cohort(3, 10, REVERSED), model, **_FAST)


def _row(c, contrast, group):
    r = c.contrasts[(c.contrasts["contrast"] == contrast) & (c.contrasts["group"] == group)]
    assert len(r) == 1
    return r.iloc[0]


def test_per_subject_effects_by_hand():
    t = pd.DataFrame(dict(subject=[0, 0, 0, 1, 1, 2], group=["sham"] * 6,
                          trial_type=["pre", "post", "post", "pre", "post", "post"],
                          zidphi=[1.0, -0.5, 0.0, 0.5, 0.5, np.nan]))
    e = per_subject_effects(t, "discovery")
    assert e["first"].tolist()[:2] == [1.0, 0.5]
    assert e["second"].tolist()[:2] == [-0.25, 0.5]
    assert e["effect"].tolist()[:2] == [1.25, 0.0]
    assert np.isnan(e["effect"].iloc[2])           # subject 2: no pre trial, no zIdPhi
    assert e["n_first"].tolist() == [1, 1, 0] and e["n_second"].tolist() == [2, 1, 0]


def test_verdict_rules():
    assert verdict(0.01, 0.001, 0.1, margin=0.3) == "matches"      # within the margin first
    assert verdict(0.20, 0.001, 0.5, margin=0.3) == "differs"
    assert verdict(0.20, 0.300, 0.1, margin=0.3) == "inconclusive"
    assert verdict(1.00, np.nan, 0.5, margin=0.3) == "differs"     # exact, outside the margin
    assert verdict(np.nan, np.nan, np.nan, margin=0.3) == "not estimable"


def test_simulated_cohorts_are_seeded_and_sized():
    effects = np.array([0.0, 1.0, np.nan])
    a = simulate_cohorts(effects, 1, n_cohorts=2000, rng=np.random.default_rng(5))
    b = simulate_cohorts(effects, 1, n_cohorts=2000, rng=np.random.default_rng(5))
    assert np.array_equal(a, b) and set(np.unique(a)) == {0.0, 1.0}
    # each cohort of one is 0 or 1 with probability 1/2: 2000 draws, 4 SD = 0.045
    assert abs(a.mean() - 0.5) < 0.045
    # without replacement, cohorts of 2 out of {0, 1} are always {0, 1}: mean exactly 0.5
    c = simulate_cohorts(effects, 2, n_cohorts=50, rng=np.random.default_rng(5), replace=False)
    assert np.all(c == 0.5)


def test_parameters_are_checked():
    with pytest.raises(ConfigError, match="margin: expected a number >0"):
        CompareParams(margin=0)
    with pytest.raises(ConfigError, match="contrasts: expected a non-empty list of discovery"):
        CompareParams(contrasts=("both",))
    with pytest.raises(ConfigError, match="z_within"):
        CompareParams(z_within="rat")


@pytest.mark.slow
def test_a_cohort_of_the_same_generator_matches(same):
    c = same
    sham = _row(c, "discovery", "sham")
    assert sham["verdict"] == "matches"
    # planted pre − post ≈ 1.1 on both sides; the difference inside ±0.3 with its 90 % CI
    assert 0.8 < sham["rats_effect"] < 1.4 and 0.8 < sham["model_effect"] < 1.4
    assert -0.3 < sham["tost_ci_low"] < sham["difference"] < sham["tost_ci_high"] < 0.3
    # the rats' mean contrast falls inside the model cohorts' central 95 %
    assert 2.5 < sham["sim_percentile"] < 97.5
    assert not (c.contrasts["verdict"] == "differs").any(), c.contrasts
    # the same definitions on both sides, recorded
    assert c.params.z_within == "subject" and c.params.vte_threshold == 0.25


@pytest.mark.slow
def test_a_cohort_with_the_effect_reversed_differs(reversed_):
    c = reversed_
    sham = _row(c, "discovery", "sham")
    assert sham["verdict"] == "differs"
    # reversed: fewer head turns before discovery (the learning term at each block's start
    # still adds some, so the rats' contrast is ≈ −0.3, the model's ≈ +1.1)
    assert sham["rats_effect"] < -0.1 and sham["model_effect"] > 0.8
    assert sham["difference"] > 1.0 and sham["welch_p"] < 0.001 and sham["tost_p"] > 0.5
    # the trial-level interaction says the same: model contrast − rats contrast > 0
    assert sham["mixed_estimate"] > 1.0 and sham["mixed_p"] < 0.001
    # no model cohort of ten is as low as these rats
    assert sham["sim_percentile"] == 0.0
    # the lesioned rats were not reversed: not "differs"
    assert _row(c, "discovery", "lesion")["verdict"] != "differs"


def test_too_few_subjects_is_not_estimable_without_an_interval():
    small = make_dataset("bett2012_spatial_reversal", n_subjects=4, seed=1, record=list(range(40)),
                         n_episodes=40)
    one = make_dataset("bett2012_spatial_reversal", n_subjects=1, seed=2, record=list(range(40)),
                       n_episodes=40)
    c = compare(one, small, params=CompareParams(contrasts=("discovery",), n_cohorts=50),
                findings=())
    for r in c.contrasts.itertuples():
        assert r.verdict == "not estimable"
        assert r.note.startswith("not estimable: rats: 1 subject(s)")
        assert np.isnan(r.difference) and np.isnan(r.tost_ci_low) and np.isnan(r.tost_p)
        assert np.isnan(r.rats_ci_low)               # one rat: a mean but no interval


def test_no_behavioural_vte_is_refused_with_the_record_hint(model):
    bare = make_dataset("bett2012_spatial_reversal", n_subjects=2, seed=1, record=(),
                        n_episodes=30)
    with pytest.raises(ConfigError) as err:
        compare(model, bare, names={"rats": "rats.nc", "model": "model.nc"})
    msg = str(err.value)
    assert msg.startswith("model.nc: no behavioural VTE") and "\n" not in msg
    assert "[record]" in msg and "episodes = [0, 1, 2, …, 29]" in msg


def test_the_contrasts_are_the_documented_ones():
    assert {k: (c.column, c.first, c.second) for k, c in CONTRASTS.items()} == {
        "discovery": ("trial_type", "pre", "post"), "switch": ("around_switch", "after", "before")}


@pytest.mark.parametrize("module", ["hcvstr.analysis.compare", "hcvstr.analysis.export"])
def test_docstring_examples(module):
    import doctest
    import importlib

    mod = importlib.import_module(module)
    result = doctest.testmod(mod, optionflags=doctest.ELLIPSIS, globs=dict(vars(mod)))
    assert result.attempted > 0 and result.failed == 0


def test_the_docs_list_every_parameter(root):
    from hcvstr.analysis.compare import CompareParams
    from hcvstr.analysis.export import ExportParams

    text = (root / "docs" / "real-data.md").read_text(encoding="utf-8")
    for cls in (CompareParams, ExportParams):
        for f in dataclasses.fields(cls):
            assert f"| `{f.name}` |" in text, f"{cls.__name__}.{f.name} not in the docs table"
