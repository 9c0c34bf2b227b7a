"""Tuning the shared defaults against the papers' qualitative results, on tuning tasks only.

The paper's Table 2 (its parameter values) is lost, so hcvstr's defaults are chosen here: one
parameter set shared by every agent (the paper's fairness rule), searched on *tuning* mazes and
seeds that are not the shipped protocols' (those are kept for the evaluation in
``hcvstr reproduce``). Each task is a small cousin of a shipped experiment:

====================  ===========================================  ==========================
task                  targets (what the papers and the revision ask)  shipped protocol
====================  ===========================================  ==========================
``tmaze``             after 20 trials the sweeping rat's path      tmaze_sweep_vs_nosweep
                      fluctuates less than the no-sweep rat's
``reversal``          90 % of rats reach the moved goal in each    tmaze_reversal
                      of their last 10 trials; sweep depth rises
                      and certainty falls at the switch, and both
                      recover
``maze``              final path of vte-dyna-q shorter than        huang2024_static
                      SARSA's and Dyna-Q's, within 5 % of
                      vte-no-certainty's; SARSA, Q-learning and
                      Dyna-Q reach the goal; depth falls,
                      certainty rises, late sweeps ≤ Max_depth/2
``dynmaze``           the same maze with two moving obstacles:     huang2024_dynamic
                      every baseline reaches the goal; final path
                      of vte-dyna-q shorter than Dyna-Q's
``serial``            sham rats: more VTE before finding the       bett2012_spatial_reversal
                      reward than after, more accurate than
                      hippocampal rats, accuracy ≥ 0.6, the new
                      arm found within 4 trials of a switch
====================  ===========================================  ==========================

The objective is the number of targets met (each a yes/no decided by a rule fixed here), ties
broken by the summed margins. Each task is a protocol file, ``hcvstr/studies/tuning_tasks/
<task>.toml`` (:func:`task_protocol` sets the candidate values over it). Run
``python -m hcvstr.studies.tuning search`` for the grid search and
``python -m hcvstr.studies.tuning check`` to rerun the best points at a second seed
(:data:`CHECK_SEED`), and ``python -m hcvstr.studies.tuning sensitivity`` for the table of how
each headline result moves when each parameter is halved or doubled, or each revised mechanism
set to its paper-literal reading; ``docs/reproduction.md`` records all three.
"""

from __future__ import annotations

# basic
import argparse
import dataclasses
import importlib.resources
import itertools
import json
import sys
import time
from collections.abc import Mapping
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path
from typing import Any

# framework
import numpy as np

# standard library from Python 3.11 on (ruff's py310 target takes it for a third-party module)
try:
    import tomllib
except ModuleNotFoundError:  # Python 3.10
    import tomli as tomllib

# hcvstr
from hcvstr.params import AgentParams, RewardParams
from hcvstr.protocol import Protocol, parse_protocol
from hcvstr.task import run_subject

__all__ = ["TASKS", "TASK_DIR", "task_protocol", "evaluate", "search", "check", "sensitivity",
           "render", "SEARCH_SPACE", "SENSITIVE", "LITERAL"]

#: Root seed of every tuning task (the shipped protocols use others).
TUNING_SEED = 777

#: The tuning tasks' protocol files (package data): ``<task>.toml``.
TASK_DIR = Path(str(importlib.resources.files("hcvstr.studies") / "tuning_tasks"))

_REWARD_KEYS = {f.name for f in dataclasses.fields(RewardParams)}


def task_protocol(task: str, agent: Mapping[str, Any] | None = None,
                  seed: int | None = None) -> Protocol:
    """A tuning task's protocol (``tuning_tasks/<task>.toml``) with the candidate values.

    Reward parameters among ``agent`` go over the file's ``[maze]`` table, except those the file
    sets itself (they are the task's design, e.g. the serial task's ``lam = 0``: a rat cannot
    sense where the reward is); the rest go over its ``[agent]`` table; ``seed`` (default: the
    file's, :data:`TUNING_SEED`) over ``[cohort]``.
    """
    agent = dict(agent or {})
    path = TASK_DIR / f"{task}.toml"
    text = path.read_text(encoding="utf-8")
    own = tomllib.loads(text)["maze"]
    overrides = {"maze": {k: v for k, v in agent.items() if k in _REWARD_KEYS and k not in own},
                 "agent": {k: v for k, v in agent.items() if k not in _REWARD_KEYS}}
    if seed is not None:
        overrides["cohort"] = {"seed": int(seed)}
    return parse_protocol(text, source=str(path), overrides=overrides)


