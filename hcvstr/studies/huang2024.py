"""Huang, Zhang & Ruan (2024): the T-maze studies and the two mazes, Tables 3 and 4.

Beyond the scorecard of its findings, the paper's reproduction writes ``path_lengths.csv``
(Tables 3 and 4 in the paper's form, :func:`path_length_table`) and ``extra_checks.csv`` (the
claims no single-dataset finding covers, :func:`extra_checks`).
"""

from __future__ import annotations

# basic
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

# framework
import numpy as np
import pandas as pd

# hcvstr
from hcvstr.analysis import stats
from hcvstr.analysis.data import MissingData, world_of
from hcvstr.worlds import shortest_path_length

from . import Paper
from .scoring import side

__all__ = ["PAPER", "FINAL_EPISODES", "PRINTED", "GATED", "CONTROLS", "path_length_table",
           "extra_checks", "Tables"]

#: "Final" path length in Tables 3 and 4: each rat's mean over its last this many episodes
#: (the last 10 % when a run is shorter than 10 × this).
FINAL_EPISODES = 100

_MAZES = ("huang2024_static", "huang2024_dynamic")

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
    reached the goal, episodes to criterion (up to and including the first 10 episodes whose
    mean is within 1.2 × the shortest path; a rat that never meets it counts its run length)
    and the shortest possible path (Euclidean, √2 per diagonal, the unit of ``path_length``,
    and in moves), ignoring moving obstacles. Welch tests of each agent against
    ``vte-dyna-q`` (the paper's model), Holm across the paper's agents, and across the
    :data:`CONTROLS` among themselves.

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
    # the paper's agents Holm-adjusted together, the controls among themselves: adding a
    # control leaves the paper's comparisons as they were
    for family in ([g for g in others if g not in CONTROLS], [g for g in others if g in CONTROLS]):
        if family:
            rows = [stats.welch(final.loc[final["group"] == g, "final"],
                                final.loc[final["group"] == ref, "final"], term=g)
                    for g in family]
            table = stats.holm(pd.concat(rows, ignore_index=True))
            tests |= {r.term: r for r in table.itertuples()}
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
                  "note", "role", "of", "component", "isolates", "reading")

#: The paper's model as printed (the group of that preset in the shipped protocols).
PRINTED = "vte-dyna-q-printed"
#: The controls of a claim against ``dyna-q``: each group keeps the ventral-striatal gate.
#: ``gated-dyna-q`` differs from the model by the sweep and by the model's own learning (its TD
#: rule, replay after each episode), which it cannot separate; ``gated-no-sweep`` differs from
#: the model by the forward sweep alone.
GATED = ("gated-dyna-q", "gated-no-sweep")
#: The groups of the shipped protocols that are controls, not agents the paper compared.
CONTROLS = (*GATED, PRINTED)
_GATE = "ventral-striatal gate"
#: What each ablation's contrast isolates: what the model has and the gated group lacks.
_ISOLATES = "forward sweep"
_ISOLATES_DQ = "forward sweep with the model's own learning rules"
_AS_PRINTED = "the paper's model as printed"


def _per_rat(trials: pd.DataFrame, group: str, fn: Callable[[pd.DataFrame], float]) -> pd.Series:
    d = trials[trials["algorithm"] == group].sort_values("episode")
    return pd.Series({s: fn(g) for s, g in d.groupby("subject")}, dtype=float)


def _level_means(trials: pd.DataFrame, group: str, where: Mapping[str, Any],
                 measure: str) -> pd.Series:
    from hcvstr.analysis.findings import select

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
           note: str = "", test: str = "welch", role: str = "claim", of: str = "",
           component: str = "") -> dict[str, Any]:
    isolates = {"gated-dyna-q": _ISOLATES_DQ, "gated-no-sweep": _ISOLATES}.get(
        labels[1], "") if role == "ablation" else ""
    row = dict(id=cid, experiment=experiment, claim=claim, contrast=contrast, per_rat_value=what,
               test=test, expected="> 0" if expected == "greater" else "< 0", family=family,
               note=note, role=role, of=of or cid, component=component, isolates=isolates,
               reading="")
    if test == "paired_t":                      # the same rats on both sides
        both = x.index.intersection(y.index)
        x, y = x.loc[both], y.loc[both]
    row |= side(x, labels[0], "first") | side(y, labels[1], "second")
    try:
        fn = stats.paired if test == "paired_t" else stats.welch
        r = fn(x, y, term=contrast).iloc[0]
        row |= {k: r[k] for k in ("estimate", "ci_low", "ci_high", "ci_level", "statistic",
                                  "df", "p")}
        row["note"] = "; ".join(n for n in (note, str(r["note"])) if n)
        row["reproduced"] = ""
    except MissingData as err:
        row |= dict(reproduced="not tested", note=str(err))
    return row


