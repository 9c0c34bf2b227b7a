"""The tables of ``docs/reproduction.md`` and each paper's ``summary.md``, from a reproduction.

Everything here is rendered from the files :func:`hcvstr.studies.runner.reproduce` writes into
``<reproduction>/<paper>/`` — ``run.json``, ``scorecard.csv``, ``extra_checks.csv``,
``path_lengths.csv`` and ``figures/`` — never from the datasets, so the document can be
regenerated from a committed reproduction::

    python -m hcvstr.studies.reproduction_tables                      # rewrite docs/reproduction.md
    python -m hcvstr.studies.reproduction_tables --check              # exit 1 if it is out of date
    python -m hcvstr.studies.reproduction_tables --reproduction DIR --doc PATH

``docs/reproduction.md`` holds the generated parts between marker lines
``<!-- BEGIN GENERATED: key -->`` and ``<!-- END GENERATED: key -->`` (keys:
:data:`SECTION_KEYS`); the text outside them is prose and is left alone.

Examples
--------
>>> sections = render_sections("reproduction", link_base="docs")  # doctest: +SKIP
>>> print(sections["table3"])  # doctest: +SKIP
"""

from __future__ import annotations

# basic
import argparse
import json
import math
import os
import re
import sys
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

# framework
import pandas as pd

# hcvstr
from hcvstr import ConfigError

__all__ = [
    "EXPERIMENTS",
    "SECTION_KEYS",
    "Experiment",
    "Reproduction",
    "load_reproduction",
    "experiment_verdict",
    "control_summary",
    "render_experiment",
    "render_path_table",
    "render_timing",
    "render_overview",
    "render_sections",
    "render_summary",
    "update_document",
    "main",
]


@dataclass(frozen=True)
class Experiment:
    """One experiment of a paper: its protocol, what the paper reports, the findings testing it."""

    key: str
    paper: str
    protocol: str
    title: str
    reports: str
    findings: tuple[str, ...]


#: The experiments, in the papers' order, with the finding ids (``analysis/findings.toml``)
#: that test them; extra checks (``extra_checks.csv``) join by ``experiment`` = ``key``.
EXPERIMENTS: tuple[Experiment, ...] = (
    Experiment("fig10-11", "huang2024", "tmaze_sweep_vs_nosweep",
               "T-maze with and without forward sweeps (§4.2.1, Figs. 10–11)",
               "After about 20 episodes the sweeping agent's path length has fallen and stays "
               "low; without sweeps it still fluctuates. Curves only, no numbers or tests.",
               ("huang2024-fig10-path-shorter-with-sweeps",
                "huang2024-fig11-path-steadier-with-sweeps")),
    Experiment("fig12", "huang2024", "tmaze_reversal",
               "T-maze with a goal switch halfway (§4.2.2, Fig. 12)",
               "While goal 1 is learned certainty rises and sweep length falls; at the switch "
               "certainty drops and sweep length rises, then both recover. Curves only.",
               ("huang2024-fig12-depth-falls", "huang2024-fig12-certainty-rises",
                "huang2024-fig12-depth-rises-after-switch",
                "huang2024-fig12-certainty-drops-after-switch", "vte-falls-with-learning",
                "vte-rises-after-switch")),
    Experiment("table3", "huang2024", "huang2024_static",
               "Static obstacle maze (§4.3.1, Table 3, Figs. 14–17)",
               "Mean path length over 10 runs after 1500 episodes: 78.26 for the model, above "
               "88 for SARSA and Dyna-Q (the rest of Table 3 is lost). The model converges "
               "faster and fluctuates less (Fig. 15); its sweep length falls and its certainty "
               "rises over training (Figs. 16–17).",
               ("huang2024-static-final-path-vs-sarsa", "huang2024-static-final-path-vs-dyna-q",
                "huang2024-static-depth-falls", "huang2024-static-certainty-rises")),
    Experiment("table4", "huang2024", "huang2024_dynamic",
               "Maze with three moving obstacles (§4.3.2, Table 4, Figs. 18–22)",
               "The model's path is shorter and steadier than SARSA's and Dyna-Q's (Table 4; "
               "its values are lost); its sweeps are longer and its certainty noisier than in "
               "the static maze (Figs. 21–22).",
               ("huang2024-dynamic-final-path-vs-sarsa",
                "huang2024-dynamic-final-path-vs-dyna-q")),
    Experiment("bett-sr", "bett2012", "bett2012_spatial_reversal",
               "Serial spatial reversal, sham vs hippocampal lesion",
               "Abstract only (no numbers retrieved): lesions impair choice accuracy; sham rats "
               "make more VTE before finding the reward than after, lesioned rats do not.",
               ("bett2012-sr-sham-vte-pre-gt-post", "bett2012-sr-lesion-vte-pre-eq-post",
                "bett2012-sr-vte-group-x-discovery", "bett2012-sr-lesion-less-accurate")),
    Experiment("bett-vd", "bett2012", "bett2012_visual_discrimination",
               "Visual (cue-guided) discrimination, two then three choices",
               "Abstract only: the lesion has no effect on acquisition or on VTE; adding a "
               "choice raises VTE and lowers accuracy in both groups.",
               ("bett2012-vd-acquisition-equal", "bett2012-vd-vte-equal",
                "bett2012-vd-third-choice-vte-sham", "bett2012-vd-third-choice-vte-lesion",
                "bett2012-vd-third-choice-accuracy-sham",
                "bett2012-vd-third-choice-accuracy-lesion")),
    Experiment("tolman-latent", "tolman1930", "tolman1930_latent_learning",
               "Latent learning in a maze with blind alleys, sham vs hippocampal lesion",
               "Tolman & Honzik (1930b): rats rewarded from day 1 made gradually fewer "
               "blind-alley errors over about ten days; rats rewarded from day 11 made, from "
               "day 12, as few errors as they (fewer, in the figure); never-rewarded rats kept "
               "making many. Curves only (Tolman 1948, Fig. 4). Lesion: our prediction (a "
               "model-free rat shows no latent learning).",
               ("tolman1930-latent-sham-drops-to-rewarded",
                "tolman1930-latent-sham-faster-than-first-learning",
                "tolman1930-latent-sham-below-never-rewarded",
                "tolman1930-latent-lesion-no-drop",
                "tolman1930-latent-lesion-learns-as-first-group")),
    Experiment("tolman-detour", "tolman1930", "tolman1930_detour",
               "Detours around a block on path 1 (A) or on the shared stretch (B)",
               "Tolman & Honzik (1930a): blocked at A, rats went back and took path 2; blocked "
               "at B, on the stretch paths 1 and 2 share, 9 of 10 rats went back and took path "
               "3. Lesion: our prediction (no detour without the map).",
               ("tolman1930-detour-block-a-path-2", "tolman1930-detour-block-b-path-3",
                "tolman1930-detour-block-a-lesion", "tolman1930-detour-block-b-lesion")),
)

