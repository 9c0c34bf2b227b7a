"""Tuning the shared defaults against the papers' qualitative results, on tuning tasks only.

The paper's Table 2 (its parameter values) is lost, so hcvstr's defaults are chosen here: one
parameter set shared by every agent (the paper's fairness rule), searched on *tuning* mazes and
seeds that are not the shipped protocols' (those are kept for the evaluation in
``hcvstr reproduce``). Each task is a small cousin of a shipped experiment:

====================  ===========================================  ==========================
task                  target (what the papers report)              shipped protocol
====================  ===========================================  ==========================
``tmaze``             after 20 trials the sweeping rat's path      tmaze_sweep_vs_nosweep
                      fluctuates less than the no-sweep rat's
``reversal``          every rat finds the moved goal; sweep depth  tmaze_reversal
                      rises and certainty falls at the switch
``maze``              final path of vte-dyna-q shorter than        huang2024_static
                      SARSA's and Dyna-Q's; depth falls and
                      certainty rises over training
``serial``            sham rats: more VTE before finding the       bett2012_spatial_reversal
                      reward than after, more accurate than
                      hippocampal rats, above chance
====================  ===========================================  ==========================

The objective is the number of targets met (each a yes/no decided by a rule fixed here), ties
broken by the summed margins. Each task is a protocol file, ``hcvstr/studies/tuning_tasks/
<task>.toml`` (:func:`task_protocol` sets the candidate values over it). Run
``python -m hcvstr.studies.tuning search`` for the grid search and
``python -m hcvstr.studies.tuning sensitivity`` for the table of how each headline result moves
when each parameter is halved or doubled; ``docs/reproduction.md`` records both.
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
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

# framework
import numpy as np

# hcvstr
from hcvstr.params import AgentParams, RewardParams
from hcvstr.protocol import Protocol, parse_protocol
from hcvstr.task import run_subject

__all__ = ["TASKS", "TASK_DIR", "task_protocol", "evaluate", "search", "sensitivity", "render",
           "SEARCH_SPACE"]

#: Root seed of every tuning task (the shipped protocols use others).
TUNING_SEED = 777

#: The tuning tasks' protocol files (package data): ``<task>.toml``.
TASK_DIR = Path(str(importlib.resources.files("hcvstr.studies") / "tuning_tasks"))

_REWARD_KEYS = {f.name for f in dataclasses.fields(RewardParams)}


def task_protocol(task: str, agent: Mapping[str, Any] | None = None) -> Protocol:
    """A tuning task's protocol (``tuning_tasks/<task>.toml``) with the candidate values.

    Reward parameters among ``agent`` go over the file's ``[maze]`` table, the rest over its
    ``[agent]`` table.
    """
    agent = dict(agent or {})
    path = TASK_DIR / f"{task}.toml"
    overrides = {"maze": {k: v for k, v in agent.items() if k in _REWARD_KEYS},
                 "agent": {k: v for k, v in agent.items() if k not in _REWARD_KEYS}}
    return parse_protocol(path.read_text(encoding="utf-8"), source=str(path),
                          overrides=overrides)


def _runs(protocol: Protocol, group: int, n: int):
    return [run_subject(protocol, group, s) for s in range(n)]


def _tmaze(agent: Mapping, n: int = 10) -> dict[str, float]:
    proto = task_protocol("tmaze", agent)
    sd = [np.mean([r.episodes["path_length"][20:].std() for r in _runs(proto, g, n)])
          for g in (0, 1)]
    return {"tmaze_sd_sweep": sd[0], "tmaze_sd_nosweep": sd[1]}


def _reversal(agent: Mapping, n: int = 10) -> dict[str, float]:
    proto = task_protocol("reversal", agent)
    runs = _runs(proto, 0, n)
    steps = np.array([r.episodes["steps"] for r in runs])
    depth = np.array([r.episodes["sweep_depth_mean"] for r in runs])
    cert = np.array([r.episodes["certainty_mean"] for r in runs])
    optimum = 8
    return {"reversal_learned": float(np.mean(steps[:, -10:].mean(axis=1) <= optimum + 2)),
            "reversal_depth_rise": float(depth[:, 60:65].mean() - depth[:, 50:60].mean()),
            "reversal_cert_drop": float(np.nanmean(cert[:, 50:60]) - np.nanmean(cert[:, 60:65]))}


def _maze(agent: Mapping, n: int = 4) -> dict[str, float]:
    proto = task_protocol("maze", agent)
    episodes = proto.n_episodes
    tail = episodes // 10
    out = {}
    for g, name in enumerate(("vte", "dynaq", "sarsa")):
        runs = _runs(proto, g, n)
        out[f"maze_path_{name}"] = float(np.mean([r.episodes["path_length"][-tail:].mean()
                                                  for r in runs]))
        if name == "vte":
            d = np.array([r.episodes["sweep_depth_mean"] for r in runs])
            c = np.array([r.episodes["certainty_mean"] for r in runs])
            out["maze_depth_fall"] = float(d[:, :tail].mean() - d[:, -tail:].mean())
            out["maze_cert_rise"] = float(np.nanmean(c[:, -tail:]) - np.nanmean(c[:, :tail]))
    return out


def _serial(agent: Mapping, n: int = 8) -> dict[str, float]:
    proto = task_protocol("serial", agent)
    out = {}
    for g, name in enumerate(("sham", "lesion")):
        acc, pre, post = [], [], []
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
            pre.append(vte[is_pre].mean() if is_pre.any() else np.nan)
            post.append(vte[~is_pre].mean() if (~is_pre).any() else np.nan)
        out[f"serial_acc_{name}"] = float(np.mean(acc))
        out[f"serial_vte_pre_{name}"] = float(np.nanmean(pre))
        out[f"serial_vte_post_{name}"] = float(np.nanmean(post))
    return out


TASKS = {"tmaze": _tmaze, "reversal": _reversal, "maze": _maze, "serial": _serial}


def _targets(m: Mapping[str, float]) -> dict[str, tuple[bool, float]]:
    """Each target: (met, margin). The rules are fixed here, before any search."""
    pre, post = m["serial_vte_pre_sham"], m["serial_vte_post_sham"]
    return {
        "tmaze: sweeping path steadier after trial 20": (
            m["tmaze_sd_sweep"] < m["tmaze_sd_nosweep"],
            m["tmaze_sd_nosweep"] - m["tmaze_sd_sweep"]),
        "reversal: at least 90 % of rats find the new goal": (
            m["reversal_learned"] >= 0.9, m["reversal_learned"] - 0.9),
        "reversal: sweep depth rises at the switch": (
            m["reversal_depth_rise"] > 0.2, m["reversal_depth_rise"] - 0.2),
        "reversal: certainty falls at the switch": (
            m["reversal_cert_drop"] > 0.0, m["reversal_cert_drop"]),
        "maze: final path shorter than Dyna-Q's": (
            m["maze_path_vte"] < m["maze_path_dynaq"],
            (m["maze_path_dynaq"] - m["maze_path_vte"]) / m["maze_path_dynaq"]),
        "maze: final path shorter than SARSA's": (
            m["maze_path_vte"] < m["maze_path_sarsa"],
            (m["maze_path_sarsa"] - m["maze_path_vte"]) / m["maze_path_sarsa"]),
        "maze: sweep depth falls over training": (
            m["maze_depth_fall"] > 0.2, m["maze_depth_fall"] - 0.2),
        "maze: certainty rises over training": (
            m["maze_cert_rise"] > 0.0, m["maze_cert_rise"]),
        "serial: sham VTE higher before discovery than after": (
            pre > post, (pre - post) / max(pre + post, 1e-9)),
        "serial: sham more accurate than lesioned": (
            m["serial_acc_sham"] > m["serial_acc_lesion"] + 0.05,
            m["serial_acc_sham"] - m["serial_acc_lesion"] - 0.05),
        "serial: sham above chance (1/3 + 0.1)": (
            m["serial_acc_sham"] > 1 / 3 + 0.1, m["serial_acc_sham"] - 1 / 3 - 0.1),
    }


def evaluate(agent: Mapping) -> dict:
    """Run every tuning task with the candidate [agent] values; metrics, targets and score."""
    metrics: dict[str, float] = {}
    for task in TASKS.values():
        metrics.update(task(agent))
    targets = _targets(metrics)
    met = int(sum(ok for ok, _ in targets.values()))
    margin = sum(float(np.clip(mg, -1, 1)) for _, mg in targets.values())
    return {"agent": dict(agent), "metrics": metrics, "met": met, "of": len(targets),
            "margin": margin, "targets": {k: bool(v[0]) for k, v in targets.items()}}


#: The grid searched (the other parameters stay at their documented defaults).
SEARCH_SPACE = {
    "gamma": [0.9, 0.95, 0.99],
    "beta": [1.0, 5.0, 20.0],
    "sweep_cert_thr": [0.2, 0.4],
    "sweep_value": ["q-sum", "lookahead"],
    "reward_form": ["gaussian", "potential"],
}


def search(jobs: int = 2) -> list[dict]:
    """Evaluate every point of :data:`SEARCH_SPACE`; best first."""
    keys = list(SEARCH_SPACE)
    points = [dict(zip(keys, v, strict=True)) for v in itertools.product(*SEARCH_SPACE.values())]
    with ProcessPoolExecutor(jobs) as pool:
        results = list(pool.map(evaluate, points))
    return sorted(results, key=lambda r: (-r["met"], -r["margin"]))


#: Parameters varied in the sensitivity table (halved and doubled around the chosen point).
SENSITIVE = ["alpha", "gamma_horizon", "epsilon_start", "epsilon_final", "beta", "max_depth",
             "sweep_cert_thr", "n_plan", "r_goal", "r_obs", "r_0", "lam"]


def _vary(point: Mapping, name: str, factor: float) -> dict:
    p = dict(point)
    defaults = {f.name: f.default for f in dataclasses.fields(AgentParams)}
    defaults.update({f.name: f.default for f in dataclasses.fields(RewardParams)})
    if name == "gamma_horizon":                      # halve / double the horizon 1/(1 − γ)
        g = p.get("gamma", defaults["gamma"])
        p["gamma"] = 1.0 - (1.0 - g) / factor
    elif name in ("max_depth", "n_plan"):
        p[name] = max(1, int(round(p.get(name, defaults[name]) * factor)))
    else:
        v = p.get(name, defaults[name]) * factor
        p[name] = min(v, 1.0) if name in ("epsilon_start", "sweep_cert_thr") else v
    return p


def sensitivity(point: Mapping, jobs: int = 2) -> list[dict]:
    """Each :data:`SENSITIVE` parameter halved and doubled around ``point``."""
    cases = [("chosen", 1.0, dict(point))]
    cases += [(name, f, _vary(point, name, f)) for name in SENSITIVE for f in (0.5, 2.0)]
    with ProcessPoolExecutor(jobs) as pool:
        results = list(pool.map(evaluate, [c[2] for c in cases]))
    return [dict(parameter=c[0], factor=c[1], **r) for c, r in zip(cases, results, strict=True)]


#: Headline metrics shown in the sensitivity table, with their column titles.
HEADLINES = [("maze_path_vte", "maze path, vte-dyna-q"), ("maze_path_dynaq", "maze path, Dyna-Q"),
             ("reversal_learned", "reversal: rats relearned"),
             ("reversal_depth_rise", "reversal: depth rise"),
             ("maze_depth_fall", "maze: depth fall"), ("maze_cert_rise", "maze: certainty rise"),
             ("serial_acc_sham", "serial: sham accuracy"),
             ("serial_acc_lesion", "serial: lesion accuracy")]


def render(search_results: list[dict], sensitivity_results: list[dict], top: int = 8) -> str:
    """Markdown for ``docs/reproduction.md``: the search's best points and the sensitivity table."""
    keys = list(SEARCH_SPACE)
    out = ["Search space (every combination; other parameters at their defaults): " +
           "; ".join(f"`{k}` ∈ {{{', '.join(str(v) for v in vals)}}}"
                     for k, vals in SEARCH_SPACE.items()) + ".", "",
           f"Best {top} of {len(search_results)} points (targets met of "
           f"{search_results[0]['of']}, ties broken by the summed margins):", "",
           "| " + " | ".join(keys) + " | met | margin | targets missed |",
           "|" + "---|" * (len(keys) + 3)]
    for r in search_results[:top]:
        missed = "; ".join(k for k, ok in r["targets"].items() if not ok) or "—"
        out.append("| " + " | ".join(str(r["agent"].get(k, "")) for k in keys) +
                   f" | {r['met']} | {r['margin']:+.2f} | {missed} |")
    out += ["", "Sensitivity around the chosen point (each parameter halved and doubled; "
            "`gamma_horizon` halves or doubles 1/(1 − γ)):", "",
            "| parameter | × | met | " + " | ".join(t for _, t in HEADLINES) + " |",
            "|" + "---|" * (len(HEADLINES) + 3)]
    for r in sensitivity_results:
        vals = " | ".join(f"{r['metrics'][k]:.2f}" for k, _ in HEADLINES)
        out.append(f"| {r['parameter']} | {r['factor']:g} | {r['met']}/{r['of']} | {vals} |")
    return "\n".join(out) + "\n"


def main(argv: list[str] | None = None) -> int:
    """``python -m hcvstr.studies.tuning search|sensitivity|evaluate|render [--json FILE]``."""
    ap = argparse.ArgumentParser(prog="python -m hcvstr.studies.tuning",
                                 description=__doc__.split("\n")[0])
    ap.add_argument("what", choices=["search", "sensitivity", "evaluate", "render"])
    ap.add_argument("--search", help="render: the search results (JSON)")
    ap.add_argument("--sensitivity", help="render: the sensitivity results (JSON)")
    ap.add_argument("--point", default="{}", help='JSON [agent] values, e.g. \'{"beta": 5}\'')
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--json", help="also write the results to this file")
    args = ap.parse_args(argv)
    t0 = time.perf_counter()
    point = json.loads(args.point)
    if args.what == "render":
        with open(args.search) as f, open(args.sensitivity) as g:
            print(render(json.load(f), json.load(g)), end="")
        return 0
    if args.what == "search":
        res = search(args.jobs)
    elif args.what == "sensitivity":
        res = sensitivity(point, args.jobs)
    else:
        res = [evaluate(point)]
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