def _decide(rows: list[dict[str, Any]]) -> pd.DataFrame:
    from hcvstr.analysis.findings import EXACT_NOTE, reading

    card = pd.DataFrame(rows, columns=list(_CHECK_COLUMNS))
    card["p_adjusted"] = card["p"]
    tested = card["reproduced"] != "not tested"
    for idx in card[tested & (card["family"] != "")].groupby("family").groups.values():
        card.loc[idx, "p_adjusted"] = stats.holm(card.loc[idx, ["p"]])["p_holm"].to_numpy()
    for i in card[tested].index:
        sign = 1 if card.at[i, "expected"] == "> 0" else -1
        # an exact difference (every rat of each side the same value) has no p: its sign decides
        exact = (not np.isfinite(float(card.at[i, "p"]))
                 and EXACT_NOTE in str(card.at[i, "note"]))
        ok = np.sign(card.at[i, "estimate"]) == sign and (card.at[i, "p_adjusted"] < 0.05
                                                          or exact)
        card.at[i, "reproduced"] = "yes" if ok else "no"
    verdict = dict(zip(card["id"], card["reproduced"], strict=True))
    for i in card.index:
        card.at[i, "reading"] = reading(card.at[i, "role"], card.at[i, "component"],
                                        str(card.at[i, "second_label"]),
                                        card.at[i, "reproduced"],
                                        verdict.get(card.at[i, "of"], "not tested"),
                                        str(card.at[i, "isolates"] or ""))
    return card


def _contrasts(claim: str, stem: str = "huang2024_static"
               ) -> list[tuple[str, str, str, str, str]]:
    """``(agent, other, role, of, component)`` of a claim against SARSA and Dyna-Q, its controls.

    The claims (the model against ``sarsa`` and ``dyna-q``); their ablations (the model against
    each :data:`GATED` group, beside the claim against ``dyna-q``); the claims on the model as
    printed (:data:`PRINTED` against the same baselines).
    """
    prefix = f"{stem.replace('_', '-')}-{claim}"
    model = "vte-dyna-q"
    out = [(model, other, "claim", "", "") for other in ("sarsa", "dyna-q")]
    out += [(model, g, "ablation", f"{prefix}-vs-dyna-q", _GATE) for g in GATED]
    out += [(PRINTED, other, "variant", f"{prefix}-vs-{other}", _AS_PRINTED)
            for other in ("sarsa", "dyna-q")]
    return out


def _ids(prefix: str, agent: str, other: str, role: str) -> tuple[str, str]:
    """A check's id and Holm family: the claims' family, or the printed claims' own."""
    if role == "variant":
        return f"{prefix}-as-printed-vs-{other}", f"{prefix}-as-printed"
    return f"{prefix}-vs-{other}", (prefix if role == "claim" else "")


