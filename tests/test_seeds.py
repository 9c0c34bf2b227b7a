"""The verdict-per-seed study: criteria by hand, the table, a short run end to end, bad input."""

import json

import numpy as np
import pandas as pd
import pytest
from _shared import ROOT, run_main

from hcvstr import ConfigError
from hcvstr.studies.seeds import (
    ACCURACY_ID,
    COLUMNS,
    CRITERION_ID,
    DEFAULT_PROTOCOLS,
    DEFAULT_SEEDS,
    main,
    plan,
    render_markdown,
    reversal_criterion,
    run_seeds,
    sham_accuracy,
)


def _trials(reached_by_rat):
    """A trial table of vte-dyna-q rats; ``reached_by_rat[s]`` is rat s's reached_goal list."""
    rows = [dict(algorithm="vte-dyna-q", subject=s, episode=e, reached_goal=bool(r))
            for s, reached in enumerate(reached_by_rat) for e, r in enumerate(reached)]
    return pd.DataFrame(rows)


def test_reversal_criterion_counts_rats_that_reach_the_goal_in_each_last_trial():
    good = [0] * 5 + [1] * 10             # 15 trials, the last 10 reach the goal
    late_miss = [1] * 14 + [0]             # misses the last trial
    early_miss = [0] + [1] * 14            # the miss is before the last 10: still relearned
    nine = reversal_criterion(_trials([good] * 8 + [early_miss, late_miss]))
    assert (nine["estimate"], nine["ci_low"], nine["ci_high"]) == (9.0, 9.0, 10.0)
    assert nine["verdict"] == "reproduced" and nine["note"] == "9 of 10 rats (needs 9)"
    eight = reversal_criterion(_trials([good] * 8 + [late_miss, late_miss]))
    assert eight["estimate"] == 8.0 and eight["verdict"] == "not reproduced"
    short = reversal_criterion(_trials([[1] * 9]))          # fewer trials than the window
    assert short["estimate"] == 0.0 and short["verdict"] == "not reproduced"
    none = reversal_criterion(_trials([good]).assign(algorithm="no-sweep"))
    assert none["verdict"] == "not estimable" and np.isnan(none["estimate"])
    assert nine["id"] == CRITERION_ID


def test_sham_accuracy_is_the_mean_over_rats_of_each_rats_share_correct():
    rows = [dict(group=g, subject=s, correct=c) for g, s, cs in
            (("sham", 0, [1, 1, 0, 1]), ("sham", 1, [1, 0, 0, 0]), ("lesion", 2, [0, 0, 0, 0]))
            for c in cs]
    r = sham_accuracy(pd.DataFrame(rows))          # (0.75 + 0.25) / 2
    assert (r["estimate"], r["ci_low"], r["ci_high"]) == (0.5, 0.25, 0.75)
    assert r["verdict"] == "not reproduced" and r["id"] == ACCURACY_ID
    assert sham_accuracy(pd.DataFrame(rows), threshold=0.5)["verdict"] == "reproduced"


def test_markdown_counts_each_row_and_each_seed():
    rows = [("a", "finding", 7, "reproduced"), ("a", "finding", 11, "not reproduced"),
            ("a", "finding", 12, "reproduced"), ("b", "extra check", 7, "reproduced"),
            ("b", "extra check", 11, "not estimable"), ("b", "extra check", 12, "reproduced")]
    table = pd.DataFrame([dict(id=i, protocol="p", seed=s, source=src, verdict=v, note="")
                          for i, src, s, v in rows])
    md = render_markdown(table)
    assert "| row | seed 7 | seed 11 | seed 12 | held at (seeds 7, 11, 12) |" in md
    assert "| `a` | yes | **no** | yes | 2 of 3 |" in md
    assert "| `b` † | yes | n/e | yes | 2 of 3 |" in md
    assert "| **rows reproduced** | 2 of 2 | 0 of 2 | 2 of 2 | |" in md
    assert "shortened" not in md and "shortened" in render_markdown(table, shortened=True)
    # the protocol's own seed: shown first, not counted
    own = pd.DataFrame([dict(id="a", protocol="p", seed=2024, shipped=True, source="finding",
                             verdict="not reproduced", note="")])
    md = render_markdown(pd.concat([table.assign(shipped=False), own], ignore_index=True))
    assert ("| row | seed 2024 (shipped) | seed 7 | seed 11 | seed 12 | "
            "held at (seeds 7, 11, 12) |") in md
    assert "| `a` | **no** | yes | **no** | yes | 2 of 3 |" in md
    assert "| `b` † | – | yes | n/e | yes | 2 of 3 |" in md


def test_defaults_are_not_the_shipped_seeds():
    from hcvstr.protocol import load_protocol

    shipped = {load_protocol(p).seed for p in DEFAULT_PROTOCOLS}
    assert not shipped & set(DEFAULT_SEEDS)
    items = plan(["tmaze_reversal"], [7, 11], ROOT / "x")
    assert [(stem, s, p.seed, nc.name) for stem, s, p, nc in items] == [
        ("tmaze_reversal", 7, 7, "tmaze_reversal-seed7.nc"),
        ("tmaze_reversal", 11, 11, "tmaze_reversal-seed11.nc")]
    base = load_protocol("tmaze_reversal")
    p = items[0][2]                                              # only the seed changes
    assert (p.subjects, p.n_episodes, p.text, [g.name for g in p.groups]) == (
        base.subjects, base.n_episodes, base.text, [g.name for g in base.groups])