def _runs(protocol: Protocol, group: int | str, n: int):
    if isinstance(group, str):
        group = [g.name for g in protocol.groups].index(group)
    return [run_subject(protocol, group, s) for s in range(n)]


def _tmaze(agent: Mapping, n: int = 10, seed: int | None = None) -> dict[str, float]:
    proto = task_protocol("tmaze", agent, seed)
    sd = [np.mean([r.episodes["path_length"][20:].std() for r in _runs(proto, g, n)])
          for g in (0, 1)]
    return {"tmaze_sd_sweep": sd[0], "tmaze_sd_nosweep": sd[1]}


def _reversal(agent: Mapping, n: int = 10, seed: int | None = None) -> dict[str, float]:
    proto = task_protocol("reversal", agent, seed)
    runs = _runs(proto, 0, n)
    reached = np.array([r.episodes["reached_goal"] for r in runs], bool)
    depth = np.array([r.episodes["sweep_depth_mean"] for r in runs])
    cert = np.array([r.episodes["certainty_mean"] for r in runs])
    switch = proto.phase_offsets[1]
    after = slice(switch, switch + 10)
    return {"reversal_learned": float(np.mean(reached[:, -10:].all(axis=1))),
            "reversal_depth_rise": float(depth[:, switch:switch + 5].mean()
                                         - depth[:, switch - 10:switch].mean()),
            "reversal_cert_drop": float(np.nanmean(cert[:, switch - 10:switch])
                                        - np.nanmean(cert[:, switch:switch + 5])),
            "reversal_depth_recovery": float(depth[:, after].mean() - depth[:, -10:].mean()),
            "reversal_cert_recovery": float(np.nanmean(cert[:, -10:])
                                            - np.nanmean(cert[:, after]))}


#: Each obstacle-maze task's groups: metric suffix -> group name in its protocol file.
_MAZE_GROUPS = {
    "maze": {"vte": "vte-dyna-q", "dynaq": "dyna-q", "sarsa": "sarsa", "qlearn": "q-learning",
             "nocert": "vte-no-certainty"},
    "dynmaze": {"vte": "vte-dyna-q", "dynaq": "dyna-q", "sarsa": "sarsa", "qlearn": "q-learning"},
}


def _obstacle_maze(task: str, agent: Mapping, n: int, seed: int | None) -> dict[str, float]:
    """Final path and goal-reaching share (last 10 % of episodes) per group; vte-dyna-q's sweeps.

    ``<task>_depth_fall`` is the mean sweep depth over the first 10 % minus the last 10 %,
    ``<task>_depth_late_rel`` the last 10 %'s mean depth over ``max_depth``, and
    ``<task>_cert_rise`` the certainty of the last 10 % minus the first 10 %.
    """
    proto = task_protocol(task, agent, seed)
    tail = proto.n_episodes // 10
    out = {}
    for name, group in _MAZE_GROUPS[task].items():
        runs = _runs(proto, group, n)
        out[f"{task}_path_{name}"] = float(np.mean([r.episodes["path_length"][-tail:].mean()
                                                    for r in runs]))
        out[f"{task}_reach_{name}"] = float(np.mean([r.episodes["reached_goal"][-tail:].mean()
                                                     for r in runs]))
        if name == "vte":
            d = np.array([r.episodes["sweep_depth_mean"] for r in runs])
            c = np.array([r.episodes["certainty_mean"] for r in runs])
            max_depth = proto.groups[[g.name for g in proto.groups].index(group)].params.max_depth
            out[f"{task}_depth_fall"] = float(d[:, :tail].mean() - d[:, -tail:].mean())
            out[f"{task}_depth_late_rel"] = float(d[:, -tail:].mean() / max(max_depth, 1))
            out[f"{task}_cert_rise"] = float(np.nanmean(c[:, -tail:]) - np.nanmean(c[:, :tail]))
    return out