#: What the paper says, per finding or extra check (default: the finding's claim).
PAPER_SAYS: dict[str, str] = {
    "huang2024-fig10-path-shorter-with-sweeps": "path length falls after ~20 episodes with "
                                                "sweeps (Fig. 10)",
    "huang2024-fig11-path-steadier-with-sweeps": "without sweeps it still fluctuates after "
                                                 "episode 20 (Fig. 11)",
    "huang2024-fig12-depth-falls": "sweep length falls while goal 1 is learned",
    "huang2024-fig12-certainty-rises": "certainty rises while goal 1 is learned",
    "huang2024-fig12-depth-rises-after-switch": "sweep length rises at the switch",
    "huang2024-fig12-certainty-drops-after-switch": "certainty drops at the switch",
    "vte-falls-with-learning": "rats: VTE falls with learning (Blumenthal 2011, Redish 2016); "
                               "the paper's Fig. 12 by analogy",
    "vte-rises-after-switch": "rats: VTE returns after a reward switch (Blumenthal 2011, "
                              "Mugan 2024)",
    "huang2024-fig12-depth-recovers": "after the switch sweep length falls again",
    "huang2024-fig12-certainty-recovers": "after the switch certainty recovers",
    "huang2024-static-final-path-vs-sarsa": "78.26 (model) vs > 88 (SARSA), Table 3",
    "huang2024-static-final-path-vs-dyna-q": "78.26 (model) vs > 88 (Dyna-Q), Table 3",
    "huang2024-static-depth-falls": "sweep length falls over training (Fig. 16)",
    "huang2024-static-certainty-rises": "certainty rises over training (Fig. 17)",
    "huang2024-static-converges-faster-vs-sarsa": "converges faster than SARSA (Fig. 15)",
    "huang2024-static-converges-faster-vs-dyna-q": "converges faster than Dyna-Q (Fig. 15)",
    "huang2024-static-steadier-vs-sarsa": "fluctuates less than SARSA (Fig. 15)",
    "huang2024-static-steadier-vs-dyna-q": "fluctuates less than Dyna-Q (Fig. 15)",
    "huang2024-dynamic-final-path-vs-sarsa": "shorter than SARSA (Table 4, values lost)",
    "huang2024-dynamic-final-path-vs-dyna-q": "shorter than Dyna-Q (Table 4, values lost)",
    "huang2024-dynamic-steadier-vs-sarsa": "steadier than SARSA (Table 4)",
    "huang2024-dynamic-steadier-vs-dyna-q": "steadier than Dyna-Q (Table 4)",
    "huang2024-dynamic-sweeps-longer": "sweeps longer than in the static maze (Fig. 21)",
    "huang2024-dynamic-certainty-noisier": "certainty noisier than in the static maze "
                                           "(Fig. 22)",
    "tolman1930-latent-sham-drops-to-rewarded": "HNR-R as few errors as HR from day 12",
    "tolman1930-latent-sham-faster-than-first-learning": "HNR-R dropped in 1–2 days; HR took "
                                                         "about 10",
    "tolman1930-latent-sham-below-never-rewarded": "HNR-R below HNR from day 12",
    "tolman1930-latent-lesion-no-drop": "prediction: no drop without the map",
    "tolman1930-latent-lesion-learns-as-first-group": "prediction: learns after reward onset "
                                                      "as the rewarded group did",
    "tolman1930-detour-block-a-path-2": "block A: rats took path 2",
    "tolman1930-detour-block-b-path-3": "block B: 9 of 10 rats took path 3",
    "tolman1930-detour-block-a-lesion": "prediction: lesioned rats take path 2 less often",
    "tolman1930-detour-block-b-lesion": "prediction: lesioned rats take path 3 less often",
}