@pytest.mark.parametrize("protocols, seeds, words", [
    (["no_such_protocol"], [7], "no_such_protocol"),
    (["tmaze_reversal"], [-1], "--seeds"),
    (["tmaze_reversal"], ["7"], "--seeds"),
    ([], [7], "at least one"),
])
def test_plan_rejects_bad_input(protocols, seeds, words):
    with pytest.raises(ConfigError, match=words):
        plan(protocols, seeds, ROOT / "x")


@pytest.fixture(scope="module")
def short_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("seeds")
    lines = []
    md = run_seeds(["tmaze_sweep_vs_nosweep", "tmaze_reversal"], [7, 11], out / "tables",
                   datasets=out / "data", jobs=1, subjects=3, episodes_scale=0.2,
                   progress=lines.append)
    return out, md, lines


@pytest.mark.slow
def test_short_run_writes_csv_and_verdict_table(short_run):
    out, md, lines = short_run
    csv = pd.read_csv(out / "tables" / "seeds.csv", keep_default_na=False,
                      na_values=["", "nan"])
    assert list(csv.columns) == list(COLUMNS)
    assert set(csv["verdict"]) <= {"reproduced", "not reproduced", "not estimable"}
    n = csv.groupby(["protocol", "seed"]).size().to_dict()
    # 2 findings; 6 findings + 2 extra checks + the criterion
    assert n == {("tmaze_sweep_vs_nosweep", 7): 2, ("tmaze_sweep_vs_nosweep", 11): 2,
                 ("tmaze_reversal", 7): 9, ("tmaze_reversal", 11): 9}
    crit = csv[csv["id"] == CRITERION_ID]
    assert list(crit["ci_high"]) == [3.0, 3.0]          # 3 rats a seed
    text = md.read_text()
    assert "## `tmaze_reversal`" in text
    assert "| row | seed 7 | seed 11 | held at (seeds 7, 11) |" in text
    assert "shortened" in text
    for (stem, seed), k in n.items():
        assert any(line.startswith("[") and f"{stem} seed {seed}: " in line
                   and f" of {k} rows reproduced" in line for line in lines)
    assert main(["--render-only", "-o", str(out / "tables")]) == 0      # the same from the CSV
    assert md.read_text() == text
    meta = json.loads((out / "tables" / "run.json").read_text())
    assert meta["seeds"] == [7, 11] and meta["shortened"] and len(meta["runs"]) == 4
    assert sorted(p.name for p in (out / "data").glob("*.nc")) == [
        "tmaze_reversal-seed11.nc", "tmaze_reversal-seed7.nc",
        "tmaze_sweep_vs_nosweep-seed11.nc", "tmaze_sweep_vs_nosweep-seed7.nc"]


@pytest.mark.slow
def test_existing_dataset_is_an_error_unless_reused(short_run):
    out, _, _ = short_run
    args = (["tmaze_reversal"], [7], out / "again")
    with pytest.raises(ConfigError, match="exists; pass --force"):
        run_seeds(*args, datasets=out / "data", subjects=3, episodes_scale=0.2)
    lines = []
    run_seeds(*args, datasets=out / "data", subjects=3, episodes_scale=0.2, reuse=True,
              progress=lines.append)
    assert any("reusing" in line for line in lines)
    first = pd.read_csv(out / "tables" / "seeds.csv")
    again = pd.read_csv(out / "again" / "seeds.csv")
    want = first[(first["protocol"] == "tmaze_reversal") & (first["seed"] == 7)]
    pd.testing.assert_frame_equal(again, want.reset_index(drop=True))
    with pytest.raises(ConfigError, match="exists"):          # another size: not reusable
        run_seeds(*args, datasets=out / "data", subjects=2, episodes_scale=0.2, reuse=True)


@pytest.mark.parametrize("argv, words", [
    (["--protocols", "no_such_protocol", "--seeds", "7"], "no_such_protocol"),
    (["--protocols", "tmaze_reversal", "--seeds", "7,eleven"], "--seeds"),
    (["--protocols", "tmaze_reversal", "--jobs", "x"], "--jobs"),
    (["--render-only"], "seeds.csv: no such file"),
])
def test_bad_arguments_are_one_line_and_exit_2(tmp_path, argv, words, capsys):
    r = run_main(main, [*argv, "-o", tmp_path], capsys)
    assert r.returncode == 2, r.stderr
    assert len(r.stderr.strip().splitlines()) == 1 and words in r.stderr
    assert "Traceback" not in r.stderr and not list(tmp_path.iterdir())


def test_committed_table_is_rendered_from_the_committed_csv():
    d = ROOT / "reproduction" / "seeds"
    if not (d / "seeds.csv").is_file():
        pytest.skip("no committed per-seed study")
    table = pd.read_csv(d / "seeds.csv", keep_default_na=False, na_values=["", "nan", "NaN"])
    meta = json.loads((d / "run.json").read_text())
    assert (d / "seeds.md").read_text() == render_markdown(table, shortened=meta["shortened"]), (
        "reproduction/seeds/seeds.md: regenerate with "
        "python -m hcvstr.studies.seeds --render-only -o reproduction/seeds")
    assert not meta["shortened"] and not meta["git_dirty"]
    assert set(meta["seeds"]) == set(DEFAULT_SEEDS)
