"""VTE measures and trial labels on hand-made datasets with known answers."""

import math

import numpy as np
import pandas as pd
import pytest
from _analysis_data import (
    STRAIGHT,
    TMAZE,
    TURN_BACK_TWICE,
    block_dataset,
    event_dataset,
    make_dataset,
    turn_back_dataset,
)
from hcvstr.analysis import measures as M
from hcvstr.analysis.data import MissingData, world_of

from hcvstr import GridWorld

PI = math.pi


def _xy(cells):
    c = np.asarray(cells, float)
    return c[:, 0], c[:, 1]


# ---- IdPhi -------------------------------------------------------------------------------------

def test_heading_changes_by_hand():
    # N, N, then E (a right turn of π/2 at (0, 1)), then NE (π/4 at (1, 1)).
    at, d = M.heading_changes(np.array([0., 0, 0, 1, 2]), np.array([3., 2, 1, 1, 0]))
    assert at.tolist() == [1, 2, 3]
    assert np.allclose(d, [0, PI / 2, PI / 4])


def test_collisions_carry_the_heading():
    # N, stay (collision), S: one reversal of π at the cell where the rat stood still.
    at, d = M.heading_changes(np.array([0., 0, 0, 0]), np.array([2., 1, 1, 2]))
    assert at.tolist() == [2] and np.allclose(d, [PI])


@pytest.mark.parametrize("radius, expected", [(0, 0.0), (1, 2 * PI), (2, 2.5 * PI)])
def test_idphi_of_a_trajectory_that_turns_back_twice(radius, expected):
    # Reversals at (4, 2) and (4, 4), both next to C = (4, 3); the quarter turn toward A at
    # (4, 1) is two cells from C.
    zone = M.choice_zone(GridWorld(TMAZE), radius)
    assert M.idphi(*_xy(TURN_BACK_TWICE), zone) == pytest.approx(expected)


def test_idphi_is_nan_without_a_choice_point_pass():
    zone = np.zeros((7, 9), bool)
    zone[1, 7] = True  # only B: the path to A never enters it
    assert math.isnan(M.idphi(*_xy(STRAIGHT), zone))


def test_choice_zone_marked_and_auto():
    w = GridWorld(TMAZE)
    z0 = M.choice_zone(w, 0)
    assert np.argwhere(z0).tolist() == [[3, 4]]  # (row, col) of C
    assert M.choice_zone(w, 1).sum() == 3  # C and the stem cells above and below it
    auto = GridWorld(TMAZE.replace("C", "."))  # no C: cells with more than two neighbours
    assert np.argwhere(M.choice_zone(auto, 0)).tolist() == [[1, 4]]  # the junction


def test_trajectory_recovers_the_final_cell():
    ds = turn_back_dataset()
    x, y = M.trajectory(ds, 0, 0, world_of(ds))
    assert list(zip(x.astype(int), y.astype(int), strict=True)) == TURN_BACK_TWICE
    x, _ = M.trajectory(ds, 0, 0)  # without the world: the cells before each step only
    assert len(x) == len(TURN_BACK_TWICE) - 1


def test_zidphi_within_subject_and_threshold():
    # The grid paths sampled at 30 Hz (hcvstr.analysis.vte.grid_samples): each reversal in the
    # pass scores 0.75π (the samples under the speed gate, where the windowed velocity passes
    # through zero, add nothing), so two and four reversals score 1.5π and 3π, the straight run
    # 0 (its quarter turn toward A comes after the pass). zIdPhi is then 0, -1, 1 as for any
    # IdPhi in the ratio 1 : 0 : 2; only the last > 0.25.
    b = M.behavioural_vte(turn_back_dataset())
    assert np.allclose(b["idphi"], [1.5 * PI, 0, 3 * PI], rtol=0.01)
    assert np.allclose(b["zidphi"], [0, -1, 1], atol=2e-3)
    assert b["vte_behav"].tolist() == [False, False, True]
    # A threshold below -1 makes every trial a VTE trial.
    assert M.behavioural_vte(turn_back_dataset(), threshold=-2)["vte_behav"].all()


def test_zscore_within_groups_and_constant_groups():
    v = pd.Series([1.0, 2.0, 3.0, 5.0, 5.0, np.nan])
    by = pd.Series(["a", "a", "a", "b", "b", "b"])
    z = M.zscore_within(v, by)
    assert np.allclose(z[:3], [-1, 0, 1]) and z[3] == 0 and z[4] == 0 and np.isnan(z[5])


def test_zidphi_within_session_uses_phases():
    ds = make_dataset("tmaze_reversal", n_subjects=2, seed=0)
    b = M.behavioural_vte(ds, within="session")
    phase = ds["phase"].values[b["episode"]]
    means = b.groupby([b["subject"], phase])["zidphi"].mean()
    assert np.allclose(means, 0)


