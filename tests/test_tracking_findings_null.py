"""Must hold: without the planted effect, the tracked cohort does not reproduce the contrasts.

The cohort of tests/test_tracking_findings.py (same seed, same rats' streams) with the sham
rats' effect removed (NO_EFFECT: sham scans 50 % before and after discovery) does not reproduce
"sham pre > post"; with the effect planted in the lesioned rats too (EFFECT_IN_BOTH) it does not
reproduce "lesion pre = post". Scored in-process (hcvstr.analysis.scorecard of the import).
"""

import pytest
from hcvstr.analysis.findings import load_findings, scorecard
from hcvstr.analysis.synthetic_lab import EFFECT_IN_BOTH, NO_EFFECT, make_lab_sessions
from hcvstr.analysis.tracking import import_sessions

SHAM = "bett2012-sr-sham-vte-pre-gt-post"
LESION = "bett2012-sr-lesion-vte-pre-eq-post"


def _card(tmp_path, effects):
    session, _ = make_lab_sessions(tmp_path, seed=1, effects=effects)
    two = [f for f in load_findings() if f.id in (SHAM, LESION)]
    return scorecard(import_sessions(session), findings=two).set_index("id")


@pytest.mark.slow
def test_without_the_sham_effect_sham_pre_gt_post_is_not_reproduced(tmp_path):
    card = _card(tmp_path, NO_EFFECT)
    assert card.loc[SHAM, "reproduced"] == "no"
    assert abs(card.loc[SHAM, "estimate"]) < 0.1


@pytest.mark.slow
def test_with_the_effect_in_lesioned_rats_lesion_pre_eq_post_is_not_reproduced(tmp_path):
    card = _card(tmp_path, EFFECT_IN_BOTH)
    assert card.loc[LESION, "reproduced"] == "no"
    assert card.loc[LESION, "estimate"] > 0.3