def _maze(agent: Mapping, n: int = 4, seed: int | None = None) -> dict[str, float]:
    return _obstacle_maze("maze", agent, n, seed)


def _dynmaze(agent: Mapping, n: int = 4, seed: int | None = None) -> dict[str, float]:
    return _obstacle_maze("dynmaze", agent, n, seed)


def _serial(agent: Mapping, n: int = 8, seed: int | None = None) -> dict[str, float]:
    """Accuracy and VTE before / after discovery per group; sham trials to relearn a switch.

    ``serial_relearn_sham`` is the mean, over sham rats and over the blocks after a switch, of
    the trials up to and including the first correct choice of the block (a block with no
    correct choice counts its length, unless it is the run's last).
    """
    proto = task_protocol("serial", agent, seed)
    out = {}
    for g, name in enumerate(("sham", "lesion")):
        acc, pre, post, relearn = [], [], [], []
        for r in _runs(proto, g, n):
            ep = r.episodes
            correct = ep["choice"] == ep["goal"]
            acc.append(correct.mean())
            vte = np.bincount(r.events["episode"], weights=r.events["vte"].astype(float),
                              minlength=len(correct))
            block = np.concatenate([[0], np.cumsum(ep["goal"][1:] != ep["goal"][:-1])])
            is_pre = np.zeros(len(correct), bool)
            for b in np.unique(block):
                idx = np.nonzero(block == b)[0]
                hit = idx[correct[idx]]
                is_pre[idx[idx < (hit[0] if hit.size else idx[-1] + 1)]] = True
                if b > 0 and (hit.size or b < block[-1]):
                    relearn.append(hit[0] - idx[0] + 1 if hit.size else idx.size)
            pre.append(vte[is_pre].mean() if is_pre.any() else np.nan)
            post.append(vte[~is_pre].mean() if (~is_pre).any() else np.nan)
        out[f"serial_acc_{name}"] = float(np.mean(acc))
        out[f"serial_vte_pre_{name}"] = float(np.nanmean(pre))
        out[f"serial_vte_post_{name}"] = float(np.nanmean(post))
        out[f"serial_relearn_{name}"] = float(np.mean(relearn)) if relearn else float("inf")
    return out


TASKS = {"tmaze": _tmaze, "reversal": _reversal, "maze": _maze, "dynmaze": _dynmaze,
         "serial": _serial}


def _every_baseline_reaches(m: Mapping[str, float], task: str) -> tuple[bool, float]:
    worst = min(m[f"{task}_reach_{b}"] for b in ("sarsa", "qlearn", "dynaq"))
    return worst >= 0.9, worst - 0.9


