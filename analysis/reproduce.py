"""Reproduce the papers: run the shipped protocols, analyse them, score and summarise them.

``hcvstr reproduce huang2024 | bett2012 | all`` calls :func:`reproduce`. For each paper it runs
the paper's shipped protocols at full size with each protocol's own ``[cohort].seed`` (the
evaluation seeds), analyses each dataset with :func:`analysis.report.write_report`, and writes::

    <out>/<paper>/<protocol>.nc        the datasets (large; not committed)
    <out>/<paper>/<protocol>/          each run's full report (report.md, figures, tables)
    <out>/<paper>/scorecard.csv        every finding of the paper's protocols, one row each,
                                       with the verdict and each side's mean ± SD over rats
    <out>/<paper>/extra_checks.csv     the paper's claims that are not single-dataset findings
                                       (convergence, steadiness, static vs dynamic maze)
    <out>/<paper>/path_lengths.csv     huang2024: Tables 3 and 4 in the paper's form
    <out>/<paper>/run.json             settings, provenance and wall times
    <out>/<paper>/figures/*.png        the figures the summary and docs/reproduction.md show
                                       (small palette PNGs)
    <out>/<paper>/summary.md           one page: per experiment the paper's claim, our numbers,
                                       the figures and the verdicts

The summary and the tables of ``docs/reproduction.md`` are rendered by
:mod:`analysis.reproduction_tables` from the CSV and JSON files alone, so they can be
regenerated after a new run.

Examples
--------
>>> reproduce(["huang2024"], "reproduction", jobs=2)  # doctest: +SKIP
{'huang2024': PosixPath('reproduction/huang2024/summary.md')}
"""

from __future__ import annotations

# basic
import datetime as _dt
import json
import os
import subprocess
import sys
import time
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

# framework
import numpy as np
import pandas as pd

# hcvstr
from hcvstr import ConfigError, __version__
from hcvstr.cohort import check_output, run_cohort
from hcvstr.protocol import Protocol, load_protocol
from hcvstr.worlds import shortest_path_length

from . import figures, stats
from .data import MissingData, open_result, world_of
from .findings import _parts, load_findings
from .measures import trial_table
from .report import write_report

__all__ = [
    "PAPERS",
    "PAPER_NAMES",
    "QUICK_SUBJECTS",
    "QUICK_SCALE",
    "FINAL_EPISODES",
    "KEY_FIGURES",
    "SCORECARD_EXTRA_COLUMNS",
    "Paper",
    "paper_names",
    "reproduce",
    "finding_sides",
    "path_length_table",
    "extra_checks",
]


@dataclass(frozen=True)
class Paper:
    """A paper to reproduce: its name, citation and shipped protocols (in run order)."""

    name: str
    citation: str
    protocols: tuple[str, ...]


#: The papers ``hcvstr reproduce`` knows, by name.
PAPERS: dict[str, Paper] = {
    "huang2024": Paper("huang2024", "Huang, Zhang & Ruan (2024), Biomimetics 9:315",
                       ("tmaze_sweep_vs_nosweep", "tmaze_reversal", "huang2024_static",
                        "huang2024_dynamic")),
    "bett2012": Paper("bett2012", "Bett et al. (2012), Front. Behav. Neurosci. 6:70",
                      ("bett2012_spatial_reversal", "bett2012_visual_discrimination")),
}
#: The names ``hcvstr reproduce`` accepts (``all``: every paper).
PAPER_NAMES = (*PAPERS, "all")

#: ``--quick``: subjects per group and episode scale of the shortened runs.
QUICK_SUBJECTS = 3
QUICK_SCALE = 0.2

#: "Final" path length in Tables 3 and 4: each rat's mean over its last this many episodes
#: (the last 10 % when a run is shorter than 10 × this).
FINAL_EPISODES = 100

