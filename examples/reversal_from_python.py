"""A reversal from Python: one rat learns goal A, then the reward moves to B.

The :class:`hcvstr.Rat` API directly (no protocol file): ``Rat.run`` takes each episode's goal
and exploration rate; sweep depth (deliberation) falls while the rat learns A and rises again
after the reversal. :func:`hcvstr.dataset.history_dataset` turns the history into an xarray
Dataset with the variable names of a run's dataset.

Run: ``python examples/reversal_from_python.py`` (a few seconds once compiled).
"""

import numpy as np

from hcvstr import GridWorld, Rat
from hcvstr.dataset import history_dataset
from hcvstr.dorsal_striatum import epsilon_at

world = GridWorld("""
###########
#A...C...B#
#####.#####
#####.#####
#####S#####
###########
""", rewards={"max_steps": 100})
rat = Rat(world, "vte-dyna-q", rng=np.random.default_rng(3))
n = 40                                            # trials per goal
goals = ["A"] * n + ["B"] * n
p = rat.params
epsilons = [epsilon_at(k, 2 * n, p.epsilon_start, p.epsilon_final) for k in range(2 * n)]
ds = history_dataset(rat.run(goals, epsilons=epsilons))

depth = ds["sweep_depth_mean"].values
for name, sl in (("first A trials", slice(0, 5)), ("last A trials", slice(n - 5, n)),
                 ("first B trials", slice(n, n + 5)), ("last B trials", slice(2 * n - 5, None))):
    print(f"{name:15s} sweep depth {np.nanmean(depth[sl]):.2f}  "
          f"correct {np.mean(ds['choice'].values[sl] == np.array(goals[sl])):.0%}")
