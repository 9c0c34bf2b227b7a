"""A lab cohort beside the model, end to end: run the model, compare, export it as NWB.

The "lab cohort" is synthetic (``hcvstr.analysis.synthetic``: a sham and a lesion group on the
plus maze of Bett et al. 2012, with the published pattern planted — sham rats turn their heads
more at the choice point before they have found the reward's new place); with real rats it is
the dataset ``hcvstr import`` writes from your tracking. The model runs the shipped protocol,
shortened, with **every trial's path recorded** (behavioural VTE needs the paths). Then
``compare`` says, contrast by contrast, whether the model matches the rats, and the model's
subjects are written as NWB files a lab's own zIdPhi code can read (when pynwb is installed).

Run: ``python examples/compare_rats.py [OUT_DIR]`` (default ``examples-output/``; about a minute
once the model is compiled). The same from the shell::

    hcvstr run my_bett_all_trials.toml -o model.nc
    hcvstr compare rats.nc model.nc -o compare/
    hcvstr export model.nc --nwb nwb/
"""

# %% the model: the shipped protocol, 120 trials, 6 rats a group, every trial recorded
import re
import sys
from pathlib import Path

from hcvstr.analysis.compare import CompareParams, compare
from hcvstr.analysis.synthetic import make_dataset

from hcvstr.cohort import run_protocol
from hcvstr.protocol import parse_protocol, resolve_protocol

out = Path(sys.argv[1] if len(sys.argv) > 1 else "examples-output")
out.mkdir(parents=True, exist_ok=True)
n_trials, n_rats = 120, 6
text = resolve_protocol("bett2012_spatial_reversal").read_text(encoding="utf-8")
text = re.sub(r"(?m)^episodes = 300\b", f"episodes = {n_trials}", text)
text = re.sub(r"(?ms)^\[record\]\nepisodes = \[[^\]]*\]",
              f"[record]\nepisodes = {list(range(n_trials))}", text)
protocol = parse_protocol(text, source="bett2012_spatial_reversal (every trial recorded)")
model = run_protocol(protocol.shortened(subjects=n_rats))
print(f"model: {model.sizes['subject']} rats × {model.sizes['episode']} trials, "
      f"{model.sizes['recorded']} recorded")

# %% the lab cohort (synthetic here; yours: xr.open_dataset("rats.nc") from `hcvstr import`)
rats = make_dataset("bett2012_spatial_reversal", n_subjects=n_rats, seed=7,
                    record=list(range(n_trials)), n_episodes=n_trials)

# %% the comparison: the same zIdPhi definition on both sides, every choice a parameter
result = compare(rats, model, params=CompareParams(margin=0.3, seed=1),
                 names={"rats": "synthetic lab cohort", "model": "hcvstr model"})
for line in result.summary():
    print(line)
report = result.write(out / "compare")
print(f"report written to {report}")

# %% the model as NWB, one file per rat, for a lab's own VTE code (needs pynwb)
try:
    from hcvstr.analysis.export import export_nwb

    files = export_nwb(model, out / "nwb", force=True)
    print(f"wrote {len(files)} NWB files to {out / 'nwb'}")
except Exception as err:  # noqa: BLE001 — pynwb is an optional extra
    print(f"NWB export skipped: {err}")