#: The figures shown per protocol: (report figure name, what of the paper it corresponds to).
#: ``vte_by_choices`` is drawn here (the report has no figure of that contrast).
KEY_FIGURES: dict[str, tuple[tuple[str, str], ...]] = {
    "tmaze_sweep_vs_nosweep": (("learning_curves", "Figs. 10–11: path length per episode"),),
    "tmaze_reversal": (("sweep_certainty", "Fig. 12: sweep depth and certainty"),
                       ("vte_around_switch", "VTE before and after the goal switch")),
    "huang2024_static": (("maze_paths", "Fig. 14: the maze and the last paths"),
                         ("learning_curves", "Fig. 15: path length per episode"),
                         ("sweep_certainty", "Figs. 16–17: sweep depth and certainty")),
    "huang2024_dynamic": (("maze_paths", "Figs. 18, 20: the maze, the obstacles' tracks, "
                                         "the last paths"),
                          ("learning_curves", "Fig. 19: path length per episode"),
                          ("sweep_certainty", "Figs. 21–22: sweep depth and certainty")),
    "bett2012_spatial_reversal": (("vte_by_group", "VTE before vs after discovery"),
                                  ("accuracy_curves", "Choice accuracy")),
    "bett2012_visual_discrimination": (("vte_by_choices", "VTE and accuracy, two vs three "
                                                          "choices"),
                                       ("accuracy_curves", "Choice accuracy")),
}

#: Columns the paper's scorecard adds to :data:`analysis.findings.SCORECARD_COLUMNS`.
SCORECARD_EXTRA_COLUMNS = ("protocol", "first_label", "first_mean", "first_sd", "first_n",
                           "second_label", "second_mean", "second_sd", "second_n",
                           "per_rat_value")

_REPORT_OUTPUTS = ("report.md", "scorecard.csv", "errors.log", "figures/*.png", "figures/*.pdf",
                   "tables/*.csv", "tables/*.csv.gz")


def paper_names(which: str) -> list[str]:
    """The papers of a ``hcvstr reproduce`` argument (``"all"``: every paper).

    Raises
    ------
    ConfigError
        For an unknown name.
    """
    if which == "all":
        return list(PAPERS)
    if which not in PAPERS:
        raise ConfigError(f"{which}: unknown paper; expected one of {', '.join(PAPER_NAMES)} "
                          "(e.g. hcvstr reproduce huang2024)")
    return [which]


# ----------------------------------------------------------------------------------------------
# Per-rat sides of a finding
# ----------------------------------------------------------------------------------------------

def _side(values: pd.Series, label: str, prefix: str) -> dict[str, Any]:
    v = values.astype(float).dropna()
    return {f"{prefix}_label": label, f"{prefix}_mean": float(v.mean()) if len(v) else np.nan,
            f"{prefix}_sd": float(v.std(ddof=1)) if len(v) > 1 else np.nan,
            f"{prefix}_n": int(len(v))}


def finding_sides(finding, trials: pd.DataFrame) -> dict[str, Any]:
    """Each side of a finding's contrast as mean ± SD over rats of each rat's value.

    Between groups: each group's per-rat value (the finding's ``summary``, mean or SD, of its
    measure over the selected trials). Within rats: each level's. Group × level interaction:
    each group's per-rat difference (first level − second level).

    Parameters
    ----------
    finding : analysis.findings.Finding
        The finding.
    trials : pandas.DataFrame
        The run's :func:`~analysis.measures.trial_table`.

    Returns
    -------
    dict
        ``first_label``, ``first_mean``, ``first_sd``, ``first_n`` and the same for
        ``second``, plus ``per_rat_value`` (what each rat contributes); NaN sides when the
        finding's data are missing.
    """
    f = finding
    what = f"per-rat {f.summary} of {f.measure}"
    try:
        a, b = _parts(f, trials)
        ra = stats.per_rat(a, f.measure, by=f.by, summary=f.summary)
        rb = stats.per_rat(b, f.measure, by=f.by, summary=f.summary)
        if f.kind == "between":
            out = (_side(ra[f.measure], f.groups[0], "first")
                   | _side(rb[f.measure], f.groups[1], "second"))
        elif f.kind == "within":
            both = ra.merge(rb, on=["subject", f.by], suffixes=("_a", "_b"))
            out = (_side(both[f"{f.measure}_a"], f.levels[0][0], "first")
                   | _side(both[f"{f.measure}_b"], f.levels[1][0], "second"))
        else:
            both = ra.merge(rb, on=["subject", f.by], suffixes=("_a", "_b"))
            both["d"] = both[f"{f.measure}_a"] - both[f"{f.measure}_b"]
            out = (_side(both.loc[both[f.by] == f.groups[0], "d"], f.groups[0], "first")
                   | _side(both.loc[both[f.by] == f.groups[1], "d"], f.groups[1], "second"))
            what += f" ({f.levels[0][0]} − {f.levels[1][0]})"
    except MissingData:
        out = {f"{p}_{k}": (np.nan if k != "label" else "") for p in ("first", "second")
               for k in ("label", "mean", "sd", "n")}
    out["per_rat_value"] = what
    return out