def _targets(m: Mapping[str, float]) -> dict[str, tuple[bool, float]]:
    """Each target: (met, margin). The rules are fixed here, before any search.

    The revision's targets (every baseline reaches the goal, reversals relearned, sweeps shorten
    with certainty) were added before the search of the revised mechanisms was run; the
    earlier ones are kept, with "at least 90 % of rats find the new goal" now the revision's rule
    (the goal reached in each of the last 10 trials) and the serial task's "above chance"
    raised to the revision's 0.6.
    """
    pre, post = m["serial_vte_pre_sham"], m["serial_vte_post_sham"]
    rec = min(m["reversal_depth_recovery"], m["reversal_cert_recovery"])
    nocert = 1.05 * m["maze_path_nocert"]
    return {
        "tmaze: sweeping path steadier after trial 20": (
            m["tmaze_sd_sweep"] < m["tmaze_sd_nosweep"],
            m["tmaze_sd_nosweep"] - m["tmaze_sd_sweep"]),
        "reversal: at least 90 % of rats reach the new goal in each of the last 10 trials": (
            m["reversal_learned"] >= 0.9, m["reversal_learned"] - 0.9),
        "reversal: sweep depth rises at the switch": (
            m["reversal_depth_rise"] > 0.2, m["reversal_depth_rise"] - 0.2),
        "reversal: certainty falls at the switch": (
            m["reversal_cert_drop"] > 0.0, m["reversal_cert_drop"]),
        "reversal: depth falls and certainty recovers after the switch": (rec > 0.0, rec),
        "maze: final path shorter than Dyna-Q's": (
            m["maze_path_vte"] < m["maze_path_dynaq"],
            (m["maze_path_dynaq"] - m["maze_path_vte"]) / m["maze_path_dynaq"]),
        "maze: final path shorter than SARSA's": (
            m["maze_path_vte"] < m["maze_path_sarsa"],
            (m["maze_path_sarsa"] - m["maze_path_vte"]) / m["maze_path_sarsa"]),
        "maze: final path within 5 % of vte-no-certainty's": (
            m["maze_path_vte"] <= nocert, (nocert - m["maze_path_vte"]) / nocert),
        "maze: every baseline reaches the goal in >= 90 % of its last 10 %":
            _every_baseline_reaches(m, "maze"),
        "maze: sweep depth falls over training": (
            m["maze_depth_fall"] > 0.2, m["maze_depth_fall"] - 0.2),
        "maze: certainty rises over training": (
            m["maze_cert_rise"] > 0.0, m["maze_cert_rise"]),
        "maze: late sweeps at most Max_depth / 2": (
            m["maze_depth_late_rel"] <= 0.5, 0.5 - m["maze_depth_late_rel"]),
        "dynmaze: every baseline reaches the goal in >= 90 % of its last 10 %":
            _every_baseline_reaches(m, "dynmaze"),
        "dynmaze: final path shorter than Dyna-Q's": (
            m["dynmaze_path_vte"] < m["dynmaze_path_dynaq"],
            (m["dynmaze_path_dynaq"] - m["dynmaze_path_vte"]) / m["dynmaze_path_dynaq"]),
        "serial: sham VTE higher before discovery than after": (
            pre > post, (pre - post) / max(pre + post, 1e-9)),
        "serial: sham more accurate than lesioned": (
            m["serial_acc_sham"] > m["serial_acc_lesion"] + 0.05,
            m["serial_acc_sham"] - m["serial_acc_lesion"] - 0.05),
        "serial: sham accuracy >= 0.6": (
            m["serial_acc_sham"] >= 0.6, m["serial_acc_sham"] - 0.6),
        "serial: sham rats find the new arm within 4 trials of a switch": (
            m["serial_relearn_sham"] <= 4.0, (4.0 - m["serial_relearn_sham"]) / 4.0),
    }


def evaluate(agent: Mapping, seed: int | None = None) -> dict:
    """Run every tuning task with the candidate [agent] values; metrics, targets and score.

    ``seed`` replaces every task's root seed (default :data:`TUNING_SEED`; the search uses it,
    a second seed checks the best points).
    """
    metrics: dict[str, float] = {}
    for task in TASKS.values():
        metrics.update(task(agent, seed=seed))
    targets = _targets(metrics)
    met = int(sum(ok for ok, _ in targets.values()))
    margin = sum(float(np.clip(mg, -1, 1)) for _, mg in targets.values())
    return {"agent": dict(agent), "seed": TUNING_SEED if seed is None else int(seed),
            "metrics": metrics, "met": met, "of": len(targets),
            "margin": margin, "targets": {k: bool(v[0]) for k, v in targets.items()}}


def _key(agent: Mapping, seed: int | None) -> str:
    """The cache key of an evaluation: the values that differ from the defaults, and the seed."""
    defaults = _defaults()
    changed = {k: v for k, v in sorted(agent.items()) if k not in defaults or defaults[k] != v}
    return json.dumps([changed, TUNING_SEED if seed is None else seed])


