"""The report of one run: figures, statistics tables, the findings scorecard and ``report.md``.

``hcvstr analyze RESULT.nc -o REPORT_DIR`` calls :func:`write_report`. The report directory gets::

    report.md              one page linking everything below
    scorecard.csv          the published findings tested on this run (analysis/findings.toml)
    figures/*.png, *.pdf   learning curves, sweeps and certainty, VTE by group, maze, theta sweep
    tables/*.csv           the statistics (tidy: estimate, CI, statistic, df, p, effect size,
                           formula) and the trial table (trials.csv.gz)

Each step prints one progress line. A step whose data the run lacks (no trajectories recorded,
one group only, no goal switch) is skipped with a message naming what to add to the protocol;
the message goes into ``report.md`` and the rest of the report is still written.
"""

from __future__ import annotations

# basic
import re
import time
import traceback
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path

# framework
import numpy as np
import pandas as pd
import xarray as xr
from matplotlib.figure import Figure

from . import figures, stats
from .anomalies import Anomaly, find_anomalies
from .data import (
    HINT_GROUPS,
    HINT_SWITCH,
    MissingData,
    movers_of,
    open_result,
    protocol_of,
    world_of,
)
from .findings import counted, scorecard
from .measures import is_tracked, phase_spans, trial_table

__all__ = ["ReportResult", "write_report"]


@dataclass
class _Report:
    """What the steps produced, for ``report.md``."""

    out: Path
    figures: list[tuple[str, str, str]] = field(default_factory=list)  # title, png, caption
    tables: list[tuple[str, str, str]] = field(default_factory=list)   # title, csv, summary
    skipped: list[tuple[str, str]] = field(default_factory=list)       # step, message
    errors: list[tuple[str, str]] = field(default_factory=list)        # step, message
    card: pd.DataFrame | None = None

    def figure(self, fig, name: str, title: str, caption: str) -> str:
        figures.save_figure(fig, self.out / "figures", name)
        self.figures.append((title, f"figures/{name}.png", caption))
        return f"figures/{name}.png"

    def table(self, df: pd.DataFrame, name: str, title: str, summary: str = "") -> str:
        path = self.out / "tables" / f"{name}.csv"
        path.parent.mkdir(parents=True, exist_ok=True)
        df.to_csv(path, index=False)
        self.tables.append((title, f"tables/{name}.csv", summary))
        return f"tables/{name}.csv"


def _fmt(v: float, digits: int = 3) -> str:
    if v is None or (isinstance(v, float) and not np.isfinite(v)):
        return "–"
    if isinstance(v, (int, np.integer)):
        return str(v)
    return f"{v:.{digits}g}"


def _p(v: float) -> str:
    """``"p < 0.001"`` or ``"p = 0.012"``."""
    if not np.isfinite(v):
        return "p –"
    return "p < 0.001" if v < 0.001 else f"p = {v:.3f}"


def _cell(text: object) -> str:
    """Text safe inside a Markdown table cell."""
    return str(text).replace("|", "\\|").replace("\n", " ")


def _pretty(term: str) -> str:
    """``C(group, Treatment('sham'))[T.lesion]`` → ``group[lesion vs sham]``."""
    return re.sub(r"C\((\w+), Treatment\('([^']*)'\)\)\[T\.([^\]]*)\]", r"\1[\3 vs \2]",
                  term).replace(":", " × ")


def _groups(trials: pd.DataFrame) -> list[str]:
    return pd.unique(trials["group"]).tolist()


def _treat(col: str, ref: str) -> str:
    return f"C({col}, Treatment({ref!r}))"


def _at_choice(ds: xr.Dataset) -> bool:
    phases = protocol_of(ds).get("phases", [])
    ends = [p.get("trial_ends", "at-goal") for p in phases if isinstance(p, dict)]
    return bool(ends) and all(e == "at-choice" for e in ends)


# ----------------------------------------------------------------------------------------------
# The steps
# ----------------------------------------------------------------------------------------------

def _step_trials(ds, t, r: _Report) -> str:
    path = r.out / "tables" / "trials.csv.gz"
    path.parent.mkdir(parents=True, exist_ok=True)
    # zlib's default level: a file 3 % larger than pandas' level 9 in less than half the time
    t.to_csv(path, index=False, compression={"method": "gzip", "compresslevel": 6})
    r.tables.append(("Trial table (one row per trial: variables, VTE measures, labels)",
                     "tables/trials.csv.gz", f"{len(t)} trials"))
    return "tables/trials.csv.gz"


def _step_summary(ds, t, r: _Report) -> str:
    cols = ["path_length", "correct", "vte", "deliberation_depth", "certainty_mean",
            "reached_goal"]
    rats = (t.assign(**{c: t[c].astype(float) for c in cols})
            .groupby(["group", "subject"], sort=False)[cols].mean().reset_index())
    rows = []
    for g, v in rats.groupby("group", sort=False):
        row = {"group": g, "algorithm": t.loc[t["group"] == g, "algorithm"].iloc[0],
               "n_rats": len(v)}
        for c in cols:
            row[f"{c}_mean"] = v[c].mean()
            row[f"{c}_sd"] = v[c].std(ddof=1)
        rows.append(row)
    return r.table(pd.DataFrame(rows), "summary", "Per-group summary (mean and SD over rats of "
                   "each rat's mean over all trials)")