# ----------------------------------------------------------------------------------------------
# Tables 3 and 4 in the paper's form
# ----------------------------------------------------------------------------------------------

def _final_window(n_episodes: int) -> int:
    return FINAL_EPISODES if n_episodes >= 10 * FINAL_EPISODES else max(1, n_episodes // 10)


def path_length_table(ds, trials: pd.DataFrame, *, protocol: str) -> pd.DataFrame:
    """Final path length per agent, as the paper's Tables 3 and 4 report it, and more.

    "Final" is each rat's mean path length over its last :data:`FINAL_EPISODES` episodes (the
    last 10 % in runs shorter than ten times that); the table gives its mean ± SD, 95 % t
    interval, minimum and maximum over rats, the path of the last episode, each rat's SD over
    the final window (how much the path still fluctuates), the share of final episodes that
    reached the goal, episodes to criterion (a 10-episode mean within 1.2 × the shortest
    path; a rat that never meets it counts its run length) and the shortest possible path
    (Euclidean, √2 per diagonal, the unit of ``path_length``, and in moves), ignoring moving
    obstacles. Welch tests of each agent against ``vte-dyna-q`` (the paper's model), Holm
    across agents.

    Parameters
    ----------
    ds : xarray.Dataset
        The run's dataset.
    trials : pandas.DataFrame
        Its trial table.
    protocol : str
        Named in the ``protocol`` column.

    Returns
    -------
    pandas.DataFrame
        One row per group.
    """
    n_ep = int(trials["episode"].nunique())
    w = _final_window(n_ep)
    last = trials[trials["episode"] > trials["episode"].max() - w]
    final = last.groupby(["group", "subject"], sort=False).agg(
        final=("path_length", "mean"), fluct=("path_length", lambda v: v.std(ddof=1)),
        reached=("reached_goal", "mean")).reset_index()
    end = trials[trials["episode"] == trials["episode"].max()]
    world = world_of(ds)
    goal = str(trials["goal"].iloc[0])
    start = str(trials["start"].iloc[0])
    best = stats.shortest_euclidean_path(world, start, goal)
    layout = world.layout
    start_xy = layout.start if start == "S" else layout.places[start]
    moves = shortest_path_length(layout.free, start_xy, layout.places[goal])
    crit = stats.episodes_to_criterion(trials, measure="path_length", window=10, world=world)
    crit = crit[crit["block"] == 0]
    groups = list(dict.fromkeys(trials["group"]))
    ref = "vte-dyna-q" if "vte-dyna-q" in groups else groups[-1]
    tests = {}
    others = [g for g in groups if g != ref]
    if others:
        rows = [stats.welch(final.loc[final["group"] == g, "final"],
                            final.loc[final["group"] == ref, "final"], term=g) for g in others]
        table = stats.holm(pd.concat(rows, ignore_index=True))
        tests = {r.term: r for r in table.itertuples()}
    out = []
    for g in groups:
        v = final.loc[final["group"] == g]
        lo, hi = (stats.describe(v.assign(group=g), "final").iloc[0][["ci_low", "ci_high"]]
                  if len(v) > 1 else (np.nan, np.nan))
        c = crit[crit["group"] == g]
        e = end.loc[end["group"] == g, "path_length"]
        row = dict(protocol=protocol, group=g,
                   algorithm=str(trials.loc[trials["group"] == g, "algorithm"].iloc[0]),
                   n_rats=len(v), n_episodes=n_ep, final_episodes=w,
                   final_mean=v["final"].mean(), final_sd=v["final"].std(ddof=1),
                   final_ci_low=lo, final_ci_high=hi, final_min=v["final"].min(),
                   final_max=v["final"].max(), last_episode_mean=e.mean(),
                   last_episode_sd=e.std(ddof=1), fluctuation_mean=v["fluct"].mean(),
                   fluctuation_sd=v["fluct"].std(ddof=1), reached_goal_final=v["reached"].mean(),
                   criterion_mean=c["episodes_to_criterion"].mean(),
                   criterion_sd=c["episodes_to_criterion"].std(ddof=1),
                   criterion_censored=int(c["censored"].sum()), shortest_path=best,
                   shortest_moves=moves, reference=ref)
        t = tests.get(g)
        row.update(vs_reference_estimate=t.estimate if t else np.nan,
                   vs_reference_t=t.statistic if t else np.nan,
                   vs_reference_df=t.df if t else np.nan,
                   vs_reference_p_holm=t.p_holm if t else np.nan)
        out.append(row)
    return pd.DataFrame(out)


# ----------------------------------------------------------------------------------------------
# Claims of the paper that are not single-dataset findings
# ----------------------------------------------------------------------------------------------

_CHECK_COLUMNS = ("id", "experiment", "claim", "contrast", "per_rat_value", "test", "expected",
                  "first_label", "first_mean", "first_sd", "first_n", "second_label",
                  "second_mean", "second_sd", "second_n", "estimate", "ci_low", "ci_high",
                  "ci_level", "statistic", "df", "p", "p_adjusted", "family", "reproduced",
                  "note")


def _per_rat(trials: pd.DataFrame, group: str, fn: Callable[[pd.DataFrame], float]) -> pd.Series:
    d = trials[trials["algorithm"] == group].sort_values("episode")
    return pd.Series({s: fn(g) for s, g in d.groupby("subject")}, dtype=float)


def _level_means(trials: pd.DataFrame, group: str, where: Mapping[str, Any],
                 measure: str) -> pd.Series:
    from .findings import select

    d = select(trials[trials["algorithm"] == group], where,
               needs="a goal switch: a second [[phases]] table with another goal")
    return d.groupby("subject")[measure].mean().astype(float)


def _last_fraction(d: pd.DataFrame, fraction: float = 0.1) -> pd.DataFrame:
    n = d["episode"].nunique()
    return d[d["episode"] > d["episode"].max() - max(1, round(n * fraction))]


def _fluctuation(d: pd.DataFrame) -> float:
    return float(_last_fraction(d)["path_length"].std(ddof=1))


def _depth(d: pd.DataFrame) -> float:
    return float(d["sweep_depth_mean"].mean())


def _certainty_noise(d: pd.DataFrame) -> float:
    return float(np.nanstd(np.diff(d["certainty_mean"].to_numpy(float)), ddof=1))


def _check(cid: str, experiment: str, claim: str, contrast: str, what: str, expected: str,
           x: pd.Series, y: pd.Series, labels: tuple[str, str], family: str = "",
           note: str = "", test: str = "welch") -> dict[str, Any]:
    row = dict(id=cid, experiment=experiment, claim=claim, contrast=contrast, per_rat_value=what,
               test=test, expected="> 0" if expected == "greater" else "< 0", family=family,
               note=note)
    if test == "paired_t":                      # the same rats on both sides
        both = x.index.intersection(y.index)
        x, y = x.loc[both], y.loc[both]
    row |= _side(x, labels[0], "first") | _side(y, labels[1], "second")
    try:
        fn = stats.paired if test == "paired_t" else stats.welch
        r = fn(x, y, term=contrast).iloc[0]
        row |= {k: r[k] for k in ("estimate", "ci_low", "ci_high", "ci_level", "statistic",
                                  "df", "p")}
        row["reproduced"] = ""
    except MissingData as err:
        row |= dict(reproduced="not tested", note=str(err))
    return row


def _decide(rows: list[dict[str, Any]]) -> pd.DataFrame:
    card = pd.DataFrame(rows, columns=list(_CHECK_COLUMNS))
    card["p_adjusted"] = card["p"]
    tested = card["reproduced"] != "not tested"
    for idx in card[tested & (card["family"] != "")].groupby("family").groups.values():
        card.loc[idx, "p_adjusted"] = stats.holm(card.loc[idx, ["p"]])["p_holm"].to_numpy()
    for i in card[tested].index:
        sign = 1 if card.at[i, "expected"] == "> 0" else -1
        ok = np.sign(card.at[i, "estimate"]) == sign and card.at[i, "p_adjusted"] < 0.05
        card.at[i, "reproduced"] = "yes" if ok else "no"
    return card


def extra_checks(trials: Mapping[str, pd.DataFrame],
                 criterion: Mapping[str, pd.DataFrame]) -> pd.DataFrame:
    """Test the claims of Huang et al. that no single-dataset finding covers.

    Same rule as the scorecard (the estimate, first minus second, has the expected sign and
    its two-sided p, Holm-adjusted within the family, is < 0.05), on per-rat values (Welch
    test between rats, paired t within rats):

    * static maze, "ours converges faster" (Fig. 15): episodes to criterion, vte-dyna-q vs
      SARSA and vs Dyna-Q (a rat that never meets the criterion counts its run length, a
      lower bound);
    * static and dynamic maze, "fluctuates less" / "steadier" (Fig. 15, Table 4): each rat's
      SD of path length over the last 10 % of episodes, vte-dyna-q vs SARSA and vs Dyna-Q;
    * dynamic vs static maze, "sweeps are longer" (Fig. 21): vte-dyna-q's mean sweep depth
      over all episodes;
    * dynamic vs static maze, "certainty is noisier" (Fig. 22): vte-dyna-q's SD of the
      episode-to-episode change of the mean certainty (a noise measure blind to slow trends);
    * T-maze reversal, "then both recover" (Fig. 12): vte-dyna-q's sweep depth and certainty in
      the 10 trials after the switch vs the last 10 trials of the second goal (paired t).

    Parameters
    ----------
    trials : mapping of str to pandas.DataFrame
        Trial tables by protocol stem (``tmaze_reversal``, ``huang2024_static``,
        ``huang2024_dynamic``); a missing one makes its checks absent.
    criterion : mapping of str to pandas.DataFrame
        :func:`analysis.stats.episodes_to_criterion` tables by protocol stem.

    Returns
    -------
    pandas.DataFrame
        One row per check (columns ``id``, ``experiment``, ``claim``, …, ``reproduced``).
    """
    rows: list[dict[str, Any]] = []
    model = "vte-dyna-q"
    rv = trials.get("tmaze_reversal")
    if rv is not None:
        after = {"around_switch": "after", "switch": 1}
        end = {"block": 1, "last": 10}
        for measure, expected, word in (("sweep_depth_mean", "greater", "sweep depth falls"),
                                        ("certainty_mean", "less", "certainty rises")):
            try:
                x = _level_means(rv, model, after, measure)
                y = _level_means(rv, model, end, measure)
            except MissingData as err:
                x = y = pd.Series(dtype=float)
                note = str(err)
            else:
                note = ""
            rows.append(_check(
                f"huang2024-fig12-{'depth' if measure.startswith('sweep') else 'certainty'}"
                "-recovers", "fig12",
                f"After the goal switch the model recovers: {word} again by the end of the "
                "second goal (Fig. 12).", f"{model}: 10 after the switch − last 10 trials of "
                "goal 2", f"per-rat mean of {measure}", expected, x, y,
                ("10 after the switch", "last 10 trials of goal 2"), note=note,
                test="paired_t"))
    st, dy = trials.get("huang2024_static"), trials.get("huang2024_dynamic")
    if st is not None and "huang2024_static" in criterion:
        c = criterion["huang2024_static"]
        c = c[c["block"] == 0].set_index("subject")
        for other in ("sarsa", "dyna-q"):
            x = c.loc[c["algorithm"] == model, "episodes_to_criterion"]
            y = c.loc[c["algorithm"] == other, "episodes_to_criterion"]
            n_cens = int(c.loc[c["algorithm"].isin([model, other]), "censored"].sum())
            rows.append(_check(
                f"huang2024-static-converges-faster-vs-{other}", "table3",
                f"In the static maze the model converges faster than {other} (Fig. 15).",
                f"{model} − {other}", "episodes before the first 10-episode window with mean "
                "path ≤ 1.2 × shortest", "less", x, y, (model, other),
                family="huang2024-static-converges-faster",
                note=f"{n_cens} of {int(c['algorithm'].isin([model, other]).sum())} rats "
                     "censored at the run length" if n_cens else ""))
    for stem, exp, word in (("huang2024_static", "table3", "fluctuates less than"),
                            ("huang2024_dynamic", "table4", "is steadier than")):
        t = trials.get(stem)
        if t is None:
            continue
        maze = "static maze" if stem.endswith("static") else "maze with moving obstacles"
        for other in ("sarsa", "dyna-q"):
            rows.append(_check(
                f"{stem.replace('_', '-')}-steadier-vs-{other}", exp,
                f"In the {maze} the model's path {word} {other}'s at the end of training.",
                f"{model} − {other}; last 10 % of episodes", "per-rat SD of path_length",
                "less", _per_rat(t, model, _fluctuation), _per_rat(t, other, _fluctuation),
                (model, other), family=f"{stem.replace('_', '-')}-steadier"))
    if st is not None and dy is not None:
        rows.append(_check(
            "huang2024-dynamic-sweeps-longer", "table4",
            "The model sweeps deeper in the maze with moving obstacles than in the static "
            "maze (Fig. 21).", f"{model}: dynamic − static maze",
            "per-rat mean of sweep_depth_mean (all episodes)", "greater",
            _per_rat(dy, model, _depth), _per_rat(st, model, _depth), ("dynamic", "static")))
        rows.append(_check(
            "huang2024-dynamic-certainty-noisier", "table4",
            "The model's decision certainty is noisier in the maze with moving obstacles than "
            "in the static maze (Fig. 22).", f"{model}: dynamic − static maze",
            "per-rat SD of the episode-to-episode change of certainty_mean", "greater",
            _per_rat(dy, model, _certainty_noise), _per_rat(st, model, _certainty_noise),
            ("dynamic", "static")))
    return _decide(rows)


# ----------------------------------------------------------------------------------------------
# Figures
# ----------------------------------------------------------------------------------------------

def _vte_by_choices(trials: pd.DataFrame, out: Path, findings: Mapping[str, Any]) -> str:
    """VTE and accuracy in the finding's selections: last 20 two-choice vs first 20 three-."""
    from matplotlib.figure import Figure

    from .findings import select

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
    axes[0].legend(title="", loc="lower left", bbox_to_anchor=(0.0, 1.0), ncol=2,
                   frameon=False)
    axes[1].get_legend().remove()
    figures.save_figure(fig, out / "figures", "vte_by_choices")
    return "figures/vte_by_choices.png"


def _small_png(src: Path, dst: Path) -> None:
    """Copy a figure as a 64-colour palette PNG (about a quarter of the size)."""
    from PIL import Image

    dst.parent.mkdir(parents=True, exist_ok=True)
    with Image.open(src) as im:
        rgb = im.convert("RGB")
        q = rgb.quantize(colors=64, method=Image.Quantize.MEDIANCUT, dither=Image.Dither.NONE)
        q.save(dst, optimize=True)


# ----------------------------------------------------------------------------------------------
# The run
# ----------------------------------------------------------------------------------------------

def _git_commit() -> tuple[str, bool | None]:
    root = Path(__file__).resolve().parents[1]
    try:
        head = subprocess.run(["git", "rev-parse", "HEAD"], cwd=root, capture_output=True,
                              text=True, timeout=10)
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"],
                               cwd=root, capture_output=True, text=True, timeout=10)
    except (OSError, subprocess.SubprocessError):
        return "", None
    if head.returncode != 0:
        return "", None
    return head.stdout.strip(), bool(dirty.stdout.strip())