def _evaluate_all(points: list[dict], seeds: list[int | None] | None = None, jobs: int = 2,
                  cache: str | Path | None = None) -> list[dict]:
    """:func:`evaluate` every point (in order), ``jobs`` at a time.

    With ``cache``, a JSON-lines file, results already there are reused and each new one is
    appended as it arrives, so an interrupted run resumes where it stopped.
    """
    seeds = seeds or [None] * len(points)
    keys = [_key(p, s) for p, s in zip(points, seeds, strict=True)]
    done: dict[str, dict] = {}
    if cache is not None and Path(cache).exists():
        for line in Path(cache).read_text(encoding="utf-8").splitlines():
            r = json.loads(line)
            done[_key(r["agent"], r["seed"])] = r
    todo = [i for i, k in enumerate(keys) if k not in done]
    if todo:
        with ProcessPoolExecutor(jobs) as pool:
            futures = {pool.submit(evaluate, points[i], seeds[i]): i for i in todo}
            for n, fut in enumerate(as_completed(futures), 1):
                r = fut.result()
                done[keys[futures[fut]]] = r
                if cache is not None:
                    with open(cache, "a", encoding="utf-8") as f:
                        f.write(json.dumps(r) + "\n")
                print(f"[{n}/{len(todo)}] {json.dumps(r['agent'])} met {r['met']}/{r['of']} "
                      f"margin {r['margin']:+.2f}", file=sys.stderr, flush=True)
    return [done[k] for k in keys]


#: The grid searched (the other parameters stay at their documented defaults): the revision's
#: parameters with a scale, centred on the defaults of the search (γ 0.97, β 1, τ_vol 100; β is
#: 0.5 since, chosen from the sensitivity table and the seed-778 check). Sized for a
#: shared 2-core machine (one evaluation is about 35 s of one core): ``replay_alpha`` and the
#: categorical mechanisms are varied in the sensitivity table instead.
SEARCH_SPACE = {
    "gamma": [0.95, 0.97, 0.99],
    "beta": [0.3, 1.0, 3.0],
    "volatility_tau": [30.0, 100.0, 300.0],
}

#: Second root seed: the best points of the search are rerun with it (:func:`check`).
CHECK_SEED = 778


def _points() -> list[dict]:
    keys = list(SEARCH_SPACE)
    return [dict(zip(keys, v, strict=True)) for v in itertools.product(*SEARCH_SPACE.values())]


def _ranked(results: list[dict]) -> list[dict]:
    return sorted(results, key=lambda r: (-r["met"], -r["margin"]))


def search(jobs: int = 2, cache: str | Path | None = None) -> list[dict]:
    """Evaluate every point of :data:`SEARCH_SPACE`; best first."""
    return _ranked(_evaluate_all(_points(), jobs=jobs, cache=cache))


def check(search_results: list[dict], top: int = 5, seed: int = CHECK_SEED,
          jobs: int = 2, cache: str | Path | None = None) -> list[dict]:
    """The ``top`` best points of a search rerun at another root seed; ranked again.

    The grid point at the current defaults is rerun too when it is not among the best.
    """
    points = [r["agent"] for r in search_results[:top]]
    defaults = _defaults()
    here = {k: defaults[k] for k in SEARCH_SPACE}
    if not any(_key(p, None) == _key(here, None) for p in points):
        points.append(here)
    return _ranked(_evaluate_all(points, [seed] * len(points), jobs, cache))


#: Parameters varied in the sensitivity table (halved and doubled around the chosen point).
SENSITIVE = ["alpha", "gamma_horizon", "epsilon_start", "beta", "max_depth", "sweep_cert_thr",
             "n_plan", "td_scale_rate", "volatility_tau", "replay_alpha", "r_goal", "lam"]

#: Mechanisms switched to their paper-literal reading (the ``literal`` metadata of
#: :class:`hcvstr.params.AgentParams`), one at a time, in the sensitivity table.
LITERAL = ["certainty_form", "beta_scale", "sweep_terminal", "certain_choice"]

#: Parameters capped at 1 when doubled.
_AT_MOST_ONE = ("epsilon_start", "sweep_cert_thr", "td_scale_rate", "replay_alpha")


def _defaults() -> dict[str, Any]:
    d = {f.name: f.default for f in dataclasses.fields(AgentParams)}
    d.update({f.name: f.default for f in dataclasses.fields(RewardParams)})
    return d


