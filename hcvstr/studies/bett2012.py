"""Bett et al. (2012): serial spatial reversal and visual discrimination with hippocampal lesions.

Beyond the report's figures, the visual discrimination draws VTE and accuracy with two vs
three choices (:func:`vte_by_choices`).
"""

from __future__ import annotations

# basic
from collections.abc import Mapping
from pathlib import Path
from typing import Any

# framework
import pandas as pd

# hcvstr
from hcvstr.analysis import figures
from hcvstr.analysis.findings import select

from . import Paper

__all__ = ["PAPER", "vte_by_choices"]


def vte_by_choices(trials: pd.DataFrame, out: Path, findings: Mapping[str, Any]) -> str:
    """VTE and accuracy in the finding's selections: last 20 two-choice vs first 20 three-."""
    from matplotlib.figure import Figure

    f = findings["bett2012-vd-third-choice-vte-sham"]
    parts = []
    for label, where in f.levels[::-1]:
        parts.append(select(trials, where, needs=f.needs).assign(choice_set=label))
    d = pd.concat(parts, ignore_index=True)
    order = [lab for lab, _ in f.levels[::-1]]
    with figures.print_style():
        fig = Figure(figsize=figures.DOUBLE, layout="constrained")
        axes = fig.subplots(1, 2)
    figures.vte_by_group(d, measure="vte", trial_type="choice_set", order=order, ax=axes[0])
    figures.vte_by_group(d, measure="correct", trial_type="choice_set", order=order, ax=axes[1])
    # one legend for both panels, over them (an axes legend anchored above the left panel
    # widened its layout box and pushed the right panel away)
    handles, labels = axes[0].get_legend_handles_labels()
    for a in axes:
        a.get_legend().remove()
    with figures.print_style():
        fig.legend(handles, labels, loc="outside upper center", ncols=2, frameon=False,
                   fontsize=figures.PRINT_STYLE["legend.fontsize"])
    figures.save_figure(fig, out / "figures", "vte_by_choices")
    return "figures/vte_by_choices.png"


#: The paper.
PAPER = Paper(
    "bett2012", "Bett et al. (2012), Front. Behav. Neurosci. 6:70",
    ("bett2012_spatial_reversal", "bett2012_visual_discrimination"),
    key_figures={
        "bett2012_spatial_reversal": (("vte_by_group", "VTE before vs after discovery"),
                                      ("accuracy_curves", "Choice accuracy")),
        "bett2012_visual_discrimination": (("vte_by_choices", "VTE and accuracy, two vs three "
                                                              "choices"),
                                           ("accuracy_curves", "Choice accuracy")),
    },
    extra_figures={"bett2012_visual_discrimination": (("VTE by choices", vte_by_choices),)},
)
