"""Every script in examples/ runs (tiny mazes, few trials) and writes what it says."""

import os
import subprocess
import sys

import numpy as np
import pytest
from _shared import ROOT

EXAMPLES = sorted((ROOT / "examples").glob("*.py"))
OUTPUTS = {"own_maze_lesion.py": "my_plus_maze_learning.png",
           "analyse_dataset.py": "sweep_certainty.png", "gym_agents.py": "last_frame.npy",
           "reversal_from_python.py": None, "compare_rats.py": "compare/report.md"}


def test_every_example_is_listed():
    assert sorted(p.name for p in EXAMPLES) == sorted(OUTPUTS)


@pytest.mark.slow
@pytest.mark.parametrize("script", EXAMPLES, ids=lambda p: p.stem)
def test_example_runs(script, tmp_path):
    r = subprocess.run([sys.executable, str(script), str(tmp_path / "out")], cwd=tmp_path,
                       env={**os.environ, "PYTHONPATH": str(ROOT), "MPLBACKEND": "Agg"},
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr[-3000:]
    assert "Traceback" not in r.stderr
    made = OUTPUTS[script.name]
    if made:
        assert (tmp_path / "out" / made).stat().st_size > 100
    if script.name == "gym_agents.py":
        frame = np.load(tmp_path / "out" / "last_frame.npy")
        assert frame.dtype == np.uint8 and frame.ndim == 3 and frame.shape[2] == 3
        assert "reached the goal: True" in r.stdout
    if script.name == "reversal_from_python.py":
        depth = {ln[:15].strip(): float(ln.split("sweep depth")[1].split()[0])
                 for ln in r.stdout.splitlines() if "sweep depth" in ln}
        assert depth["first B trials"] > depth["last A trials"]   # VTE returns after reversal
