"""Your own maze with a lesion group, to a figure.

A protocol written in Python (the same TOML a protocol file holds, ``docs/protocols.md``), run in
memory with :func:`hcvstr.cohort.run_protocol`, and its learning curves saved as a figure.

Run: ``python examples/own_maze_lesion.py [OUT_DIR]`` (a few seconds once compiled).
"""

import sys
from pathlib import Path

from hcvstr.analysis import figures
from hcvstr.analysis.measures import trial_table

from hcvstr.cohort import run_protocol
from hcvstr.protocol import parse_protocol

PROTOCOL = '''
[protocol]
name = "my-plus-maze"
description = "A small plus maze: sham vs hippocampal lesion, goal E"

[maze]
layout = """
#########
####N####
####.####
#W..C..E#
####.####
####S####
#########
"""
max_steps = 60

[agent]
algorithm = "vte-dyna-q"

[[phases]]
name = "learn-E"
episodes = 40
goal = "E"

[[groups]]
name = "sham"

[[groups]]
name = "lesion"
lesion = { hippocampus = 1.0 }

[cohort]
subjects = 3
seed = 1
'''

out = Path(sys.argv[1] if len(sys.argv) > 1 else "examples-output")
out.mkdir(parents=True, exist_ok=True)
protocol = parse_protocol(PROTOCOL, source="my_plus_maze.toml")
ds = run_protocol(protocol)                      # an xarray Dataset (docs/datasets.md)
print(ds["lesion"].to_series().groupby(ds["group"].values).first().to_dict())
trials = trial_table(ds)                         # one row per trial
fig, ax = figures.learning_curves(trials, measure="path_length", window=5)
figures.save_figure(fig, out, "my_plus_maze_learning")
print(f"figure written to {out / 'my_plus_maze_learning.png'}")