def _vary(point: Mapping, name: str, factor: float) -> dict:
    p = dict(point)
    defaults = _defaults()
    if name == "gamma_horizon":                      # halve / double the horizon 1/(1 − γ)
        g = p.get("gamma", defaults["gamma"])
        p["gamma"] = 1.0 - (1.0 - g) / factor
    elif name in ("max_depth", "n_plan"):
        p[name] = max(1, int(round(p.get(name, defaults[name]) * factor)))
    else:
        base = p.get(name, defaults[name])
        if base is None and name == "replay_alpha":  # unset: replay at alpha
            base = p.get("alpha", defaults["alpha"])
        v = base * factor
        p[name] = min(v, 1.0) if name in _AT_MOST_ONE else v
    return p


def _literal(point: Mapping, name: str) -> dict:
    meta = {f.name: f.metadata for f in dataclasses.fields(AgentParams)}
    return {**point, name: meta[name]["literal"]}


def _cases(point: Mapping) -> list[tuple[str, float | str, dict]]:
    """The sensitivity cases: (parameter, factor or "literal", point); no duplicate points."""
    cases: list[tuple[str, float | str, dict]] = [("chosen", 1.0, dict(point))]
    defaults = _defaults()

    def full(p: Mapping) -> dict:
        return {**defaults, **p}

    seen = [full(point)]
    for name, f, p in ([(n, f, _vary(point, n, f)) for n in SENSITIVE for f in (0.5, 2.0)] +
                       [(n, "literal", _literal(point, n)) for n in LITERAL]):
        if full(p) not in seen:
            seen.append(full(p))
            cases.append((name, f, p))
    return cases


def sensitivity(point: Mapping, jobs: int = 2, cache: str | Path | None = None) -> list[dict]:
    """Each :data:`SENSITIVE` parameter halved and doubled around ``point``, then each literal.

    The :data:`LITERAL` mechanisms are set one at a time to their paper-literal reading; a case
    equal to ``point`` is skipped.
    """
    cases = _cases(point)
    results = _evaluate_all([c[2] for c in cases], jobs=jobs, cache=cache)
    return [dict(parameter=c[0], factor=c[1], **r) for c, r in zip(cases, results, strict=True)]


#: Headline metrics shown in the sensitivity table, with their column titles.
HEADLINES = [("maze_path_vte", "maze path, vte-dyna-q"), ("maze_path_dynaq", "maze path, Dyna-Q"),
             ("maze_reach_sarsa", "maze: SARSA reach"),
             ("dynmaze_path_vte", "dynmaze path, vte-dyna-q"),
             ("dynmaze_path_dynaq", "dynmaze path, Dyna-Q"),
             ("dynmaze_reach_sarsa", "dynmaze: SARSA reach"),
             ("reversal_learned", "reversal: rats relearned"),
             ("reversal_depth_rise", "reversal: depth rise"),
             ("maze_depth_fall", "maze: depth fall"), ("maze_cert_rise", "maze: certainty rise"),
             ("serial_acc_sham", "serial: sham accuracy"),
             ("serial_relearn_sham", "serial: sham trials to relearn"),
             ("serial_acc_lesion", "serial: lesion accuracy")]


def _factor(f: float | str) -> str:
    return f if isinstance(f, str) else f"{f:g}"


def _missed(r: Mapping) -> str:
    return "; ".join(k for k, ok in r["targets"].items() if not ok) or "—"