def _window(t: pd.DataFrame) -> int:
    return max(1, t["episode"].nunique() // 100)


def _marks_caption(t: pd.DataFrame, *, panel: str = "") -> str:
    """What a curve figure marks besides its curves, as drawn (:func:`figures.switch_marks`)."""
    unit = figures.time_unit(t)
    parts = []
    if t["phase"].nunique() > 1:
        parts.append("phases named above the plot, every other one shaded")
    dashed, rug = figures.switch_marks(t)
    if dashed:
        parts.append("dashed lines: goal switches shared by most rats")
    if rug:
        parts.append(f"ticks under the plot{panel or ''}: each rat's own goal switches (one "
                     f"row per rat, coloured by group; a switch follows the {unit} that met the "
                     "reversal criterion)")
    return ("; " + "; ".join(parts)) if parts else ""


def _smooth(w: int, unit: str) -> str:
    return f", moving average over {w} {unit}s within each rat" if w > 1 else ""


def _step_learning(ds, t, r: _Report) -> str:
    w = _window(t)
    unit = figures.time_unit(t)
    fig, _ = figures.learning_curves(t, measure="path_length", window=w)
    return r.figure(fig, "learning_curves", "Learning curves",
                    f"Path length (cells) per {unit}{_smooth(w, unit)}; mean over rats with "
                    f"95 % bootstrap CI band{_marks_caption(t)}.")


def _step_accuracy(ds, t, r: _Report) -> str:
    if t["correct"].nunique() < 2:
        raise MissingData("every trial has the same `correct` value, so there is no accuracy "
                          "curve to draw")
    w = max(_window(t), 5)
    unit = figures.time_unit(t)
    chance = ("; dotted: chance, 1 / the number of choices" if "n_choices" in t
              and (pd.to_numeric(t["n_choices"], errors="coerce") > 1).any() else "")
    fig, _ = figures.learning_curves(t, measure="correct", window=w)
    return r.figure(fig, "accuracy_curves", "Accuracy",
                    f"Proportion correct (first place entered = goal){_smooth(w, unit)}; mean "
                    f"over rats with 95 % bootstrap CI band{chance}{_marks_caption(t)}.")


def _step_sweeps(ds, t, r: _Report) -> str:
    w = _window(t)
    unit = figures.time_unit(t)
    fig, _ = figures.sweep_certainty(t, window=w)
    return r.figure(fig, "sweep_certainty", "Sweep depth and certainty",
                    f"(a) Mean forward-sweep depth (steps) and (b) decision certainty (0–1) per "
                    f"{unit}{_smooth(w, unit)}; mean over rats with 95 % bootstrap CI band"
                    f"{_marks_caption(t, panel=' of panel b')}.")


def _step_vte(ds, t, r: _Report) -> str:
    if set(t["trial_type"]) != {"pre", "post"}:
        only = ", ".join(sorted(set(t["trial_type"])))
        raise MissingData(f"all trials are '{only}' trials, so there is no pre- vs "
                          f"post-discovery contrast: {HINT_SWITCH}")
    fig, _ = figures.vte_by_group(t, measure="vte", trial_type="trial_type")
    return r.figure(fig, "vte_by_group", "VTE before and after discovery",
                    f"{_vte_words(ds)}, pre- vs post-discovery within each reward block; "
                    f"bars: mean over rats (95 % bootstrap CI), points: rats{_BAR_MARKS}.")


#: How the bar figures mark bars that would look missing (``figures._mark_flat_bars``).
_BAR_MARKS = ("; a bar of height 0 is labelled 0, one below 2 % of the axis its value, one "
              "without rats n/a")


def _vte_words(ds) -> str:
    """What the trial table's ``vte`` is, for captions: the model's count or the rats' call."""
    if is_tracked(ds):
        return (f"Share of VTE trials (zIdPhi > {ds.attrs.get('idphi_threshold', 0.25):g}: the "
                "behavioural call on the tracked path; tracked rats have no internal count)")
    return ("VTE decisions per trial (choice-point decisions whose certainty after depth 1 was "
            "below threshold)")


def _need_switch(t: pd.DataFrame) -> None:
    if not (t["around_switch"] == "after").any():
        raise MissingData(f"the goal never changes, so nothing is before or after a switch: "
                          f"{HINT_SWITCH}")


def _step_vte_switch(ds, t, r: _Report) -> str:
    _need_switch(t)
    fig, _ = figures.vte_by_group(t, measure="vte", trial_type="around_switch")
    return r.figure(fig, "vte_around_switch", "VTE around goal switches",
                    f"{_vte_words(ds)} in the 10 trials before and after each goal switch; "
                    f"bars: mean over rats (95 % bootstrap CI), points: rats{_BAR_MARKS}.")


def _step_behavioural(ds, t, r: _Report) -> str:
    with figures.print_style():
        fig = Figure(figsize=figures.DOUBLE, layout="constrained")
        axes = fig.subplots(1, 2)
    figures.zidphi_distribution(t, ax=axes[0])
    rec = t.dropna(subset=["zidphi"])
    if set(rec["trial_type"]) >= {"pre", "post"}:
        figures.vte_by_group(rec, measure="zidphi", trial_type="trial_type", ax=axes[1])
    else:
        figures.vte_by_group(rec, measure="zidphi", trial_type="phase", ax=axes[1])
    figures.panel_letters(axes)
    return r.figure(fig, "behavioural_vte", "Behavioural VTE (zIdPhi)",
                    "IdPhi = |dΦ/dt| of the heading integrated over the first choice-point "
                    "pass (adaptive-window velocity, 5 cm/s speed gate; model paths in cm at "
                    "a nominal step time), z-scored within each rat over its "
                    f"{'tracked' if is_tracked(ds) else 'recorded'} trials; (a) distribution "
                    "with the 0.25 VTE threshold (dashed), (b) mean over rats by group and "
                    f"trial type (95 % bootstrap CI), points: rats{_BAR_MARKS}.")


def _step_maze(ds, t, r: _Report) -> str:
    fig, _ = figures.maze_paths(ds)
    ep = int(ds["recorded"].values[-1])
    movers = "; moving obstacles' tracks in grey" if len(movers_of(ds)) else ""
    return r.figure(fig, "maze_paths", "Paths in the maze",
                    f"Each group's median rat (by path length) in the last recorded "
                    f"{figures._unit_of(ds)} ({ep}), a dot where its path ends{movers}.")


def _step_theta(ds, t, r: _Report) -> str:
    fig, _ = figures.theta_sweep(ds)
    return r.figure(fig, "theta_sweep", "A theta sweep at the choice point",
                    "(a) The rat's path so far (grey), the rat (circle) and the cells each "
                    "sweep branch reached at depths 1…D (decoded theta sequence), one colour per "
                    "first action, the branch of the action taken thicker, a branch whose first "
                    "action runs into a wall thin and dashed; (b) each branch's distance ahead "
                    "of the rat against depth.")


def _step_final_path(ds, t, r: _Report) -> str:
    table = stats.final_path_length(t, by="group")
    d = table[table["analysis"] == "describe"]
    summary = "; ".join(f"{row.term.split('[')[1][:-1]} {_describe(row)}"
                        for row in d.itertuples())
    return r.table(table, "final_path_length", "Final path length in cells (last 10 % of "
                   f"{figures.time_unit(t)}s; mean ± SD [95 % CI] over rats; Welch tests vs "
                   "the first group, Holm)", summary)


@dataclass(frozen=True)
class _Criterion:
    """The learning criterion of a run: on what, over how many trials, and its definition."""

    measure: str
    window: int
    unit: str

    @property
    def name(self) -> str:
        """``"trials to criterion"`` (rat tasks) or ``"episodes to criterion"`` (mazes)."""
        return f"{self.unit}s to criterion"

    @property
    def rule(self) -> str:
        if self.measure == "correct":
            return f"≥ 80 % correct over {self.window} consecutive {self.unit}s"
        return (f"mean path over {self.window} consecutive {self.unit}s ≤ 1.2 × the shortest "
                "path")

    @property
    def count(self) -> str:
        """How a block's count is made (the definition without "per rat and reward block")."""
        return (f"the {self.unit}s up to and including the last of the first run that meets "
                f"the criterion ({self.rule}), so at least {self.window}; a block that never "
                "meets it counts its length, a lower bound (censored)")

    @property
    def definition(self) -> str:
        return f"per rat and reward block, {self.count}"


def _criterion_of(ds, t) -> _Criterion:
    measure = "correct" if _at_choice(ds) else "path_length"
    return _Criterion(measure, 5 if measure == "correct" else 10, figures.time_unit(t))


def _criterion_table(ds, t, c: _Criterion) -> pd.DataFrame:
    try:
        world = world_of(ds)
    except MissingData:
        world = None
    return stats.episodes_to_criterion(t, measure=c.measure, window=c.window, world=world)


def _step_criterion(ds, t, r: _Report) -> str:
    c = _criterion_of(ds, t)
    crit = _criterion_table(ds, t, c)
    r.table(crit, "episodes_to_criterion",
            f"{c.name.capitalize()} per rat and reward block ({c.count})")
    first = crit[crit["block"] == 0].rename(columns={"episodes_to_criterion": "value"})
    try:
        table = stats.compare_groups(first, "value", by="group")
    except MissingData:  # one group: describe it
        table = stats.describe(first, "value", by="group")
    table["term"] = table["term"].str.replace("value", f"{c.name} (block 0)")
    n_cens = int(first["censored"].sum())
    censored = f"{n_cens} of {len(first)} rats censored at their block length"
    table["note"] = [f"{censored}; {n}" if n else censored     # keep the statistics' caveats
                     for n in table["note"].fillna("").astype(str)]
    return r.table(table, "episodes_to_criterion_tests",
                   f"{c.name.capitalize()} in the first reward block by group ({c.unit}s, "
                   "criterion run included; mean ± SD [95 % CI]; Welch vs the first group, "
                   "Holm)",
                   "; ".join(f"{row.term.split('[')[-1][:-1]} {_describe(row)}"
                             for row in table[table["analysis"] == "describe"].itertuples())
                   + f"; {n_cens} censored")


def _step_vte_model(ds, t, r: _Report) -> str:
    groups = _groups(t)
    tt = _treat("trial_type", "post")
    if set(t["trial_type"]) != {"pre", "post"}:
        raise MissingData(f"no pre- and post-discovery trials to compare: {HINT_SWITCH}")
    formula = (f"vte ~ {_treat('group', groups[0])} * {tt}" if len(groups) > 1
               else f"vte ~ {tt}")
    table = stats.holm(stats.mixed_model(t, formula).query("term != 'Intercept'"))
    inter = table.iloc[-1]
    return r.table(table, "vte_mixed_model", "VTE per trial: linear mixed model, random "
                   f"intercept per rat{_refit_title(table)} (Holm across terms)",
                   _model_summary(inter))


def _model_summary(row) -> str:
    """``term: estimate [CI], t(df) = …, p — caveat`` (``stats.format_estimate``).

    A term tested on trials' degrees of freedom says why (the between–within rule).
    """
    text = f"{_pretty(row.term)}: {stats.format_estimate(row)}"
    df, n = float(getattr(row, "df", np.nan)), float(getattr(row, "n_subjects", np.nan))
    if np.isfinite(df) and np.isfinite(n) and df >= n:
        text += (" (a within-rat term: df from trials, the between–within rule of *Reading "
                 "this report*)")
    return text


def _refit_title(table: pd.DataFrame) -> str:
    """``" (degenerate fit: refitted as cluster-robust OLS …)"`` when the model was refitted."""
    if table["analysis"].astype(str).str.startswith("cluster-robust OLS").any():
        return " (degenerate fit: refitted as cluster-robust OLS, see note)"
    return ""


def _describe(row) -> str:
    """``mean ± SD [lo, hi]``, or the mean with its caveat when there is no interval."""
    text = f"{_fmt(row.estimate)}"
    if np.isfinite(row.sd):
        text += f" ± {_fmt(row.sd)}"
    if np.isfinite(row.ci_low) and np.isfinite(row.ci_high):
        text += f" [{_fmt(row.ci_low)}, {_fmt(row.ci_high)}]"
    caveat = stats.caveats(row.note)
    return f"{text} — {caveat}" if caveat else text


def _step_vte_anova(ds, t, r: _Report) -> str:
    if set(t["trial_type"]) != {"pre", "post"}:
        raise MissingData(f"no pre- and post-discovery trials to compare: {HINT_SWITCH}")
    parts, unbalanced = [], []
    for g in _groups(t):
        try:
            a = stats.anova_rm(t[t["group"] == g], "vte", ["trial_type"])
        except MissingData:
            unbalanced.append(g)
            continue
        a["term"] = f"{g}: " + a["term"]
        parts.append(a)
    if not parts:
        raise MissingData("no group has every rat with both pre- and post-discovery trials "
                          "(repeated-measures ANOVA needs a balanced design)")
    table = pd.concat(parts, ignore_index=True)
    summary = "; ".join(f"{row.term}: {stats.format_estimate(row)}" for row in table.itertuples())
    if unbalanced:
        summary += (f"; not run for {', '.join(unbalanced)} (some rats lack pre- or "
                    "post-discovery trials; see the mixed model)")
    return r.table(table, "vte_anova_rm", "VTE pre vs post discovery: repeated-measures ANOVA "
                   "within each group (rat means)", summary)


def _step_accuracy_model(ds, t, r: _Report) -> str:
    groups = _groups(t)
    if len(groups) < 2:
        raise MissingData(f"only one group ({groups[0]}), so no accuracy comparison: "
                          f"{HINT_GROUPS}")
    if t["correct"].nunique() < 2:
        raise MissingData("every trial has the same `correct` value; nothing to model")
    table = stats.holm(stats.logistic_gee(t, f"correct ~ {_treat('group', groups[0])}")
                       .query("term != 'Intercept'"))
    return r.table(table, "accuracy_gee", "Accuracy: logistic GEE by group (odds ratios vs "
                   f"{groups[0]}, Holm across groups)",
                   "; ".join(f"{_pretty(row.term)}: {stats.format_estimate(row)}"
                             for row in table.itertuples()))


def _step_switch_model(ds, t, r: _Report) -> str:
    _need_switch(t)
    d = t[t["around_switch"] != ""]
    groups = _groups(d)
    sw = _treat("around_switch", "before")
    formula = f"vte ~ {_treat('group', groups[0])} * {sw}" if len(groups) > 1 else f"vte ~ {sw}"
    table = stats.holm(stats.mixed_model(d, formula).query("term != 'Intercept'"))
    return r.table(table, "vte_switch_mixed_model", "VTE after vs before goal switches "
                   "(10 trials each side): linear mixed model, random intercept per rat"
                   + _refit_title(table),
                   _model_summary(table.iloc[-1]))


def _step_findings(ds, t, r: _Report) -> str:
    card = scorecard(ds, trials=t)
    r.card = card
    card.to_csv(r.out / "scorecard.csv", index=False)
    if card.empty:
        raise MissingData(f"no published finding is registered for protocol "
                          f"'{ds.attrs.get('protocol_name', '?')}' (analysis/findings.toml "
                          "names the shipped protocols); scorecard.csv is empty")
    return "scorecard.csv"


def _step_grid_figures(ds, t, r: _Report) -> str:
    from .grids import grid_figures, numeric_axes

    if not numeric_axes(ds):
        return "no numeric grid axis (not a [[grids]] dataset): nothing to draw"
    made = [r.figure(fig, name, title, caption)
            for name, title, caption, fig in grid_figures(ds, t)]
    return ", ".join(made)


def _step_grid_fits(ds, t, r: _Report) -> str:
    from .findings import with_axes
    from .grids import axis_fits, grid_measures, numeric_axes

    axes = numeric_axes(ds)
    if not axes:
        return "no numeric grid axis (not a [[grids]] dataset): nothing to fit"
    t = with_axes(t, ds)
    table = axis_fits(t, grid_measures(t), axes)
    return r.table(table, "grid_axis_fits", "Each measure with each grid axis as a covariate "
                   "(mixed model or logistic GEE, rat the random intercept or cluster; slope "
                   "per unit of the axis, Holm across the table)",
                   "; ".join(f"{row.measure} on {row.axis}: {stats.format_estimate(row)}"
                             for row in table.itertuples()))


_STEPS: list[tuple[str, Callable]] = [
    ("table: trials", _step_trials),
    ("table: per-group summary", _step_summary),
    ("figure: learning curves", _step_learning),
    ("figure: accuracy", _step_accuracy),
    ("figure: sweep depth and certainty", _step_sweeps),
    ("figure: VTE by group and trial type", _step_vte),
    ("figure: VTE around goal switches", _step_vte_switch),
    ("figure: behavioural VTE (zIdPhi)", _step_behavioural),
    ("figure: paths in the maze", _step_maze),
    ("figure: theta sweep", _step_theta),
    ("statistics: final path length", _step_final_path),
    ("statistics: episodes to criterion", _step_criterion),
    ("statistics: VTE mixed model", _step_vte_model),
    ("statistics: VTE repeated-measures ANOVA", _step_vte_anova),
    ("statistics: accuracy logistic GEE", _step_accuracy_model),
    ("statistics: VTE around switches", _step_switch_model),
    ("findings scorecard", _step_findings),
    ("figure: measures against the grid axes", _step_grid_figures),
    ("statistics: measures with the grid axes as covariates", _step_grid_fits),
]


# ----------------------------------------------------------------------------------------------
# report.md
# ----------------------------------------------------------------------------------------------

def _header(ds: xr.Dataset, t: pd.DataFrame, source: Path) -> list[str]:
    proto = protocol_of(ds).get("protocol", {})
    name = ds.attrs.get("protocol_name", proto.get("name", "?"))
    counts = t.groupby("group", sort=False)["subject"].nunique()
    algos = t.groupby("group", sort=False)["algorithm"].first() if "algorithm" in t else None
    groups = ", ".join(f"{g} ({algos[g]}) × {n}" if algos is not None and algos[g] != g
                       else f"{g} × {n}" for g, n in counts.items())
    phases = ", ".join(f"{p} ({a}–{b})" for p, a, b in phase_spans(ds))
    lines = [f"# Report: {name}", ""]
    if proto.get("description"):
        lines += [str(proto["description"]).strip(), ""]
    if is_tracked(ds):
        lines += [f"Dataset `{source.name}` · tracked rats imported from "
                  f"`{Path(str(ds.attrs.get('session_file', '?'))).name}` · hcvstr "
                  f"{ds.attrs.get('hcvstr_version', '?')} · created {ds.attrs.get('created', '?')}",
                  f"Groups: {groups} · {ds.sizes['episode']} trials · phases: {phases}", "",
                  f"On tracked rats `vte` is the behavioural VTE call, zIdPhi > "
                  f"{ds.attrs.get('idphi_threshold', 0.25):g} (IdPhi over the first "
                  "choice-point pass, z-scored within each "
                  f"{ds.attrs.get('idphi_z_within', 'subject')}; docs/analysis.md), as 0 / 1 per "
                  "trial: a rat has no internal deliberation count. Every finding that reads "
                  "`vte` reads that call.", ""]
        return lines
    lines += [f"Dataset `{source.name}` · hcvstr {ds.attrs.get('hcvstr_version', '?')} · seed "
              f"{ds.attrs.get('root_seed', '?')} · created {ds.attrs.get('created', '?')}  ",
              f"Groups: {groups} · {ds.sizes['episode']} episodes · phases: {phases}", ""]
    return lines


def _findings_md(card: pd.DataFrame | None) -> list[str]:
    lines = ["## Published findings", ""]
    if card is None or card.empty:
        return lines + ["No finding in `analysis/findings.toml` names this protocol.", ""]
    claims = counted(card)
    n_yes = int((claims["reproduced"] == "yes").sum())
    n_tested = int((claims["reproduced"] != "not tested").sum())
    n_controls = len(card) - len(claims)
    controls = (f" Beside them, {n_controls} control{'s' if n_controls != 1 else ''} (↳: an "
                "ablation or the claim on the model as printed), tested by the same rule and "
                "not counted." if n_controls else "")
    lines += [f"{n_yes} of {n_tested} tested findings reproduced "
              f"({len(claims) - n_tested} not tested). Rule, fixed in advance: the estimate has "
              "the expected sign and p (Holm within a family) < 0.05; for \"no difference\" "
              "findings the TOST equivalence p < 0.05." + controls + " Full table: "
              "[scorecard.csv](scorecard.csv).",
              "", "| finding | contrast | expected | observed [CI] | unit | p | reproduced |",
              "|---|---|---|---|---|---|---|"]
    role = (card["role"].fillna("").astype(str) if "role" in card
            else pd.Series("", index=card.index))
    of = card["of"] if "of" in card else card["id"]
    order = [i for c in claims.index
             for i in [c, *card.index[(role != "claim") & (role != "") & (of == card.at[c, "id"])]]]
    order += [i for i in card.index if i not in order]        # a control whose claim is absent
    notes: dict[str, int] = {}           # each explanation once, numbered in order of use
    for i in order:
        row = card.loc[i]
        if row.reproduced != "not tested":
            obs, why = _observed(row)
        else:
            obs, why = stats.NOT_ESTIMABLE, str(row.note) if str(row.note) else ""
        if why:
            obs += f" (note {notes.setdefault(why, len(notes) + 1)})"
        p = _p(float(row.p_adjusted))[2:] if row.reproduced != "not tested" else "–"
        if role[i] in ("", "claim"):
            name, verdict = row.id, f"**{row.reproduced}**"
        else:
            name, verdict = f"↳ {row.id}", f"{row.reproduced}: *{row.reading}*"
            if len(verdict) > CELL_CHARS:        # a control's long reading: a note
                k = notes.setdefault(f"*{row.reading}*", len(notes) + 1)
                verdict = f"{row.reproduced} (note {k})"
        contrast = str(row.contrast)
        if len(contrast) > CELL_CHARS and "; " in contrast:   # the trial selection: a note
            head, selection = contrast.split("; ", 1)
            k = notes.setdefault(f"{row.id} selects {selection}.", len(notes) + 1)
            contrast = f"{head} (note {k})"
        cells = (name, contrast, row.expected, obs, unit_of_estimate(row), p, verdict)
        lines.append("| " + " | ".join(_cell(c) for c in cells) + " |")
    if notes:
        lines += ["", "Notes:", ""] + [f"{n}. {_cell(why)}" for why, n in notes.items()]
    return lines + [""]


#: The unit of an estimate on a trial-table column: a difference of per-rat means (or SDs, or
#: a mixed model's coefficient) is in the column's own unit.
UNITS = {"vte": "VTE / trial", "vte_count": "VTE / trial", "path_length": "cells",
         "steps": "steps", "correct": "fraction correct", "alley_entries": "entries / trial",
         "sweep_depth_mean": "steps of depth", "certainty_mean": "certainty (0–1)",
         "route_after_block": "fraction of rats", "zidphi": "z", "vte_behav": "fraction of trials"}


def unit_of_estimate(row) -> str:
    """The unit or scale of a scorecard row's estimate, for the findings table.

    A logistic GEE's estimate is a log odds ratio (``"log OR"``); a share of rats choosing a
    route (binomial, Fisher) is a fraction of rats; every other estimate is in the unit of the
    trial-table column its ``measure`` names (:data:`UNITS`; the column's name when unknown).
    """
    if str(getattr(row, "test", "")) == "gee_logit":
        return "log OR"
    column = str(getattr(row, "measure", "")).split()[-1].strip("`") if str(
        getattr(row, "measure", "")).split() else ""
    return UNITS.get(column, column)


#: The longest cell of the findings table: what does not fit goes to a numbered note under it.
CELL_CHARS = 80


def _observed(row) -> tuple[str, str]:
    """A scorecard row's estimate [CI] with a short mark of its caveat, and the caveat in full.

    ``("0.48 [0.287, 0.673], refit: cluster-robust OLS", "mixed model degenerate: …")``; a
    row without an estimate is ``"not estimable"``. The table shows the mark, the caveat goes
    to a numbered note under it, so that a cell stays short and each explanation is written
    once.
    """
    est, lo, hi = (float(getattr(row, k)) for k in ("estimate", "ci_low", "ci_high"))
    caveat = stats.caveats(row.note)
    if not np.isfinite(est):
        return stats.NOT_ESTIMABLE, caveat or str(row.note) or ""
    # the unit or scale (a logistic GEE's log odds ratio) is the table's unit column
    text = _fmt(est)
    if np.isfinite(lo) and np.isfinite(hi):
        text += f" [{_fmt(lo)}, {_fmt(hi)}]"
    if not caveat:
        return text, ""
    mark = ("refit: cluster-robust OLS" if "refitted as OLS" in caveat
            else re.split(r"[:;(]", caveat)[0].strip()[:40])
    return f"{text}, {mark}", caveat


def _reading_md(ds: xr.Dataset, t: pd.DataFrame, r: _Report, found: list[Anomaly]) -> list[str]:
    """The "Reading this report" section.

    Units, the one rule for degrees of freedom, the criterion's definition, and numbers that
    look contradictory explained from this run's data.
    """
    titles = " ".join(title for title, _, _ in r.tables)
    lines = ["## Reading this report", ""]
    lines.append(
        "**Units.** Every estimate is in the unit of its measure (the findings table's *unit* "
        "column): VTE decisions per trial, path length in cells, accuracy as a fraction of "
        "trials correct, sweep depth in steps; a logistic GEE's estimate is a log odds ratio "
        "(0: no difference; the accuracy table gives exp of it, the odds ratio). A difference "
        "is one of per-rat means unless the test is a model fitted on trials (mixed model, "
        "GEE).")
    lines += ["", (
        "**Degrees of freedom, one rule for every test.** A test has the degrees of freedom of "
        "the units its comparison varies over. Comparisons between rats (Welch, paired, TOST, "
        "binomial, Fisher, the repeated-measures ANOVA of rat means, the GEE's sandwich, "
        "t on n_rats − p) count rats. The linear mixed models follow the between–within rule "
        "(SAS `DDFM=BETWITHIN`): a term constant within every rat (group) is tested on "
        "n_rats − p_between df; a term that varies within rats (pre vs post discovery, before "
        "vs after a switch, and their interaction with group) on n_trials − n_rats − p_within "
        "df, so thousands: the random intercept takes out each rat's level and the contrast is "
        "estimated within rats. That rule assumes the contrast is the same in every rat (no "
        "random slope); the repeated-measures ANOVA on rat means is the rat-level check of the "
        "pre–post contrast."
        if "mixed model" in titles else
        "**Degrees of freedom.** Every test here compares rats and counts rats in its degrees "
        "of freedom (Welch–Satterthwaite; n_rats − p for the GEE).")]
    c = _criterion_of(ds, t)
    lines += ["", f"**{c.name.capitalize()}**: {c.definition}."]
    lines += _contradictions(ds, t, c, found)
    return lines + [""]


def _contradictions(ds, t, c: _Criterion, found: list[Anomaly]) -> list[str]:
    """Why a group can meet the criterion in its first block and never learn (a warning).

    With this run's numbers: the first block against the blocks after it.
    """
    flagged = list(dict.fromkeys(a.group for a in found if a.kind in ("never_learned",
                                                                        "at_chance")))
    if not flagged or "block" not in t:
        return []
    crit = _criterion_table(ds, t, c)
    first = crit[crit["block"] == 0]
    out = []
    for g in flagged:
        mine = first[first["group"] == g]
        if mine.empty or mine["censored"].all():
            continue
        d = t[t["group"] == g]
        in_first = d.loc[d["block"] == 0, c.measure].astype(float).mean()
        after = d.loc[d["block"] > 0, c.measure].astype(float).mean()
        blocks = d.groupby("subject")["n_blocks"].first().mean()
        others = (t[t["group"] != g].groupby(["group", "subject"], sort=False)["n_blocks"]
                  .first().groupby(level=0, sort=False).mean())
        than = (" (" + ", ".join(f"{o}: {v:.1f}" for o, v in others.items()) + ")"
                if len(others) else "")
        if c.measure == "correct":
            how = (f"{in_first:.0%} of its first-block {c.unit}s were correct, {after:.0%} of "
                   "those after the first goal switch")
            back = _share_at_previous_goal(d)
            if np.isfinite(back):
                how += (f", and after it {back:.0%} of its choices went to the previous block's "
                        "goal")
        else:
            how = (f"its mean path was {in_first:.3g} cells in the first block and "
                   f"{after:.3g} after the first goal switch")
        out += ["", (
            f"**{g}: {c.name} and \"never learned\" together.** {g} meets the criterion in "
            f"its first reward block after {mine['episodes_to_criterion'].mean():.1f} "
            f"{c.unit}s (mean over rats) and is still flagged under Warnings: the criterion "
            "counts the first block only, the warning reads the last 20 % of each phase. "
            f"Here {how}; its rats worked through {blocks:.1f} reward blocks each{than}. A "
            "rat that learns its first goal and then keeps returning to it after the goal "
            "moves shows both.")]
    return out


def _share_at_previous_goal(d: pd.DataFrame) -> float:
    """Share of the trials after each rat's first block that chose the previous block's goal.

    Perseveration; NaN without a ``choice`` column or a second block.
    """
    if "choice" not in d or not (d["block"] > 0).any():
        return float("nan")
    d = d.sort_values(["subject", "episode"])
    goals = d.groupby(["subject", "block"])["goal"].first()
    prev = goals.groupby(level=0).shift()
    later = d[d["block"] > 0]
    before = pd.MultiIndex.from_arrays([later["subject"], later["block"]])
    return float((later["choice"].to_numpy() == prev.reindex(before).to_numpy()).mean())


def _warnings_md(found: list[Anomaly]) -> list[str]:
    """The "Warnings" section: each anomaly in words (:func:`find_anomalies`)."""
    if not found:
        return []
    return (["## Warnings", ""] + [f"- {a.message}." for a in found]
            + ["", "Rules: `docs/analysis.md` (anomalies).", ""])


def _markdown(ds: xr.Dataset, t: pd.DataFrame, r: _Report, source: Path) -> str:
    found = find_anomalies(ds)
    lines = (_header(ds, t, source) + _warnings_md(found) + _findings_md(r.card)
             + _reading_md(ds, t, r, found))
    lines += ["## Figures", ""]
    for title, png, caption in r.figures:
        pdf = png[:-4] + ".pdf"
        lines += [f"**{title}.** {caption} ([PDF]({pdf}))", "", f"![{title}]({png})", ""]
    lines += ["## Statistics", ""]
    for title, csv, summary in r.tables:
        lines.append(f"- [{title}]({csv})" + (f": {summary}" if summary else ""))
    lines.append("")
    if r.skipped or r.errors:
        lines += ["## Not in this report", ""]
        lines += [f"- **{step}** — {msg}" for step, msg in r.skipped]
        lines += [f"- **{step}** — failed: {msg}" for step, msg in r.errors]
        lines.append("")
    lines += ["Measures, statistics and formulas: `docs/analysis.md`.", ""]
    return "\n".join(lines)


@dataclass(frozen=True)
class ReportResult:
    """What :func:`write_report` wrote, and the steps it skipped or that failed.

    Attributes
    ----------
    path : Path
        ``report.md``.
    skipped : tuple of (str, str)
        ``(step, reason)`` of each step whose data the dataset lacks (a
        :class:`~hcvstr.analysis.data.MissingData`), in step order.
    failed : tuple of (str, str)
        ``(step, "ErrorType: message")`` of each step that raised (traceback in
        ``errors.log``), in step order.
    step_cpu_s : tuple of (str, float)
        ``(step, CPU seconds)`` of every step, in step order (the process that ran it).
    """

    path: Path
    skipped: tuple[tuple[str, str], ...] = ()
    failed: tuple[tuple[str, str], ...] = ()
    step_cpu_s: tuple[tuple[str, float], ...] = ()


@dataclass
class _StepResult:
    """What one step made, for the parent process to merge in step order."""

    index: int
    status: str                       # "ok", "skipped" or "failed"
    made: str                         # the output's path, or why it was skipped / failed
    trace: str
    figures: list[tuple[str, str, str]]
    tables: list[tuple[str, str, str]]
    card: pd.DataFrame | None
    cpu_s: float


def _run_step(i: int, ds: xr.Dataset, t: pd.DataFrame, out: Path) -> _StepResult:
    """Run step ``i`` of :data:`_STEPS` into its own :class:`_Report` (here or in a worker)."""
    step = _STEPS[i][1]
    r = _Report(out)
    c0 = time.process_time()
    try:
        made, status, trace = step(ds, t, r), "ok", ""
    except MissingData as err:
        made, status, trace = str(err), "skipped", ""
    except Exception as err:  # one broken step must not lose the rest of the report
        made, status, trace = f"{type(err).__name__}: {err}", "failed", traceback.format_exc()
    return _StepResult(i, status, made, trace, r.figures, r.tables, r.card,
                       time.process_time() - c0)


#: The dataset, trial table and report directory the forked workers read (set before the fork).
_SHARED: tuple | None = None


def _run_shared(i: int) -> _StepResult:
    ds, t, out = _SHARED
    return _run_step(i, ds, t, out)


#: The steps in the order the workers take them: the longest first, so that two processes
#: finish together (the mixed model's REML fit; the trial table's CSV of 60 000 rows in
#: huang2024; the scorecard's models; the sweep and learning figures bootstrap every episode;
#: the logistic GEE, 0.5 s since its sandwich is solved in Woodbury form).
_LONGEST_FIRST = ("statistics: VTE mixed model", "table: trials", "findings scorecard",
                  "figure: sweep depth and certainty", "figure: learning curves",
                  "figure: behavioural VTE (zIdPhi)", "figure: theta sweep", "figure: accuracy",
                  "statistics: accuracy logistic GEE", "statistics: VTE around switches")


def _order() -> list[int]:
    names = [n for n, _ in _STEPS]
    first = [names.index(n) for n in _LONGEST_FIRST if n in names]
    return first + [i for i in range(len(_STEPS)) if i not in first]


def _fork_context():
    """The ``fork`` start method where there is one (workers inherit the loaded data)."""
    import multiprocessing

    if "fork" not in multiprocessing.get_all_start_methods():
        return None
    return multiprocessing.get_context("fork")


def _results(ds: xr.Dataset, t: pd.DataFrame, out: Path, jobs: int) -> Iterator[_StepResult]:
    """Each step's result as it finishes: in this process, or in ``jobs`` forked workers."""
    global _SHARED
    ctx = _fork_context() if jobs > 1 else None
    if ctx is None:
        for i in range(len(_STEPS)):
            yield _run_step(i, ds, t, out)
        return
    from concurrent.futures import ProcessPoolExecutor, as_completed

    _SHARED = (ds, t, out)
    figures.warm_up()             # once here, not once per worker
    try:
        with ProcessPoolExecutor(max_workers=min(jobs, len(_STEPS)), mp_context=ctx) as pool:
            futures = [pool.submit(_run_shared, i) for i in _order()]
            for f in as_completed(futures):
                yield f.result()
    finally:
        _SHARED = None


def write_report(dataset_path: str | Path, out_dir: str | Path, *,
                 progress: Callable[[str], object] = print, jobs: int = 1,
                 dataset: xr.Dataset | None = None,
                 trials: pd.DataFrame | None = None) -> ReportResult:
    """Write the figures, statistics, findings scorecard and ``report.md`` of one run.

    Parameters
    ----------
    dataset_path : str or Path
        The netCDF dataset written by ``hcvstr run``.
    out_dir : str or Path
        The report directory (created; files in it are overwritten).
    progress : callable, default=print
        Called with one line per step (in the order the steps finish).
    jobs : int, default=1
        Processes for the steps: with more than one, the steps run in that many forked worker
        processes (where the platform can fork), the longest first. The files written are the
        same either way.
    dataset, trials : optional
        The dataset of ``dataset_path`` already opened with
        :func:`~hcvstr.analysis.data.open_result`, and its
        :func:`~hcvstr.analysis.measures.trial_table` (made here when not given).

    Returns
    -------
    ReportResult
        The path of ``report.md``, the skipped and failed steps, and the CPU time of each step.

    Raises
    ------
    ConfigError
        When ``dataset_path`` is missing, not netCDF, or not an hcvstr dataset.

    Examples
    --------
    >>> write_report("result.nc", "report", jobs=2).path  # doctest: +SKIP
    PosixPath('report/report.md')
    """
    source = Path(dataset_path)
    ds = open_result(source) if dataset is None else dataset
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    started = time.perf_counter()
    progress(f"analyze {source} -> {out}/")
    t = trial_table(ds) if trials is None else trials
    n = len(_STEPS)
    done: dict[int, _StepResult] = {}
    for res in _results(ds, t, out, jobs):        # in completion order (workers finish apart)
        done[res.index] = res
        name = _STEPS[res.index][0]
        tag = {"ok": "", "skipped": "skipped — ", "failed": "FAILED — "}[res.status]
        progress(f"[{len(done):2d}/{n} done] {name}: {tag}{res.made}")
    r = _Report(out)
    for i in range(n):
        res, name = done[i], _STEPS[i][0]
        r.figures += res.figures
        r.tables += res.tables
        if res.card is not None:
            r.card = res.card
        if res.status == "skipped":
            r.skipped.append((name, res.made))
        elif res.status == "failed":
            r.errors.append((name, res.made))
            with (out / "errors.log").open("a", encoding="utf-8") as log:
                log.write(f"--- {name}\n{res.trace}\n")
    path = out / "report.md"
    path.write_text(_markdown(ds, t, r, source), encoding="utf-8")
    progress(f"wrote {path} ({len(r.figures)} figures, {len(r.tables)} tables, "
             f"{len(r.skipped)} skipped) in {time.perf_counter() - started:.1f} s")
    return ReportResult(path, tuple(r.skipped), tuple(r.errors),
                        tuple((_STEPS[i][0], round(done[i].cpu_s, 3)) for i in range(n)))
