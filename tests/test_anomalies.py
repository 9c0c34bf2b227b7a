"""find_anomalies flags, in words, what a reader must know before trusting a run's numbers."""

import numpy as np
import pytest
from _analysis_data import protocol_text
from hcvstr.analysis.anomalies import find_anomalies
from hcvstr.analysis.report import write_report
from hcvstr.analysis.synthetic import build_dataset

from hcvstr.cli import main


def planted(reached: np.ndarray, correct: np.ndarray, *, groups=None, places=("A", "B")):
    """A dataset with the given per-trial outcomes: two phases of equal length."""
    n_sub, n_ep = reached.shape
    groups = list(groups or ["sham"] * n_sub)
    goal = np.full((n_sub, n_ep), places[0])
    others = [p for p in places if p != places[0]]
    choice = np.where(correct, places[0], np.array(others[0]))
    trials = {"reached_goal": reached, "correct": correct, "choice": choice}
    phases = ["one"] * (n_ep // 2) + ["two"] * (n_ep - n_ep // 2)
    return build_dataset(protocol=protocol_text(), groups=groups, phases=phases, goal=goal,
                         trials=trials)


def kinds(ds):
    return [(a.kind, a.group, a.phase) for a in find_anomalies(ds)]


def test_a_healthy_run_has_no_warning():
    ok = np.ones((6, 20), dtype=bool)
    ok[:, :3] = False                                  # early errors, learned late
    assert kinds(planted(ok, ok)) == []


def test_rats_that_never_reach_the_goal_late_and_a_split_are_flagged():
    r = np.ones((10, 40), dtype=bool)
    r[:4, 30:] = False                                 # 4 of 10 fail the whole late phase two
    found = find_anomalies(planted(r, r))
    never = [a for a in found if a.kind == "never_reached"]
    assert len(never) == 1 and never[0].phase == "two" and never[0].subjects == (0, 1, 2, 3)
    assert "4 of 10 rats of sham never reached the goal" in never[0].message
    split = [a for a in found if a.kind == "split"]
    assert len(split) == 1 and "6 learners and 4 non-learners" in split[0].message


def test_accuracy_at_chance_and_a_baseline_that_never_learned():
    n_ep = 40
    reached = np.ones((8, n_ep), dtype=bool)
    correct = np.ones((8, n_ep), dtype=bool)
    correct[4:, ::2] = False                           # lesion: 50 % correct with two arms
    ds = planted(reached, correct, groups=["sham"] * 4 + ["lesion"] * 4)
    k = kinds(ds)
    assert ("at_chance", "lesion", "one") in k and ("at_chance", "lesion", "two") in k
    assert ("never_learned", "lesion", "") in k
    assert not any(g == "sham" for _, g, _ in k)
    msg = next(a.message for a in find_anomalies(ds) if a.kind == "never_learned")
    assert "won by default" in msg
    chance = next(a.message for a in find_anomalies(ds) if a.kind == "at_chance")
    assert "50%" in chance and "2 choices" in chance


def test_no_split_when_few_rats_differ():
    r = np.ones((10, 40), dtype=bool)
    r[:1, 30:] = False                                 # one rat only: never-reached, no split
    assert [k for k, _, _ in kinds(planted(r, r))] == ["never_reached"]


@pytest.fixture()
def flagged(tmp_path):
    r = np.ones((10, 40), dtype=bool)
    r[:4, 30:] = False
    path = tmp_path / "flagged.nc"
    planted(r, r).to_netcdf(path)
    return path


def test_report_md_has_a_warnings_section_near_the_top(flagged, tmp_path):
    md = write_report(flagged, tmp_path / "rep", progress=lambda *_: None).path.read_text()
    assert "## Warnings" in md
    assert md.index("## Warnings") < md.index("## Published findings")
    assert "4 of 10 rats of sham never reached the goal" in md


def test_info_prints_the_warnings(flagged, capsys):
    assert main(["info", str(flagged)]) == 0
    out = capsys.readouterr().out
    assert "warnings:" in out and "4 of 10 rats of sham never reached the goal" in out