#: What the paper reports in Tables 3 and 4, per agent (group name).
PAPER_PATHS: dict[str, dict[str, str]] = {
    "huang2024_static": {"sarsa": "> 88", "dyna-q": "> 88", "vte-no-certainty": "lost",
                         "vte-dyna-q": "78.26", "vte-dyna-q-printed": "78.26 (its model)",
                         "gated-dyna-q": "– (ablation)", "gated-no-sweep": "– (ablation)"},
    "huang2024_dynamic": {"sarsa": "lost", "dyna-q": "lost", "vte-no-certainty": "lost",
                          "vte-dyna-q": "lost (the shortest)",
                          "vte-dyna-q-printed": "lost (its model)",
                          "gated-dyna-q": "– (ablation)", "gated-no-sweep": "– (ablation)"},
}

_CONTROL_WORD = {"ablation": "ablation", "variant": "as printed"}

_TESTS = {"welch": "Welch", "paired_t": "paired t", "mixedlm": "mixed model",
          "gee_logit": "logistic GEE", "tost_ind": "TOST (Welch)",
          "tost_paired": "TOST (paired)", "binomial": "exact binomial vs chance",
          "fisher": "Fisher exact"}

#: Keys of the generated sections of ``docs/reproduction.md``.
SECTION_KEYS = ("overview", "timing", *[e.key for e in EXPERIMENTS], "table3-paths",
                "table4-paths")

DEFAULT_DOC = Path(__file__).resolve().parents[2] / "docs" / "reproduction.md"
DEFAULT_REPRODUCTION = Path(__file__).resolve().parents[2] / "reproduction"


# ----------------------------------------------------------------------------------------------
# Loading
# ----------------------------------------------------------------------------------------------

@dataclass
class Reproduction:
    """One paper's reproduction outputs (``<reproduction>/<paper>/``)."""

    dir: Path
    meta: dict[str, Any]
    scorecard: pd.DataFrame
    checks: pd.DataFrame
    paths: pd.DataFrame

    @property
    def paper(self) -> str:
        """The paper's name (``huang2024``, ``bett2012``)."""
        return str(self.meta.get("paper", self.dir.name))

    def run(self, protocol: str) -> dict[str, Any]:
        """The ``run.json`` entry of one protocol (empty if it was not run)."""
        return next((r for r in self.meta.get("protocols", []) if r["protocol"] == protocol),
                    {})


def _csv(path: Path) -> pd.DataFrame:
    if not path.is_file():
        return pd.DataFrame()
    return pd.read_csv(path, keep_default_na=False, na_values=["", "nan", "NaN"])