def _words(claim: str, agent: str, other: str, role: str) -> str:
    """A check's claim, and what a control isolates."""
    if role == "variant":
        return (f"{claim} The same claim for {_AS_PRINTED} ({PRINTED}: every parameter at its "
                f"literal reading), against the same {other} group.")
    if role == "ablation" and other == "gated-dyna-q":
        return (f"{claim} Ablation: against textbook Dyna-Q given the {_GATE} on its own "
                "Q(s_t, ·) (gated-dyna-q). It differs from the model by the sweep and by the "
                "model's own learning (TD rule, replay after each episode), which this "
                "contrast cannot separate; the gated-no-sweep row isolates the sweep.")
    if role == "ablation":
        return (f"{claim} Ablation: against the model without its sweep, given the {_GATE} "
                "on its own Q(s_t, ·) (gated-no-sweep): it differs from the model by the "
                "forward sweep alone.")
    return claim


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
    * beside each claim against Dyna-Q above, its ablations (the model against each of
      :data:`GATED`: a rat with the ventral-striatal gate but not the sweep; shown beside the
      claim, not counted) and the claims on the model as printed (:data:`PRINTED` against SARSA
      and Dyna-Q, Holm within their own family; not counted);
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
        :func:`hcvstr.analysis.stats.episodes_to_criterion` tables by protocol stem.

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
        for agent, other, role, of, component in _contrasts("converges-faster"):
            x = c.loc[c["algorithm"] == agent, "episodes_to_criterion"]
            y = c.loc[c["algorithm"] == other, "episodes_to_criterion"]
            n_cens = int(c.loc[c["algorithm"].isin([agent, other]), "censored"].sum())
            cid, family = _ids("huang2024-static-converges-faster", agent, other, role)
            rows.append(_check(
                cid, "table3", _words(
                    f"In the static maze the model converges faster than {other} (Fig. 15).",
                    agent, other, role),
                f"{agent} − {other}", "episodes up to and including the first 10-episode "
                "window with mean path ≤ 1.2 × shortest", "less", x, y, (agent, other),
                family=family,
                note=f"{n_cens} of {int(c['algorithm'].isin([agent, other]).sum())} rats "
                     "censored at the run length" if n_cens else "",
                role=role, of=of, component=component))
    for stem, exp, word in (("huang2024_static", "table3", "fluctuates less than"),
                            ("huang2024_dynamic", "table4", "is steadier than")):
        t = trials.get(stem)
        if t is None:
            continue
        maze = "static maze" if stem.endswith("static") else "maze with moving obstacles"
        for agent, other, role, of, component in _contrasts("steadier", stem):
            cid, family = _ids(f"{stem.replace('_', '-')}-steadier", agent, other, role)
            rows.append(_check(
                cid, exp, _words(f"In the {maze} the model's path {word} {other}'s at the end "
                                 "of training.", agent, other, role),
                f"{agent} − {other}; last 10 % of episodes", "per-rat SD of path_length",
                "less", _per_rat(t, agent, _fluctuation), _per_rat(t, other, _fluctuation),
                (agent, other), family=family, role=role, of=of, component=component))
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



class Tables:
    """Tables 3 and 4 and the extra checks, collected over the paper's protocols."""

    def __init__(self) -> None:
        self.paths: list[pd.DataFrame] = []
        self.trials: dict[str, pd.DataFrame] = {}
        self.criterion: dict[str, pd.DataFrame] = {}

    def add(self, stem: str, ds, trials: pd.DataFrame) -> None:
        """Keep what :func:`path_length_table` and :func:`extra_checks` need of one run."""
        if stem == "tmaze_reversal":
            self.trials[stem] = trials
        if stem in _MAZES:
            self.paths.append(path_length_table(ds, trials, protocol=stem))
            self.trials[stem] = trials[["subject", "episode", "group", "algorithm",
                                        "path_length", "sweep_depth_mean", "certainty_mean"]]
            self.criterion[stem] = stats.episodes_to_criterion(
                trials, measure="path_length", window=10, world=world_of(ds))

    def merge(self, other: Tables) -> None:
        """Take what ``other`` collected (protocols added after this one's)."""
        self.paths += other.paths
        self.trials.update(other.trials)
        self.criterion.update(other.criterion)

    def write(self, paper_dir: Path) -> None:
        """Write ``path_lengths.csv`` and ``extra_checks.csv`` (when their runs are there)."""
        if self.paths:
            pd.concat(self.paths, ignore_index=True).to_csv(paper_dir / "path_lengths.csv",
                                                            index=False)
        if self.trials:
            extra_checks(self.trials, self.criterion).to_csv(paper_dir / "extra_checks.csv",
                                                             index=False)


#: The paper.
PAPER = Paper(
    "huang2024", "Huang, Zhang & Ruan (2024), Biomimetics 9:315",
    ("tmaze_sweep_vs_nosweep", "tmaze_reversal", "huang2024_static", "huang2024_dynamic"),
    key_figures={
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
    },
    tables=Tables,
)