def test_behavioural_vte_without_trajectories_says_what_to_add():
    ds = make_dataset("tmaze_reversal", n_subjects=1, record=())
    with pytest.raises(MissingData, match=r"\[record\]"):
        M.behavioural_vte(ds)


# ---- internal deliberation ---------------------------------------------------------------------

def test_deliberation_counts_depth_and_certainty():
    d = M.deliberation(event_dataset()).set_index("episode")
    assert d.loc[0, "n_decisions"] == 3 and d.loc[0, "n_deliberations"] == 2
    assert d.loc[0, "deliberation_depth"] == pytest.approx(4.0)
    assert d.loc[0, "deliberation_certainty_first"] == pytest.approx(0.075)
    assert d.loc[0, "deliberation_certainty"] == pytest.approx(0.275)
    assert d.loc[1, "n_decisions"] == 0 and math.isnan(d.loc[1, "deliberation_depth"])


# ---- trial labels ------------------------------------------------------------------------------

def test_block_found_on_trial_3_splits_2_and_rest():
    t = M.trial_table(block_dataset())
    assert t["block"].tolist() == [0] * 6 + [1] * 4
    assert t["trial_type"].tolist() == ["pre", "pre", "post", "post", "post", "post",
                                        "pre", "post", "post", "post"]
    assert t.index[t["discovery"]].tolist() == [2, 7]
    assert t["block_position"].tolist() == ["first"] * 6 + ["last"] * 4
    assert t["trial_in_block"].tolist() == [0, 1, 2, 3, 4, 5, 0, 1, 2, 3]


def test_a_block_without_a_correct_trial_is_all_pre():
    t = M.trial_table(block_dataset())
    t["correct"] = False
    assert (M.label_blocks(t)["trial_type"] == "pre").all()


def test_switch_windows_split_short_blocks():
    t = pd.DataFrame({"subject": 0, "episode": range(15), "phase": "p",
                      "goal": ["A"] * 5 + ["B"] * 5 + ["A"] * 5, "correct": True})
    s = M.label_switches(M.label_blocks(t), window=3)
    assert s["around_switch"].tolist() == (["", "", "before", "before", "before"]
                                           + ["after"] * 3 + ["before"] * 2
                                           + ["after"] * 3 + ["", ""])
    assert s["switch"].tolist() == [-1, -1, 1, 1, 1, 1, 1, 1, 2, 2, 2, 2, 2, -1, -1]


def test_cued_phases_are_one_block_and_know_their_choices():
    ds = make_dataset("bett2012_visual_discrimination", n_subjects=2, seed=0)
    info = M.phase_info(ds)
    assert info == {"two-choice": {"cued": True, "n_choices": 2.0},
                    "three-choice": {"cued": True, "n_choices": 3.0}}
    t = M.trial_table(ds)
    assert t.groupby("subject")["block"].max().tolist() == [1] * 4
    assert set(t.loc[t["phase"] == "three-choice", "n_choices"]) == {3.0}


def test_trial_table_has_one_row_per_trial_and_every_measure():
    ds = make_dataset("bett2012_spatial_reversal", n_subjects=3, seed=4)
    t = M.trial_table(ds)
    assert len(t) == ds.sizes["subject"] * ds.sizes["episode"]
    for col in ("group", "algorithm", "phase", "goal", "correct", "vte", "n_deliberations",
                "deliberation_depth", "trial_type", "block_position", "around_switch",
                "idphi", "zidphi", "vte_behav", "n_choices"):
        assert col in t, col
    assert (t["vte"] == t["n_deliberations"]).all()
    recorded = t["episode"].isin(ds["recorded"].values)
    assert t.loc[recorded, "idphi"].notna().all() and t.loc[~recorded, "idphi"].isna().all()


def test_trial_table_is_the_same_after_a_netcdf_round_trip(tmp_path):
    import xarray as xr

    ds = make_dataset("tmaze_reversal", n_subjects=2, seed=5)
    ds.to_netcdf(tmp_path / "r.nc", engine="netcdf4")
    with xr.open_dataset(tmp_path / "r.nc", engine="netcdf4") as back:
        pd.testing.assert_frame_equal(M.trial_table(ds), M.trial_table(back.load()),
                                      check_dtype=False)


@pytest.mark.parametrize("module", ["hcvstr.analysis.measures", "hcvstr.analysis.synthetic"])
def test_docstring_examples(module):
    import doctest
    import importlib

    result = doctest.testmod(importlib.import_module(module), optionflags=doctest.ELLIPSIS)
    assert result.attempted > 0 and result.failed == 0
