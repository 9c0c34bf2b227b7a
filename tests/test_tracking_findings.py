"""Must hold: tracked rats with a planted effect reproduce Bett et al.'s two VTE contrasts.

A synthetic lab cohort (hcvstr.analysis.synthetic_lab: 10 sham and 10 lesioned rats, 150
trials of a serial spatial reversal at 30 Hz, head scans planted: sham 65 % of the trials before
discovery vs 12 % after, lesion 50 % vs 50 %) goes through ``hcvstr import`` and
``hcvstr analyze`` unchanged; the findings read "vte", on tracked rats the behavioural call
zIdPhi > 0.25. Seeded (seed 1; over seeds 0-5 the lesion TOST p was 0.0005-0.033, the sham p
below 1e-7).
"""

import pandas as pd
import pytest
from hcvstr.analysis.synthetic_lab import make_lab_sessions

from hcvstr.cli import main

SHAM = "bett2012-sr-sham-vte-pre-gt-post"
LESION = "bett2012-sr-lesion-vte-pre-eq-post"


@pytest.mark.slow
def test_import_and_analyze_reproduce_the_two_bett_vte_contrasts(tmp_path, capsys):
    session, _ = make_lab_sessions(tmp_path / "lab", seed=1)
    rats = tmp_path / "rats.nc"
    assert main(["import", str(session), "-o", str(rats)]) == 0
    assert main(["analyze", str(rats), "-o", str(tmp_path / "report"), "--quiet",
                 "--jobs", "1"]) == 0
    card = pd.read_csv(tmp_path / "report" / "scorecard.csv").set_index("id")
    assert card.loc[SHAM, "reproduced"] == "yes" and card.loc[SHAM, "estimate"] > 0.3
    assert card.loc[LESION, "reproduced"] == "yes"
    report = (tmp_path / "report" / "report.md").read_text(encoding="utf-8")
    assert "On tracked rats `vte` is the behavioural VTE call, zIdPhi > 0.25" in report
