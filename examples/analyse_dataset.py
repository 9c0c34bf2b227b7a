"""Analysing a dataset, notebook style: each ``# %%`` cell runs on its own in Jupyter or VS Code.

Works on any dataset ``hcvstr run`` wrote (pass its path); without one it makes a small run of
the shipped T-maze reversal first. ``hcvstr analyze`` does all of this and more in one command.

Run: ``python examples/analyse_dataset.py [RESULT.nc] [OUT_DIR]``.
"""

# %% open the dataset (or make a small one)
import sys
from pathlib import Path

from hcvstr.analysis import figures, stats
from hcvstr.analysis.anomalies import find_anomalies
from hcvstr.analysis.data import open_result
from hcvstr.analysis.measures import trial_table

if len(sys.argv) > 1 and sys.argv[1].endswith(".nc"):
    ds = open_result(sys.argv[1])
else:
    from hcvstr.cohort import run_protocol
    from hcvstr.protocol import load_protocol

    ds = run_protocol(load_protocol("tmaze_reversal").shortened(subjects=3, episodes_scale=0.2))
out = Path(sys.argv[-1] if len(sys.argv) > 1 and not sys.argv[-1].endswith(".nc")
           else "examples-output")
out.mkdir(parents=True, exist_ok=True)
print(ds.attrs["title"], "|", ds.sizes["subject"], "rats,", ds.sizes["episode"], "trials")

# %% warnings first: rats that never reach the goal, chance accuracy, split groups
for a in find_anomalies(ds):
    print("warning:", a.message)

# %% one row per trial: the tidy table every statistic and figure reads
trials = trial_table(ds)
print(trials.groupby("phase", sort=False)[["path_length", "vte", "correct"]].mean())

# %% a statistic: VTE before vs after the reversal, a mixed model with a random rat intercept
trials["after"] = (trials["phase"] == trials["phase"].iloc[-1]).map({True: "B", False: "A"})
table = stats.mixed_model(trials, "vte ~ C(after, Treatment('A'))")
for row in table.itertuples():
    print(f"{row.term}: {stats.format_estimate(row)}")      # the caveat, if any, is printed too

# %% a figure: sweep depth and certainty per trial, 95 % bootstrap bands
fig, _ = figures.sweep_certainty(trials, window=3)
figures.save_figure(fig, out, "sweep_certainty")
print(f"figure written to {out / 'sweep_certainty.png'}")