def _clear_report(out: Path) -> None:
    """Remove the files a previous report of this protocol wrote (nothing else)."""
    for pattern in _REPORT_OUTPUTS:
        for p in out.glob(pattern):
            if p.is_file():
                p.unlink()


def _fmt_s(seconds: float) -> str:
    return f"{seconds:.1f} s" if seconds < 120 else f"{seconds / 60:.1f} min"


def _plan(papers: Sequence[str], out: Path, quick: bool, force: bool
          ) -> dict[str, list[tuple[str, Protocol, Path]]]:
    """Load every protocol and check every output before anything runs."""
    if out.exists() and not out.is_dir():
        raise ConfigError(f"{out}: is a file; expected a directory for the reproduction "
                          "(e.g. -o reproduction)")
    plan = {}
    for name in papers:
        items = []
        for stem in PAPERS[name].protocols:
            p = load_protocol(stem)
            if quick:
                p = p.shortened(subjects=QUICK_SUBJECTS, episodes_scale=QUICK_SCALE)
            nc = out / name / f"{stem}.nc"
            check_output(nc, force=force)
            items.append((stem, p, nc))
        plan[name] = items
    return plan


def reproduce(papers: Iterable[str], out_dir: str | Path = "reproduction", *, jobs: int = 2,
              quick: bool = False, force: bool = False, bars: bool | None = None,
              progress: Callable[[str], object] = print) -> dict[str, Path]:
    """Run, analyse and summarise the shipped protocols of each paper.

    Parameters
    ----------
    papers : iterable of str
        Names from :data:`PAPERS`.
    out_dir : str or Path, default="reproduction"
        The output directory; each paper writes ``<out_dir>/<paper>/``.
    jobs : int, default=2
        Local processes for the cohort runs (:func:`hcvstr.cohort.run_cohort`).
    quick : bool, default=False
        A shortened run (:data:`QUICK_SUBJECTS` subjects per group, every phase scaled by
        :data:`QUICK_SCALE`) that checks the pipeline, not the results.
    force : bool, default=False
        Overwrite existing datasets. Without it an existing dataset is an error (checked for
        every protocol before anything runs).
    bars : bool, optional
        The cohort runner's progress bars (default: when stderr is a terminal).
    progress : callable, default=print
        Called with one line per protocol and step.

    Returns
    -------
    dict of str to Path
        Each paper's ``summary.md``.

    Raises
    ------
    ConfigError
        For an unknown paper, an output that exists without ``force``, or an output directory
        that is a file; nothing is written then.
    """
    from .reproduction_tables import render_summary

    names = list(papers)
    for n in names:
        paper_names(n)
    out = Path(out_dir)
    plan = _plan(names, out, quick, force)
    bars = sys.stderr.isatty() if bars is None else bars
    commit, dirty = _git_commit()
    findings = {f.id: f for f in load_findings()}
    written = {}
    for name in names:
        paper = PAPERS[name]
        pdir = out / name
        load = os.getloadavg()[0] if hasattr(os, "getloadavg") else None
        started = time.perf_counter()
        size = (f"quick: {QUICK_SUBJECTS} subjects per group, episodes × {QUICK_SCALE:g}"
                if quick else "full size")
        progress(f"reproduce {name} ({size}, {len(plan[name])} protocols) -> {pdir}/")
        cards, paths, runs = [], [], []
        tables: dict[str, pd.DataFrame] = {}
        crit: dict[str, pd.DataFrame] = {}
        for i, (stem, protocol, nc) in enumerate(plan[name], 1):
            tag = f"[{name} {i}/{len(plan[name])}] {stem}"
            t0 = time.perf_counter()
            progress(f"{tag}: run {len(protocol.groups)} groups × {protocol.subjects} rats × "
                     f"{protocol.n_episodes} episodes (seed {protocol.seed}, jobs {jobs})")
            run_cohort(protocol, nc, jobs=jobs, force=force, progress=bars)
            t_run = time.perf_counter() - t0
            progress(f"{tag}: dataset {nc} in {_fmt_s(t_run)}")
            rdir = pdir / stem
            _clear_report(rdir)
            skipped, failed = [], []

            def say(line: str, skipped=skipped, failed=failed) -> None:
                if ": skipped — " in line:
                    skipped.append(line.split("] ", 1)[-1])
                if ": FAILED — " in line:
                    failed.append(line.split("] ", 1)[-1])
                progress(f"    {line}")

            t1 = time.perf_counter()
            write_report(nc, rdir, progress=say)
            ds = open_result(nc)
            t = trial_table(ds)
            if stem == "bett2012_visual_discrimination":
                try:
                    made = _vte_by_choices(t, rdir, findings)
                    progress(f"    extra figure: {made}")
                except MissingData as err:
                    skipped.append(f"figure: VTE by choices: skipped — {err}")
                    progress(f"    extra figure: VTE by choices: skipped — {err}")
            card = (pd.read_csv(rdir / "scorecard.csv", keep_default_na=False,
                                na_values=["", "nan", "NaN"])
                    if (rdir / "scorecard.csv").is_file() else pd.DataFrame())
            if len(card):
                sides = pd.DataFrame([finding_sides(findings[fid], t) for fid in card["id"]])
                card = pd.concat([card.reset_index(drop=True), sides], axis=1)
                card.insert(0, "protocol", stem)
                cards.append(card)
            if stem == "tmaze_reversal":
                tables[stem] = t
            if stem in ("huang2024_static", "huang2024_dynamic"):
                paths.append(path_length_table(ds, t, protocol=stem))
                tables[stem] = t[["subject", "episode", "group", "algorithm", "path_length",
                                  "sweep_depth_mean", "certainty_mean"]]
                crit[stem] = stats.episodes_to_criterion(t, measure="path_length", window=10,
                                                         world=world_of(ds))
            ds.close()
            for p in pdir.glob(f"figures/{stem}-*.png"):
                p.unlink()
            shown = []
            for fig, caption in KEY_FIGURES.get(stem, ()):
                src = rdir / "figures" / f"{fig}.png"
                if src.is_file():
                    _small_png(src, pdir / "figures" / f"{stem}-{fig}.png")
                    shown.append(dict(name=fig, caption=caption,
                                      path=f"figures/{stem}-{fig}.png"))
            t_an = time.perf_counter() - t1
            n_yes = int((card["reproduced"] == "yes").sum()) if len(card) else 0
            progress(f"{tag}: {n_yes} of {len(card)} findings reproduced; "
                     f"{_fmt_s(t_run + t_an)} (run {_fmt_s(t_run)}, analysis {_fmt_s(t_an)})")
            runs.append(dict(protocol=stem, name=protocol.name, seed=protocol.seed,
                             groups=[g.name for g in protocol.groups],
                             subjects=protocol.subjects, episodes=protocol.n_episodes,
                             episodes_scale=protocol.episodes_scale, dataset=nc.name,
                             report=f"{stem}/report.md", figures=shown, skipped=skipped,
                             failed=failed, run_s=round(t_run, 2), analysis_s=round(t_an, 2),
                             total_s=round(t_run + t_an, 2)))
        t2 = time.perf_counter()
        card = pd.concat(cards, ignore_index=True) if cards else pd.DataFrame()
        card.to_csv(pdir / "scorecard.csv", index=False)
        if paths:
            pd.concat(paths, ignore_index=True).to_csv(pdir / "path_lengths.csv", index=False)
        if tables:
            extra_checks(tables, crit).to_csv(pdir / "extra_checks.csv", index=False)
        meta = dict(paper=name, citation=paper.citation, quick=quick,
                    quick_subjects=QUICK_SUBJECTS if quick else None,
                    quick_scale=QUICK_SCALE if quick else None, jobs=jobs,
                    hcvstr_version=__version__, git_commit=commit, git_dirty=dirty,
                    created=_dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
                    cpu_count=os.cpu_count(), load_average_at_start=load,
                    python=sys.version.split()[0],
                    final_episodes=FINAL_EPISODES, protocols=runs)
        meta["wall_s"] = round(time.perf_counter() - started, 2)
        (pdir / "run.json").write_text(json.dumps(meta, indent=2) + "\n", encoding="utf-8")
        summary = pdir / "summary.md"
        summary.write_text(render_summary(pdir), encoding="utf-8")
        n_yes = int((card["reproduced"] == "yes").sum()) if len(card) else 0
        progress(f"[{name}] wrote {summary}, scorecard.csv ({len(card)} findings) in "
                 f"{_fmt_s(time.perf_counter() - t2)}; {n_yes} of {len(card)} findings "
                 f"reproduced; wall time {_fmt_s(meta['wall_s'])}")
        written[name] = summary
    return written

