"""Hand-made and synthetic data for the analysis tests (shared by tests/test_analysis_*.py).

Datasets follow docs/datasets.md exactly (built by :func:`hcvstr.analysis.synthetic.build_dataset`);
trial tables for the statistics tests are plain DataFrames with planted effects.
"""

from __future__ import annotations

import numpy as np
import pandas as pd
from hcvstr.analysis.synthetic import build_dataset, make_dataset  # noqa: F401  (re-exported)

#: The T-maze of issue 3's protocol example: C at (4, 3), S at (4, 5), A at (1, 1), B at (7, 1).
TMAZE = """
#########
#A.....B#
####.####
####C####
####.####
####S####
#########
"""


def protocol_text(name: str = "handmade", layout: str = TMAZE, phases: str = "",
                  record: tuple[int, ...] = ()) -> str:
    """A small protocol TOML with the given layout (stored verbatim in the dataset)."""
    rec = f"\n[record]\nepisodes = [{', '.join(map(str, record))}]\n" if record else ""
    phases = phases or '[[phases]]\nname = "p"\nepisodes = 3\ngoal = "A"\n'
    return (f'[protocol]\nname = "{name}"\n\n[maze]\nlayout = """{layout}"""\n\n{phases}\n'
            f'[[groups]]\nname = "sham"\n{rec}')


#: Up the stem into the zone, turn back twice (at (4, 2) and at (4, 4)), then on to A.
TURN_BACK_TWICE = [(4, 5), (4, 4), (4, 3), (4, 2), (4, 3), (4, 4), (4, 3), (4, 2), (4, 1), (3, 1),
                   (2, 1), (1, 1)]
#: Straight to A: one quarter turn at (4, 1), outside the radius-1 zone around C.
STRAIGHT = [(4, 5), (4, 4), (4, 3), (4, 2), (4, 1), (3, 1), (2, 1), (1, 1)]
#: Turn back four times near C (two excursions): IdPhi 4π with the radius-1 zone.
TURN_BACK_FOUR = [(4, 5), (4, 4), (4, 3), (4, 2), (4, 3), (4, 4), (4, 3), (4, 2), (4, 3), (4, 4),
                  (4, 3), (4, 2), (4, 1), (3, 1), (2, 1), (1, 1)]


def turn_back_dataset():
    """One rat, three recorded trials with IdPhi 2π, 0 and 4π in the radius-1 zone."""
    paths = {(0, 0): TURN_BACK_TWICE, (0, 1): STRAIGHT, (0, 2): TURN_BACK_FOUR}
    return build_dataset(protocol=protocol_text(record=(0, 1, 2)), groups=["sham"],
                         phases=["p", "p", "p"], goal=np.array([["A", "A", "A"]]),
                         paths=paths, record=[0, 1, 2])


def block_dataset():
    """One rat: goal A for 6 trials (first correct on trial 3), then goal B for 4 (trial 2)."""
    correct = np.array([[False, False, True, True, False, True, False, True, True, True]])
    goal = np.array([["A"] * 6 + ["B"] * 4], dtype=object)
    phases = '[[phases]]\nname = "reversal"\nepisodes = 10\ngoals = ["A", "B"]\n'
    return build_dataset(protocol=protocol_text(phases=phases), groups=["sham"],
                         phases=["reversal"] * 10, goal=goal, trials={"correct": correct})


def event_dataset():
    """One rat, two trials: trial 0 has decisions (VTE, not, VTE), trial 1 has none."""
    events = {"subject": np.array([0, 0, 0]), "episode": np.array([0, 0, 0]),
              "vte": np.array([True, False, True]), "depth": np.array([3, 1, 5]),
              "certainty_first": np.array([0.1, 0.5, 0.05]),
              "certainty": np.array([0.3, 0.5, 0.25])}
    return build_dataset(protocol=protocol_text(), groups=["sham"], phases=["p", "p"],
                         goal=np.array([["A", "A"]]), events=events)


# ----------------------------------------------------------------------------------------------
# Trial tables with planted effects, for the statistics
# ----------------------------------------------------------------------------------------------

def planted_trials(seed: int, *, n_rats: int = 8, n_trials: int = 30, group: float = 0.0,
                   within: float = 0.0, interaction: float = 0.0, subject_sd: float = 0.5,
                   noise: float = 1.0) -> pd.DataFrame:
    """Two groups (sham, lesion) × trial type (pre, post), Gaussian ``vte``.

    ``vte = rat offset + group·[sham] + within·[pre] + interaction·[sham]·[pre] + noise``.
    """
    rng = np.random.default_rng(seed)
    rows = []
    for s in range(2 * n_rats):
        g = "sham" if s < n_rats else "lesion"
        u = rng.normal(0, subject_sd)
        for k in range(n_trials):
            pre = k < n_trials // 2
            mu = u + group * (g == "sham") + within * pre + interaction * (g == "sham") * pre
            rows.append((s, g, "pre" if pre else "post", mu + rng.normal(0, noise)))
    return pd.DataFrame(rows, columns=["subject", "group", "trial_type", "vte"])


def planted_binary(seed: int, *, n_rats: int = 8, n_trials: int = 40, log_odds: float = 0.0,
                   subject_sd: float = 0.3) -> pd.DataFrame:
    """Two groups; ``correct`` Bernoulli with logit = 0.5 + log_odds·[sham] + rat offset."""
    rng = np.random.default_rng(seed)
    rows = []
    for s in range(2 * n_rats):
        g = "sham" if s < n_rats else "lesion"
        eta = 0.5 + log_odds * (g == "sham") + rng.normal(0, subject_sd)
        p = 1 / (1 + np.exp(-eta))
        rows += [(s, g, bool(rng.random() < p)) for _ in range(n_trials)]
    return pd.DataFrame(rows, columns=["subject", "group", "correct"])
