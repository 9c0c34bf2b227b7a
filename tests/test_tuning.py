"""The tuning objective: its rules are fixed and can say no; its tasks are not the shipped ones."""

import numpy as np
import pytest

from hcvstr.protocol import load_protocol, shipped_protocols
from hcvstr.studies import tuning
from hcvstr.worlds import shortest_path_length

GOOD = dict(tmaze_sd_sweep=0.0, tmaze_sd_nosweep=1.0, reversal_learned=1.0,
            reversal_depth_rise=1.0, reversal_cert_drop=0.1, maze_path_vte=80.0,
            maze_path_dynaq=90.0, maze_path_sarsa=150.0, maze_depth_fall=0.5,
            maze_cert_rise=0.1, serial_acc_sham=0.7, serial_acc_lesion=0.4,
            serial_vte_pre_sham=3.0, serial_vte_post_sham=1.0)


def test_targets_all_met_on_agreeing_metrics_and_none_on_contradicting():
    assert all(ok for ok, _ in tuning._targets(GOOD).values())
    bad = dict(GOOD, tmaze_sd_sweep=2.0, reversal_learned=0.5, reversal_depth_rise=-1.0,
               reversal_cert_drop=-0.1, maze_path_vte=200.0, maze_depth_fall=-0.5,
               maze_cert_rise=-0.1, serial_acc_sham=0.3, serial_vte_pre_sham=0.5)
    assert not any(ok for ok, _ in tuning._targets(bad).values())


def test_tuning_tasks_are_protocol_files_not_the_shipped_mazes():
    assert sorted(p.stem for p in tuning.TASK_DIR.glob("*.toml")) == sorted(tuning.TASKS)
    shipped = [load_protocol(p) for p in shipped_protocols().values()]
    tasks = {name: tuning.task_protocol(name) for name in tuning.TASKS}
    for name, proto in tasks.items():
        assert proto.layout.text not in {p.layout.text for p in shipped}, name
        assert proto.seed == tuning.TUNING_SEED, name
    lay = tasks["maze"].layout
    assert shortest_path_length(lay.free, lay.start, lay.places["G"]) == 65
    assert tuning.TUNING_SEED not in {p.seed for p in shipped}
    assert "tuning" not in " ".join(shipped_protocols())          # not listed by hcvstr list


def test_candidate_values_go_over_the_task_file():
    p = tuning.task_protocol("serial", {"gamma": 0.95, "r_goal": 2.0, "sweep_value": "lookahead"})
    assert p.agent.gamma == 0.95 and p.rewards.r_goal == 2.0
    assert {g.params.sweep_value for g in p.groups} == {"lookahead"}
    assert tuning.task_protocol("serial").agent.gamma != 0.95


@pytest.mark.parametrize("name, factor, key, expected", [
    ("gamma_horizon", 2.0, "gamma", 0.995), ("gamma_horizon", 0.5, "gamma", 0.98),
    ("max_depth", 0.5, "max_depth", 4), ("sweep_cert_thr", 2.0, "sweep_cert_thr", 0.8),
    ("epsilon_start", 2.0, "epsilon_start", 1.0)])
def test_sensitivity_variations(name, factor, key, expected):
    point = {"gamma": 0.99, "sweep_cert_thr": 0.4}
    assert tuning._vary(point, name, factor)[key] == pytest.approx(expected)


def test_reversal_task_runs_and_reports_its_metrics():
    m = tuning._reversal({"gamma": 0.95}, n=2)
    assert set(m) == {"reversal_learned", "reversal_depth_rise", "reversal_cert_drop"}
    assert all(np.isfinite(v) for v in m.values())