def render(search_results: list[dict], sensitivity_results: list[dict], top: int = 8,
           check_results: list[dict] | None = None) -> str:
    """Markdown for ``docs/reproduction.md``: the best points, their check, the sensitivity.

    The second-seed check of the best points (``check_results``) is shown if given.
    """
    keys = list(SEARCH_SPACE)
    seed = search_results[0].get("seed", TUNING_SEED)
    out = ["Search space (every combination; other parameters at their defaults): " +
           "; ".join(f"`{k}` ∈ {{{', '.join(str(v) for v in vals)}}}"
                     for k, vals in SEARCH_SPACE.items()) + ".", "",
           f"Best {top} of {len(search_results)} points at seed {seed} (targets met of "
           f"{search_results[0]['of']}, ties broken by the summed margins):", "",
           "| " + " | ".join(keys) + " | met | margin | targets missed |",
           "|" + "---|" * (len(keys) + 3)]
    for r in search_results[:top]:
        out.append("| " + " | ".join(str(r["agent"].get(k, "")) for k in keys) +
                   f" | {r['met']} | {r['margin']:+.2f} | {_missed(r)} |")
    if check_results:
        out += ["", f"Checked at seed {check_results[0].get('seed', CHECK_SEED)} "
                f"({len(check_results)} points, ranked again):", "",
                "| " + " | ".join(keys) + " | met | margin | targets missed |",
                "|" + "---|" * (len(keys) + 3)]
        for r in check_results:
            out.append("| " + " | ".join(str(r["agent"].get(k, "")) for k in keys) +
                       f" | {r['met']} | {r['margin']:+.2f} | {_missed(r)} |")
    out += ["", "Sensitivity around the chosen point (each parameter halved and doubled, "
            "`gamma_horizon` halving or doubling 1/(1 − γ); then each mechanism alone at its "
            "paper-literal setting, × = literal; a case equal to the chosen point is left out):",
            "",
            "| parameter | × | met | " + " | ".join(t for _, t in HEADLINES) + " |",
            "|" + "---|" * (len(HEADLINES) + 3)]
    for r in sensitivity_results:
        vals = " | ".join(f"{r['metrics'][k]:.2f}" for k, _ in HEADLINES)
        out.append(f"| {r['parameter']} | {_factor(r['factor'])} | {r['met']}/{r['of']} | "
                   f"{vals} |")
    return "\n".join(out) + "\n"


def main(argv: list[str] | None = None) -> int:
    """``python -m hcvstr.studies.tuning search|check|sensitivity|evaluate|render``."""
    ap = argparse.ArgumentParser(prog="python -m hcvstr.studies.tuning",
                                 description=__doc__.split("\n")[0])
    ap.add_argument("what", choices=["search", "check", "sensitivity", "evaluate", "render"])
    ap.add_argument("--search", help="render, check: the search results (JSON)")
    ap.add_argument("--check", nargs="+", help="render: second-seed checks (JSON; several are "
                                               "merged and ranked again)")
    ap.add_argument("--top", type=int, default=5, help="check: how many of the best points")
    ap.add_argument("--seed", type=int, help="evaluate, check: root seed of every task")
    ap.add_argument("--sensitivity", help="render: the sensitivity results (JSON)")
    ap.add_argument("--point", default="{}", help='JSON [agent] values, e.g. \'{"beta": 5}\'')
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--json", help="also write the results to this file")
    ap.add_argument("--cache", help="search, check, sensitivity: JSON-lines file of finished "
                                    "evaluations (reused, appended to; resumes a stopped run)")
    args = ap.parse_args(argv)
    t0 = time.perf_counter()
    point = json.loads(args.point)
    if args.what == "render":
        checked = None
        if args.check:
            merged: dict[str, dict] = {}
            for name in args.check:
                with open(name) as f:
                    merged.update({_key(r["agent"], r["seed"]): r for r in json.load(f)})
            checked = _ranked(list(merged.values()))
        with open(args.search) as f, open(args.sensitivity) as g:
            print(render(json.load(f), json.load(g), check_results=checked), end="")
        return 0
    if args.what == "search":
        res = search(args.jobs, args.cache)
    elif args.what == "check":
        with open(args.search) as f:
            res = check(json.load(f), args.top, args.seed or CHECK_SEED, args.jobs,
                        args.cache)
    elif args.what == "sensitivity":
        res = sensitivity(point, args.jobs, args.cache)
    else:
        res = [evaluate(point, args.seed)]
    for r in res:
        head = f"{r.get('parameter', '')} {r.get('factor', '')}".strip()
        print(f"{head:22s} {json.dumps(r['agent']):80s} met {r['met']}/{r['of']} "
              f"margin {r['margin']:+.2f}")
    if args.json:
        with open(args.json, "w") as f:
            json.dump(res, f, indent=1)
    print(f"{time.perf_counter() - t0:.0f} s", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
