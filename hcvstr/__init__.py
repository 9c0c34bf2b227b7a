"""hcvstr: brain-inspired models of rat navigation and deliberation.

The model of Huang, Zhang & Ruan (2024), *Biomimetics* 9:315 — Dyna-Q whose action selection runs
hippocampal forward sweeps (vicarious trial and error) whose depth is set by a ventral-striatal
decision-certainty signal, with a decaying ε-greedy fallback — and the baselines it is compared
with, built from one module per brain area:

- :mod:`hcvstr.worlds` — grid mazes, the eight moves, rewards, moving obstacles;
- :mod:`hcvstr.hippocampus` — place cells, the count transition model, replay store, theta sweeps;
- :mod:`hcvstr.ventral_striatum` — softmax decision certainty and the sweep's stop rule;
- :mod:`hcvstr.dorsal_striatum` — habit Q values, TD rules, ε-greedy action choice;
- :mod:`hcvstr.rat` — the areas wired into one agent (six presets, lesions), compiled loop.
"""

from .params import AgentParams, ConfigError, RewardParams
from .rat import PRESETS, Episode, History, Lesion, Rat
from .worlds import ACTIONS, GridWorld, Mover, parse_layout

__version__ = "0.1.0"

__all__ = [
    "ACTIONS",
    "AgentParams",
    "ConfigError",
    "Episode",
    "GridWorld",
    "History",
    "Lesion",
    "Mover",
    "PRESETS",
    "Rat",
    "RewardParams",
    "parse_layout",
    "__version__",
]