def load_reproduction(paper_dir: str | Path) -> Reproduction:
    """Read one paper's reproduction outputs.

    Raises
    ------
    ConfigError
        When ``run.json`` is missing or not JSON (the directory is not a reproduction).
    """
    d = Path(paper_dir)
    try:
        meta = json.loads((d / "run.json").read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ConfigError(f"{d}: no run.json; expected the output of `hcvstr reproduce` "
                          "(e.g. reproduction/huang2024)") from None
    except json.JSONDecodeError as err:
        raise ConfigError(f"{d / 'run.json'}: not valid JSON ({err})") from None
    return Reproduction(d, meta, _csv(d / "scorecard.csv"), _csv(d / "extra_checks.csv"),
                        _csv(d / "path_lengths.csv"))


def _load_all(reproduction_dir: str | Path) -> dict[str, Reproduction]:
    root = Path(reproduction_dir)
    order = list(dict.fromkeys(e.paper for e in EXPERIMENTS))
    found = sorted(root.glob("*/run.json"),
                   key=lambda p: (order.index(p.parent.name) if p.parent.name in order
                                  else len(order), p.parent.name))
    reps = {p.parent.name: load_reproduction(p.parent) for p in found}
    # a paper's reproduction says which paper it is; other studies beside them (the seeds
    # study's reproduction/seeds/) keep run.json files of their own kind
    reps = {name: rep for name, rep in reps.items() if "paper" in rep.meta}
    if not reps:
        raise ConfigError(f"{root}: no reproduction found (expected <paper>/run.json written "
                          "by `hcvstr reproduce all -o DIR`)")
    return reps


# ----------------------------------------------------------------------------------------------
# Formatting
# ----------------------------------------------------------------------------------------------

def _finite(v: Any) -> bool:
    try:
        return math.isfinite(float(v))
    except (TypeError, ValueError):
        return False


def _num(v: Any) -> str:
    """A number for a table: 1 decimal ≥ 100, 2 decimals ≥ 1, else 3 significant digits."""
    if not _finite(v):
        return "–"
    v = float(v)
    a = abs(v)
    text = (f"{v:.1f}" if a >= 100 else f"{v:.2f}" if a >= 1 else f"{v:.3g}" if a > 0
            else "0")
    return text.replace("-", "−")


def _df(v: Any) -> str:
    """Degrees of freedom: an integer as such, else one decimal."""
    v = float(v)
    return str(round(v)) if abs(v - round(v)) < 1e-6 else f"{v:.1f}"


def _p(v: Any) -> str:
    if not _finite(v):
        return "–"
    return "< 0.001" if float(v) < 0.001 else f"{float(v):.3f}"


def _cell(text: Any) -> str:
    return str(text).replace("|", "\\|").replace("\n", " ")


def _table(header: Sequence[str], rows: Sequence[Sequence[Any]]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(_cell(c) for c in row) + " |" for row in rows]
    return "\n".join(lines)


def _link(rep: Reproduction, rel: str, link_base: Path | None) -> str:
    """``rel`` (relative to the paper directory) as seen from ``link_base``."""
    target = rep.dir / rel
    if link_base is None:
        return rel
    return Path(os.path.relpath(target.resolve(), Path(link_base).resolve())).as_posix()


def _side(row: Mapping[str, Any], prefix: str) -> str:
    label = row.get(f"{prefix}_label", "")
    if not _finite(row.get(f"{prefix}_mean")):
        return "–"
    sd = f" ± {_num(row[f'{prefix}_sd'])}" if _finite(row.get(f"{prefix}_sd")) else ""
    n = row.get(f"{prefix}_n")
    n = f" (n = {int(float(n))})" if _finite(n) else ""
    return f"{label}: {_num(row[f'{prefix}_mean'])}{sd}{n}"


def _test(row: Mapping[str, Any]) -> str:
    if row.get("reproduced") == "not tested":
        return "not tested"
    name = _TESTS.get(str(row.get("test", "")), str(row.get("test", "")))
    if row.get("test") == "mixedlm" and "refitted as OLS" in str(row.get("note", "")):
        name = "cluster-robust OLS (mixed model degenerate)"
    if str(row.get("test", "")).startswith("tost") and _finite(row.get("margin")):
        name += f", margin ±{_num(row['margin'])}"
    stat = ""
    if row.get("test") == "binomial" and _finite(row.get("statistic")):
        stat = f": {int(float(row['statistic']))} of {int(float(row['df']))} rats"
    elif row.get("test") == "fisher":
        stat = ""
    elif _finite(row.get("statistic")):
        df = f"({_df(row['df'])})" if _finite(row.get("df")) else ""
        stat = f": t{df} = {_num(row['statistic'])}"
    p_adj, p = row.get("p_adjusted"), row.get("p")
    holm = bool(row.get("family")) or "Holm" in str(row.get("rule", ""))
    ptxt = f"p{'_Holm' if holm else ''} = {_p(p_adj if _finite(p_adj) else p)}"
    return f"{name}{stat}, {ptxt}".replace("= <", "<")


def _estimate(row: Mapping[str, Any]) -> str:
    if row.get("reproduced") == "not tested":
        return _cell(row.get("note", ""))
    level = row.get("ci_level")
    level = f"{float(level):.0%} CI " if _finite(level) else "CI "
    text = (f"{_num(row.get('estimate'))} [{level}{_num(row.get('ci_low'))}, "
            f"{_num(row.get('ci_high'))}]")
    if row.get("test") == "gee_logit":
        text = f"log OR {text}" + (f"; OR {_num(row['effect_size'])}"
                                   if _finite(row.get("effect_size")) else "")
    if "separation" in str(row.get("note", "")):
        text += " — not estimable: quasi-complete separation (a side with every trial correct)"
    return text


def _role(row: Mapping[str, Any]) -> str:
    """A row's role: ``claim`` (also a row of a table written before controls existed)."""
    role = row.get("role")
    return str(role) if isinstance(role, str) and role else "claim"


def _with_controls(claims: Sequence[dict[str, Any]], controls: Sequence[dict[str, Any]]
                   ) -> list[dict[str, Any]]:
    """Each claim followed by its controls (the rows whose ``of`` is its id)."""
    out = []
    for c in claims:
        out.append(c)
        out += [r for r in controls if r.get("of") == c["id"]]
    return out


def _rows_of(rep: Reproduction, exp: Experiment) -> list[dict[str, Any]]:
    """The experiment's rows: each claim, then its ablations and variants (not counted)."""
    rows = []
    if len(rep.scorecard):
        card = rep.scorecard.set_index("id", drop=False)
        claims = [dict(card.loc[fid]) | {"source": "finding"} for fid in exp.findings
                  if fid in card.index]
        controls = [r | {"source": "finding"} for r in rep.scorecard.to_dict("records")
                    if _role(r) != "claim" and r.get("of") in exp.findings]
        rows += _with_controls(claims, controls)
    if len(rep.checks):
        mine = [r | {"source": "extra"}
                for r in rep.checks[rep.checks["experiment"] == exp.key].to_dict("records")]
        rows += _with_controls([r for r in mine if _role(r) == "claim"],
                               [r for r in mine if _role(r) != "claim"])
    return rows


def experiment_verdict(rows: Sequence[Mapping[str, Any]]) -> str:
    """``reproduced`` (every tested claim yes), ``not reproduced`` (none), else ``partly (k of n)``.

    ``not run`` without rows, ``not tested`` when no claim could be tested. Ablations and
    variants (``role``) are not counted.
    """
    rows = [r for r in rows if _role(r) == "claim"]
    if not rows:
        return "not run"
    tested = [r for r in rows if r.get("reproduced") in ("yes", "no")]
    if not tested:
        return "not tested"
    k = sum(r["reproduced"] == "yes" for r in tested)
    if k == len(tested):
        return "reproduced"
    if k == 0:
        return "not reproduced"
    return f"partly ({k} of {len(tested)})"


# ----------------------------------------------------------------------------------------------
# Sections
# ----------------------------------------------------------------------------------------------

def render_experiment(rep: Reproduction, exp: Experiment, link_base: Path | None = None,
                      *, images: bool = True) -> str:
    """One experiment: the paper's report, a row per finding or check, the figures, a verdict.

    Parameters
    ----------
    rep : Reproduction
        The paper's reproduction.
    exp : Experiment
        One of :data:`EXPERIMENTS`.
    link_base : Path, optional
        Directory the links are relative to (default: the paper's directory).
    images : bool, default=True
        Embed the figures (else link them).
    """
    rows = _rows_of(rep, exp)
    run = rep.run(exp.protocol)
    lines = [f"**Paper.** {exp.reports}", ""]
    if run:
        groups = ", ".join(run["groups"])
        lines += [f"**Run.** `protocols/{exp.protocol}.toml`: {groups} × {run['subjects']} rats, "
                  f"{run['episodes']} episodes, seed {run['seed']}"
                  + (f" (episodes × {run['episodes_scale']:g})"
                     if float(run.get("episodes_scale", 1)) != 1 else "") + ".", ""]
    if not rows:
        return "\n".join(lines + ["Not run in this reproduction.", ""])
    body = []
    for r in rows:
        mark = "" if r["source"] == "finding" else " †"
        role = _role(r)
        what = f"`{r['id']}`{mark}<br>{r.get('per_rat_value', '')}; {r.get('contrast', '')}"
        if role == "claim":
            says = PAPER_SAYS.get(r["id"], str(r.get("claim", "")))
            verdict = f"**{r.get('reproduced', '')}**"
        else:
            what = f"↳ {_CONTROL_WORD[role]}: {what}"
            says = (f"ablation of `{r.get('of', '')}`: the model against a rat with the "
                    f"{r.get('component', '')}" if role == "ablation"
                    else f"`{r.get('of', '')}` for {r.get('component', '')}")
            verdict = f"{r.get('reproduced', '')}: *{r.get('reading', '')}*"
        body.append((what, says, f"{_side(r, 'first')}<br>{_side(r, 'second')}",
                     _estimate(r), _test(r), verdict))
    lines.append(_table(("finding", "paper", "hcvstr: mean ± SD over rats",
                         "estimate (first − second) [CI]", "test", "verdict"), body))
    lines.append("")
    if any(_role(r) != "claim" for r in rows):
        lines += ["↳ a control of the claim above it, tested by the same rule and **not "
                  "counted** in the verdict: an *ablation* tests the model against a group "
                  "that keeps one candidate cause (its component; \"carried by\" it when the "
                  "claim holds but not against that group), *as printed* the same claim for "
                  "the paper's model with every literal reading (`vte-dyna-q-printed`).", ""]
    if any(r["source"] == "extra" for r in rows):
        lines += ["† a claim of the paper not in `analysis/findings.toml`; tested by "
                  "`hcvstr.studies.huang2024.extra_checks` with the scorecard's rule on per-rat "
                  "values (Welch between agents or mazes, Holm within each pair; paired t "
                  "within rats).", ""]
    figs = run.get("figures", []) if run else []
    if figs:
        if images:
            for f in figs:
                lines += [f"![{f['caption']}]({_link(rep, f['path'], link_base)})", "",
                          f"*{f['caption']}.*", ""]
        else:
            lines += ["Figures: " + ", ".join(f"[{f['caption']}]"
                                              f"({_link(rep, f['path'], link_base)})"
                                              for f in figs), ""]
    lines += [f"**Scorecard verdict: {experiment_verdict(rows)}.**", ""]
    return "\n".join(lines)


def render_path_table(rep: Reproduction, protocol: str) -> str:
    """Table 3 or 4 in the paper's form: final path length per agent, and more."""
    if not len(rep.paths) or protocol not in set(rep.paths["protocol"]):
        return "Not run in this reproduction.\n"
    t = rep.paths[rep.paths["protocol"] == protocol]
    paper = PAPER_PATHS.get(protocol, {})
    first = t.iloc[0]
    w, n_ep = int(first["final_episodes"]), int(first["n_episodes"])
    body = []
    for r in t.to_dict("records"):
        vs = ("(reference)" if r["group"] == r["reference"]
              else f"{_num(r['vs_reference_estimate'])}, t({_df(r['vs_reference_df'])}) = "
                   f"{_num(r['vs_reference_t'])}, p_Holm = {_p(r['vs_reference_p_holm'])}"
              .replace("= <", "<"))
        crit = f"{_num(r['criterion_mean'])} ± {_num(r['criterion_sd'])}"
        if int(r["criterion_censored"]):
            crit += f" ({int(r['criterion_censored'])} never)"
        body.append((f"`{r['group']}`", paper.get(r["group"], "–"),
                     f"**{_num(r['final_mean'])}** ± {_num(r['final_sd'])}",
                     f"[{_num(r['final_ci_low'])}, {_num(r['final_ci_high'])}]",
                     f"{_num(r['final_min'])}–{_num(r['final_max'])}",
                     _num(r["final_mean"] / r["shortest_path"]),
                     f"{_num(r['last_episode_mean'])} ± {_num(r['last_episode_sd'])}",
                     _num(r["fluctuation_mean"]), f"{float(r['reached_goal_final']):.0%}",
                     crit, vs))
    header = ("agent", "paper", f"final path, mean ± SD over {int(first['n_rats'])} rats",
              "95 % CI", "range over rats", "× shortest", f"episode {n_ep}",
              "within-rat SD", "goal reached", "episodes to criterion",
              f"− `{first['reference']}` (Welch)")
    movers = " (moving obstacles ignored: a lower bound)" if protocol.endswith("dynamic") else ""
    note = (f"*Final path* = each rat's mean path length (Euclidean, √2 per diagonal) over its "
            f"last {w} episodes ({n_ep - w + 1}–{n_ep}); mean ± SD and 95 % t interval over "
            f"rats. Shortest possible path from S to G: **{_num(first['shortest_path'])}** "
            f"({int(first['shortest_moves'])} moves){movers}. *Episode {n_ep}*: the last "
            "episode's path. *Within-rat SD*: mean over rats of each rat's SD over the final "
            "window (how much the path still fluctuates). *Goal reached*: share of final "
            "episodes ending at the goal. *Episodes to criterion*: episodes up to and "
            "including the first 10-episode window whose mean path is ≤ 1.2 × the shortest "
            f"(never: counted as the run's {n_ep}). Last column: difference of the final path "
            "from the model's, Welch test, Holm across agents.")
    return _table(header, body) + "\n\n" + note + "\n"


def _cpu_cell(value: object) -> str:
    """A CPU time, or "–" for a run.json from before CPU times were recorded."""
    return f"{value:.1f}" if _finite(value) else "–"


def render_timing(reps: Mapping[str, Reproduction]) -> str:
    """Wall and CPU times per paper and protocol (``run.json``)."""
    body, notes = [], []
    for rep in reps.values():
        m = rep.meta
        for r in m.get("protocols", []):
            body.append((rep.paper, f"`{r['protocol']}`",
                         f"{len(r['groups'])} × {r['subjects']} × {r['episodes']}",
                         f"{r['run_s']:.1f}", f"{r['analysis_s']:.1f}", f"{r['total_s']:.1f}",
                         _cpu_cell(r.get("run_cpu_s")), _cpu_cell(r.get("analysis_cpu_s")),
                         _cpu_cell(r.get("total_cpu_s"))))
        cpu = m.get("cpu_s")
        body.append((f"**{rep.paper}**", "**total**", "", "", "", f"**{m['wall_s']:.1f}**",
                     "", "", f"**{cpu:.1f}**" if _finite(cpu) else "–"))
        commit = (m.get("git_commit") or "?")[:10] + (" + local changes" if m.get("git_dirty")
                                                       else "")
        load = m.get("load_average_at_start")
        load = f", load average {load:.2f} at the start" if _finite(load) else ""
        target = ""
        limit = {"huang2024": 60, "tolman1930": 30}.get(rep.paper)
        if limit and not m.get("quick"):
            target = (f" — the target is under {limit // 60} minute" if limit >= 60 else
                      f" — the target is under {limit} s") + " on a 2-core machine: " + (
                "**met**" if m["wall_s"] < limit else "**not met**")
        cpu_text = f" ({cpu:.1f} s CPU)" if _finite(cpu) else ""
        notes.append(f"**`hcvstr reproduce {rep.paper}"
                     + (" --quick" if m.get("quick") else "") + f" --jobs {m['jobs']}`: "
                     f"{m['wall_s']:.1f} s**{cpu_text}{target}. Run {m['created']}, hcvstr "
                     f"{m['hcvstr_version']} at commit {commit}, {m['cpu_count']} cores{load}, "
                     f"Python {m['python']}.")
    table = _table(("paper", "protocol", "groups × rats × episodes", "run (s)", "analysis (s)",
                    "total (s)", "run CPU (s)", "analysis CPU (s)", "total CPU (s)"), body)
    note = ("Wall times; CPU times are user + system of every process that did the work "
            "(the cohort's and the report's workers included), the figure to compare on a "
            "busy machine. With `--jobs` > 1 each dataset is analysed while the next protocol "
            "runs, so a paper's wall time is less than the sum of its rows.")
    return table + "\n\n" + "\n\n".join(notes) + "\n\n" + note + "\n"


def render_overview(reps: Mapping[str, Reproduction], link_base: Path | None = None) -> str:
    """One row per experiment: its protocol, findings reproduced, and the verdict."""
    body = []
    for exp in EXPERIMENTS:
        rep = reps.get(exp.paper)
        rows = _rows_of(rep, exp) if rep else []
        tested = [r for r in rows if r.get("reproduced") in ("yes", "no") and _role(r) == "claim"]
        k = sum(r["reproduced"] == "yes" for r in tested)
        anchor = "#" + re.sub(r"[^a-z0-9 \-]", "", exp.title.lower()).replace(" ", "-")
        body.append((f"[{exp.title}]({anchor})", f"`{exp.protocol}`",
                     f"{k} of {len(tested)}" if tested else "–",
                     f"**{experiment_verdict(rows)}**", control_summary(rows)))
    return _table(("experiment", "protocol", "checks reproduced", "verdict",
                   "controls (not counted)"), body) + "\n"


def control_summary(rows: Sequence[Mapping[str, Any]]) -> str:
    """The controls of an experiment in a few words (``–`` without any).

    Per component of its tested ablations: how many find their claim carried by it, how
    many find the claim holding beyond it, how many stand beside a claim that is not
    reproduced; for the model as printed, how many of its claims hold.

    Examples
    --------
    >>> rows = [{"role": "ablation", "component": "ventral-striatal gate", "reproduced": "no",
    ...          "reading": "carried by the ventral-striatal gate: …"},
    ...         {"role": "ablation", "component": "ventral-striatal gate", "reproduced": "no",
    ...          "reading": "not reproduced against g either"},
    ...         {"role": "variant", "reproduced": "yes"}]
    >>> for part in control_summary(rows).split("; "):
    ...     print(part)
    ablations, ventral-striatal gate: 1 carried by it, 1 beside a claim not reproduced
    as printed: 1 of 1 hold
    """
    parts = []
    ablations = [r for r in rows if _role(r) == "ablation"
                 and r.get("reproduced") in ("yes", "no")]
    for comp in dict.fromkeys(str(r.get("component", "")) for r in ablations):
        words = [str(r.get("reading", "")) for r in ablations
                 if str(r.get("component", "")) == comp]
        carried = sum(w.startswith("carried by") for w in words)
        beyond = sum(w.startswith("not carried") for w in words)
        counts = [(carried, "carried by it"), (beyond, "beyond it"),
                  (len(words) - carried - beyond, "beside a claim not reproduced")]
        parts.append(f"ablations, {comp}: " + ", ".join(f"{k} {w}" for k, w in counts if k))
    printed = [r for r in rows if _role(r) == "variant" and r.get("reproduced") in ("yes", "no")]
    if printed:
        k = sum(r["reproduced"] == "yes" for r in printed)
        parts.append(f"as printed: {k} of {len(printed)} hold")
    untested = sum(_role(r) != "claim" and r.get("reproduced") not in ("yes", "no") for r in rows)
    if untested and not parts:
        return f"{untested} not tested"
    return "; ".join(parts) or "–"


def render_sections(reproduction_dir: str | Path, link_base: str | Path | None = None
                    ) -> dict[str, str]:
    """Every generated section of ``docs/reproduction.md``, by key (:data:`SECTION_KEYS`).

    Parameters
    ----------
    reproduction_dir : str or Path
        The ``-o`` directory of ``hcvstr reproduce`` (holding ``<paper>/run.json``).
    link_base : str or Path, optional
        Directory the figure links are relative to (the document's directory).
    """
    reps = _load_all(reproduction_dir)
    base = Path(link_base) if link_base is not None else None
    out = {"overview": render_overview(reps, base), "timing": render_timing(reps)}
    for exp in EXPERIMENTS:
        rep = reps.get(exp.paper)
        out[exp.key] = (render_experiment(rep, exp, base) if rep
                        else f"Not run ({exp.paper} is not in {reproduction_dir}).\n")
    hu = reps.get("huang2024")
    for key, proto in (("table3-paths", "huang2024_static"), ("table4-paths",
                                                              "huang2024_dynamic")):
        out[key] = render_path_table(hu, proto) if hu else "Not run.\n"
    return out


def render_summary(paper_dir: str | Path) -> str:
    """A paper's ``summary.md``: verdicts, timing, every experiment, Tables 3–4 if any."""
    rep = load_reproduction(paper_dir)
    m = rep.meta
    reps = {rep.paper: rep}
    lines = [f"# Reproduction: {m.get('citation', rep.paper)}", ""]
    if m.get("quick"):
        lines += [f"**Quick run** ({m['quick_subjects']} subjects per group, episodes × "
                  f"{m['quick_scale']:g}): it checks the pipeline; its results are not the "
                  "paper's experiments.", ""]
    lines += ["Generated by `hcvstr reproduce`; the verdicts follow the scorecard rule of "
              "`docs/analysis.md` (expected sign and p < 0.05, Holm within a family; TOST for "
              "\"no difference\"). Every finding: [scorecard.csv](scorecard.csv); each run's "
              "full report: `<protocol>/report.md` (not committed). Discussion: "
              "`docs/reproduction.md`.", ""]
    mine = [e for e in EXPERIMENTS if e.paper == rep.paper]
    body = []
    for exp in mine:
        rows = _rows_of(rep, exp)
        body.append((exp.title, f"`{exp.protocol}`", f"**{experiment_verdict(rows)}**",
                     control_summary(rows)))
    lines += [_table(("experiment", "protocol", "verdict", "controls (not counted)"), body), "",
              "## Wall time", "",
              render_timing(reps)]
    issues = [(r["protocol"], x) for r in m.get("protocols", []) for x in r.get("failed", [])]
    if issues:
        lines += ["## Report steps that failed", ""]
        lines += [f"- `{p}`: {_cell(x)}" for p, x in issues] + [""]
    for exp in mine:
        lines += [f"## {exp.title}", "", render_experiment(rep, exp)]
        if exp.key in ("table3", "table4") and len(rep.paths):
            proto = exp.protocol
            lines += [f"### {'Table 3' if exp.key == 'table3' else 'Table 4'} in the paper's "
                      "form", "", render_path_table(rep, proto)]
    skipped = [(r["protocol"], x) for r in m.get("protocols", []) for x in r.get("skipped", [])]
    if skipped:
        lines += ["## Report steps skipped (data the protocol does not have)", ""]
        lines += [f"- `{p}`: {_cell(x)}" for p, x in skipped] + [""]
    return "\n".join(lines).rstrip() + "\n"


# ----------------------------------------------------------------------------------------------
# The document
# ----------------------------------------------------------------------------------------------

_MARK = re.compile(r"(<!-- BEGIN GENERATED: ([\w-]+) -->\n)(.*?)(<!-- END GENERATED: \2 -->)",
                   re.DOTALL)


def update_document(doc: str | Path = DEFAULT_DOC,
                    reproduction_dir: str | Path = DEFAULT_REPRODUCTION, *,
                    check: bool = False) -> bool:
    """Rewrite the generated sections of a document from a reproduction.

    Parameters
    ----------
    doc : str or Path
        The document (default ``docs/reproduction.md``), with marker lines around each
        generated section.
    reproduction_dir : str or Path
        The reproduction (default ``reproduction/``).
    check : bool, default=False
        Only compare: write nothing.

    Returns
    -------
    bool
        Whether the document was (or, with ``check``, would be) changed.

    Raises
    ------
    ConfigError
        For a missing document or reproduction, an unknown section key in the document, or a
        section the document lacks.
    """
    path = Path(doc)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ConfigError(f"{path}: no such document (e.g. docs/reproduction.md)") from None
    sections = render_sections(reproduction_dir, link_base=path.parent)
    found = [m.group(2) for m in _MARK.finditer(text)]
    unknown = [k for k in found if k not in sections]
    if unknown:
        raise ConfigError(f"{path}: unknown generated section '{unknown[0]}'; expected one of "
                          f"{', '.join(SECTION_KEYS)}")
    missing = [k for k in SECTION_KEYS if k not in found]
    if missing:
        raise ConfigError(f"{path}: no generated section '{missing[0]}' (add the lines "
                          f"<!-- BEGIN GENERATED: {missing[0]} --> and "
                          f"<!-- END GENERATED: {missing[0]} -->)")
    new = _MARK.sub(lambda m: m.group(1) + sections[m.group(2)].rstrip("\n") + "\n"
                    + m.group(4), text)
    changed = new != text
    if changed and not check:
        path.write_text(new, encoding="utf-8")
    return changed


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m hcvstr.studies.reproduction_tables``: 0 done or current, 1 stale, 2 error."""
    ap = argparse.ArgumentParser(prog="python -m hcvstr.studies.reproduction_tables",
                                 description="Regenerate the tables of docs/reproduction.md "
                                             "from a reproduction.")
    ap.add_argument("--reproduction", type=Path, default=DEFAULT_REPRODUCTION, metavar="DIR",
                    help="the -o directory of hcvstr reproduce (default: reproduction/)")
    ap.add_argument("--doc", type=Path, default=DEFAULT_DOC, metavar="PATH",
                    help="the document (default: docs/reproduction.md)")
    ap.add_argument("--check", action="store_true",
                    help="write nothing; exit 1 if the document is out of date")
    args = ap.parse_args(argv)
    try:
        changed = update_document(args.doc, args.reproduction, check=args.check)
    except ConfigError as err:
        print(err, file=sys.stderr)
        return 2
    if args.check:
        print(f"{args.doc}: {'out of date' if changed else 'up to date'}")
        return 1 if changed else 0
    print(f"{args.doc}: {'updated' if changed else 'unchanged'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
