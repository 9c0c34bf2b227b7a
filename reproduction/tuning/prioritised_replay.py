"""Prioritised replay on the tuning tasks: uniform, prioritised, prioritised × nearness.

Three readings of the replay, every other parameter at its default:

- ``off``: ``replay_order = "uniform"`` (today's default, the paper's literal reading);
- ``on``: ``replay_order = "prioritised"`` (prioritised sweeping, θ = ``priority_threshold``);
- ``on-near``: ``on`` with ``replay_nearness = "discounted"`` (priority × γ^d to the rat).

A reading applies to every group except the textbook ones (``dyna-q``, ``gated-dyna-q``,
``dyna-q-plus``), which keep uniform draws (``replay_order = "uniform"`` written into their
group), as a change of vte-dyna-q's default would leave them: the comparison is the paper's
model with the new replay against the textbook baselines as they are.

Measured on unshipped tasks and seeds only:

1. ``detour``: a detour maze built for this study (:data:`DETOUR`; not the shipped
   ``tolman1930_detour``: mirrored, paths of 7, 11 and 17 steps from the choice point, 25
   training trials, 8 free runs), sham rats and rats whose hippocampus is silenced from the
   first block-A trial, 10 a group, at root seeds 777–786. The finding is the shipped
   protocol's: on the first trial of a test, the route chosen after meeting the block
   (``route_after_block``); the targets are the scorecard's rules (sham above chance 1/3 by a
   one-sided binomial test at 0.05, i.e. at least 7 of 10; more sham than lesioned rats by a
   one-sided Fisher test at 0.05).
2. ``targets``: the 18 targets of :mod:`hcvstr.studies.tuning` (fixed in its ``_targets``),
   through its own :func:`~hcvstr.studies.tuning.evaluate` and cohort sizes, per root seed.
3. ``harness``: the per-rat measures and Welch contrasts of ``certain_choice.py`` (its
   appended gated and textbook groups, its cohort sizes), per reading.

Usage (from ``reproduction/tuning``; ``nice`` it on a shared machine)::

    PYTHONPATH=$PWD/../.. python prioritised_replay.py detour --seeds 777 ... 786 \\
        --json prioritised-replay.json
    PYTHONPATH=$PWD/../.. python prioritised_replay.py targets --seeds 777 778 779 780 781 \\
        --json prioritised-replay.json
    PYTHONPATH=$PWD/../.. python prioritised_replay.py harness --seeds 777 778 779 \\
        --json prioritised-replay.json
    PYTHONPATH=$PWD/../.. python prioritised_replay.py render prioritised-replay.json
"""

from __future__ import annotations

import argparse
import json
import re
import sys
import time
import warnings

import numpy as np

from hcvstr.params import HcvstrWarning
from hcvstr.protocol import parse_protocol

#: The readings compared.
VARIANTS = {
    "off": {},
    "on": {"replay_order": "prioritised"},
    "on-near": {"replay_order": "prioritised", "replay_nearness": "discounted"},
}
#: Presets that stay textbook (uniform draws) under every reading.
TEXTBOOK = ("dyna-q", "gated-dyna-q", "dyna-q-plus")

#: The detour tuning task (unshipped): the shipped detour's design, mirrored, other lengths.
DETOUR_MAZE = """
##############
#######G.....#
#######.####.#
#######.####.#
#####...####.#
#####.#.####.#
#####.#.####.#
#####.#X####.#
#####.YCZ....#
#######S######
##############
"""


def _closed(maze: str, x: int, y: int) -> str:
    rows = maze.strip("\n").split("\n")
    rows[y] = rows[y][:x] + "#" + rows[y][x + 1:]
    return "\n" + "\n".join(rows) + "\n"


#: Block A: path 1 one cell above X, before path 2 joins it; block B: the shared stretch just
#: above the junction.
BLOCK_A, BLOCK_B = _closed(DETOUR_MAZE, 7, 6), _closed(DETOUR_MAZE, 7, 3)
TRAINING, FREE_RUNS = 25, 8
DETOUR = f'''
[protocol]
name = "tuning-detour"

[maze]
layout = """{DETOUR_MAZE}"""
moves = 4
max_steps = 500
lam = 0.0

[agent]
algorithm = "vte-dyna-q"
model_memory = 4
plan_cadence = "per-step"

[[phases]]
name = "training"
episodes = {TRAINING}
goal = "G"

[[phases]]
name = "block-A"
episodes = 2
goal = "G"
layout = """{BLOCK_A}"""

[[phases]]
name = "free-runs"
episodes = {FREE_RUNS}
goal = "G"

[[phases]]
name = "block-B"
episodes = 2
goal = "G"
layout = """{BLOCK_B}"""

[[groups]]
name = "sham"

[[groups]]
name = "lesion"
lesion = {{ hippocampus = 1.0 }}
lesion_from = "block-A"

[cohort]
subjects = 10
seed = 777

[record]
episodes = [{TRAINING}, {TRAINING + 2 + FREE_RUNS}]
'''


def textbook_uniform(text: str) -> str:
    """Write ``replay_order = "uniform"`` into every textbook group of a protocol text."""
    pattern = r'agent = \{ algorithm = "(' + "|".join(TEXTBOOK) + r')"'
    return re.sub(pattern, r'agent = { algorithm = "\1", replay_order = "uniform"', text)


def detour(seeds: list[int], extra: dict | None = None) -> list[dict]:
    """Route after meeting the block on each test's first trial, per variant, seed and group.

    ``extra``: further ``[agent]`` values for every reading (a side check, e.g. another
    ``certain_choice``), recorded in each row.
    """
    extra = dict(extra or {})
    from hcvstr.analysis.routes import routes

    from hcvstr.cohort import run_protocol

    rows = []
    for seed in seeds:
        for name, agent in VARIANTS.items():
            t0 = time.perf_counter()
            proto = parse_protocol(DETOUR, source="tuning-detour.toml",
                                   overrides={"agent": {**agent, **extra},
                                              "cohort": {"seed": seed}})
            ds = run_protocol(proto)
            r = routes(ds)
            groups = [str(g) for g in ds["group"].values]
            for test, episode, success in (("A", TRAINING, "Y"),
                                           ("B", TRAINING + 2 + FREE_RUNS, "Z")):
                sel = r[r["episode"] == episode]
                for group in ("sham", "lesion"):
                    chosen = [str(x) for x, g in zip(sel["route_after_block"],
                                                     [groups[s] for s in sel["subject"]],
                                                     strict=True) if g == group]
                    rows.append({"study": "detour", "variant": name, "seed": seed, "test": test,
                                 "group": group, "success": success, "routes": chosen,
                                 "extra": extra})
            print(f"detour seed {seed} {name}: {time.perf_counter() - t0:.0f} s",
                  file=sys.stderr, flush=True)
    return rows


def targets(seeds: list[int]) -> list[dict]:
    """The tuning's 18 targets per variant and seed (textbook groups kept uniform)."""
    from hcvstr.studies import tuning

    plain = tuning.task_protocol
    rows = []
    for seed in seeds:
        for name, agent in VARIANTS.items():
            t0 = time.perf_counter()
            tuning.task_protocol = _uniform_textbook_protocol(plain)
            try:
                r = tuning.evaluate(agent, seed)
            finally:
                tuning.task_protocol = plain
            rows.append({"study": "targets", "variant": name, "seed": seed, "met": r["met"],
                         "of": r["of"], "targets": r["targets"],
                         "metrics": {k: round(v, 4) for k, v in r["metrics"].items()}})
            print(f"targets seed {seed} {name}: met {r['met']}/{r['of']} "
                  f"{time.perf_counter() - t0:.0f} s", file=sys.stderr, flush=True)
    return rows


def _uniform_textbook_protocol(plain):
    """:func:`hcvstr.studies.tuning.task_protocol` with the textbook groups kept uniform."""
    from hcvstr.studies.tuning import _REWARD_KEYS, TASK_DIR, tomllib

    def task_protocol(task, agent=None, seed=None):
        agent = dict(agent or {})
        path = TASK_DIR / f"{task}.toml"
        text = textbook_uniform(path.read_text(encoding="utf-8"))
        own = tomllib.loads(text)["maze"]
        overrides = {"maze": {k: v for k, v in agent.items()
                              if k in _REWARD_KEYS and k not in own},
                     "agent": {k: v for k, v in agent.items() if k not in _REWARD_KEYS}}
        if seed is not None:
            overrides["cohort"] = {"seed": int(seed)}
        return parse_protocol(text, source=str(path), overrides=overrides)

    return task_protocol


def harness(seeds: list[int]) -> list[dict]:
    """``certain_choice.py``'s per-rat measures, per variant (groups that keep uniform: once)."""
    import certain_choice as cc

    from hcvstr.rat import PRESETS
    from hcvstr.readers import reads
    from hcvstr.studies.tuning import TASK_DIR
    from hcvstr.task import run_subject

    rows = []
    for seed in seeds:
        for task in cc.N_RATS:
            for name, agent in VARIANTS.items():
                text = (TASK_DIR / f"{task}.toml").read_text(encoding="utf-8")
                for g, alg, more in cc.EXTRA[task]:
                    more = f", {more}" if more else ""
                    text += f'\n[[groups]]\nname = "{g}"\nagent = {{ algorithm = "{alg}"{more} }}\n'
                proto = parse_protocol(textbook_uniform(text), source=f"{task}.toml",
                                       overrides={"agent": agent, "cohort": {"seed": seed}})
                for g, spec in enumerate(proto.groups):
                    changes = (reads("replay_order", PRESETS[spec.algorithm])
                               and spec.algorithm not in TEXTBOOK)
                    if not changes and name != "off":
                        continue
                    t0 = time.perf_counter()
                    rats = [cc._per_rat(task, proto, run_subject(proto, g, s))
                            for s in range(cc.N_RATS[task])]
                    rows.append({"study": "harness", "task": task, "seed": seed,
                                 "group": spec.name, "algorithm": spec.algorithm,
                                 "variant": name if changes else "(uniform)",
                                 "rats": [{k: round(v, 4) if isinstance(v, float) else v
                                           for k, v in x.items()} for x in rats]})
                    print(f"harness {task} seed {seed} {spec.name} {rows[-1]['variant']}: "
                          f"{time.perf_counter() - t0:.0f} s", file=sys.stderr, flush=True)
    return rows


# -- rendering ------------------------------------------------------------------------------------

def _binom_p(k: int, n: int, p: float = 1 / 3) -> float:
    from scipy.stats import binomtest
    return binomtest(k, n, p, alternative="greater").pvalue if n else float("nan")


def _fisher_p(a: int, n_a: int, b: int, n_b: int) -> float:
    from scipy.stats import fisher_exact
    return fisher_exact([[a, n_a - a], [b, n_b - b]], alternative="greater").pvalue


def render_detour(rows: list[dict]) -> str:
    """Markdown: correct routes after the block per reading and test, pooled and per seed.

    One table per distinct ``extra`` (the side checks under other ``[agent]`` values).
    """
    rows = [r for r in rows if r["study"] == "detour"]
    extras = []
    for r in rows:
        if r.get("extra", {}) not in extras:
            extras.append(r.get("extra", {}))
    if len(extras) > 1:
        return "\n".join(render_detour([r for r in rows if r.get("extra", {}) == e])
                         for e in extras)
    if not rows:
        return ""
    seeds = sorted({r["seed"] for r in rows})
    extra = rows[0].get("extra", {})
    under = ("; with " + ", ".join(f"`{k} = {json.dumps(v)}`" for k, v in extra.items())
             if extra else "")
    out = [f"Detour tuning task{under}, {len(seeds)} root seeds ({seeds[0]}–{seeds[-1]}), "
           "10 rats a group: rats taking the correct route after meeting the block on the first "
           "test "
           "trial (A: path 2, Y; B: path 3, Z), pooled; seeds where the sham rule "
           "passes "
           "(binomial > 1/3 at 0.05, ≥ 7 of 10) and where sham > lesion (Fisher at 0.05).", "",
           "| replay | test | sham correct | lesion correct | sham: no route after the block | "
           "sham correct of those with a route | seeds sham rule passes | seeds sham > lesion | "
           "per seed: sham correct |",
           "|" + "---|" * 9]
    for v in VARIANTS:
        for test in ("A", "B"):
            sham = [r for r in rows if r["variant"] == v and r["test"] == test
                    and r["group"] == "sham"]
            les = [r for r in rows if r["variant"] == v and r["test"] == test
                   and r["group"] == "lesion"]
            if not sham:
                continue
            ok = {r["seed"]: sum(x == r["success"] for x in r["routes"]) for r in sham}
            n = {r["seed"]: len(r["routes"]) for r in sham}
            lok = {r["seed"]: sum(x == r["success"] for x in r["routes"]) for r in les}
            ln = {r["seed"]: len(r["routes"]) for r in les}
            none = sum(x == "" for r in sham for x in r["routes"])
            passes = sum(_binom_p(ok[s], n[s]) < 0.05 for s in ok)
            beats = sum(_fisher_p(ok[s], n[s], lok.get(s, 0), ln.get(s, 0)) < 0.05 for s in ok)
            out.append(f"| {v} | {test} | {sum(ok.values())}/{sum(n.values())} | "
                       f"{sum(lok.values())}/{sum(ln.values())} | {none} | "
                       f"{sum(ok.values())}/{sum(n.values()) - none} | "
                       f"{passes} of {len(ok)} | {beats} of {len(ok)} | "
                       f"{' / '.join(str(ok[s]) for s in sorted(ok))} |")
    return "\n".join(out) + "\n"


def render_targets(rows: list[dict]) -> str:
    """Markdown: the tuning targets met per seed and reading, per target, and the metrics."""
    rows = [r for r in rows if r["study"] == "targets"]
    if not rows:
        return ""
    seeds = sorted({r["seed"] for r in rows})
    names = list(rows[0]["targets"])
    out = ["The tuning's own targets (`hcvstr.studies.tuning`, its cohort sizes), met of "
           f"{rows[0]['of']} per seed:", "",
           "| seed | " + " | ".join(VARIANTS) + " |", "|" + "---|" * (len(VARIANTS) + 1)]
    by = {(r["variant"], r["seed"]): r for r in rows}
    for s in seeds:
        out.append(f"| {s} | " + " | ".join(
            str(by[(v, s)]["met"]) if (v, s) in by else "–" for v in VARIANTS) + " |")
    out += ["", "Per target, seeds met (of those run):", "",
            "| target | " + " | ".join(VARIANTS) + " |", "|" + "---|" * (len(VARIANTS) + 1)]
    for t in names:
        cells = []
        for v in VARIANTS:
            rs = [by[(v, s)] for s in seeds if (v, s) in by]
            cells.append(f"{sum(r['targets'][t] for r in rs)} of {len(rs)}")
        out.append(f"| {t} | " + " | ".join(cells) + " |")
    keys = ["maze_path_vte", "maze_path_dynaq", "maze_path_nocert", "maze_depth_fall",
            "maze_cert_rise", "dynmaze_path_vte", "dynmaze_path_dynaq", "reversal_learned",
            "reversal_depth_rise", "serial_acc_sham", "serial_acc_lesion",
            "serial_relearn_sham", "tmaze_sd_sweep", "tmaze_sd_nosweep"]
    out += ["", "Metrics, mean over the seeds:", "",
            "| metric | " + " | ".join(VARIANTS) + " |", "|" + "---|" * (len(VARIANTS) + 1)]
    for k in keys:
        cells = []
        for v in VARIANTS:
            vals = [by[(v, s)]["metrics"][k] for s in seeds if (v, s) in by]
            cells.append(f"{np.mean(vals):.3f}" if vals else "–")
        out.append(f"| {k} | " + " | ".join(cells) + " |")
    return "\n".join(out) + "\n"


#: Harness contrasts: (task, metric, (group, variant) A, B).
CONTRASTS = [
    ("tmaze", "sd", ("sweep", "on"), ("sweep", "off")),
    ("tmaze", "sd", ("sweep", "on-near"), ("sweep", "off")),
    ("maze", "path", ("vte-dyna-q", "on"), ("vte-dyna-q", "off")),
    ("maze", "path", ("vte-dyna-q", "on-near"), ("vte-dyna-q", "off")),
    ("maze", "path", ("vte-dyna-q", "on"), ("dyna-q-textbook", "(uniform)")),
    ("maze", "path", ("vte-dyna-q", "on-near"), ("dyna-q-textbook", "(uniform)")),
    ("maze", "path", ("vte-dyna-q", "off"), ("dyna-q-textbook", "(uniform)")),
    ("maze", "path", ("gated-dyna-q-textbook", "(uniform)"), ("vte-dyna-q", "on")),
    ("maze", "path", ("gated-no-sweep", "on"), ("vte-dyna-q", "on")),
    ("dynmaze", "path", ("vte-dyna-q", "on"), ("vte-dyna-q", "off")),
    ("dynmaze", "path", ("vte-dyna-q", "on-near"), ("vte-dyna-q", "off")),
    ("dynmaze", "path", ("vte-dyna-q", "on"), ("dyna-q-textbook", "(uniform)")),
    ("dynmaze", "path", ("vte-dyna-q", "off"), ("dyna-q-textbook", "(uniform)")),
    ("serial", "acc", ("sham", "on"), ("sham", "off")),
    ("serial", "acc", ("sham", "on-near"), ("sham", "off")),
    ("reversal", "learned", ("rat", "on"), ("rat", "off")),
    ("reversal", "learned", ("rat", "on-near"), ("rat", "off")),
]


def render_harness(rows: list[dict]) -> str:
    """Markdown: the harness's Welch contrasts and per-group means."""
    from scipy.stats import ttest_ind

    rows = [r for r in rows if r["study"] == "harness"]
    if not rows:
        return ""
    seeds = sorted({r["seed"] for r in rows})
    out = [f"`certain_choice.py`'s measures (its cohort sizes), seeds {', '.join(map(str, seeds))}"
           "; Welch over the rats pooled across seeds, two-sided, unadjusted:", "",
           "| task | metric | A | B | mean A | mean B | A − B | Welch p | seeds A < B |",
           "|" + "---|" * 9]

    def mean(rs, key):
        vals = [float(x[key]) for r in rs for x in r["rats"]]
        return float(np.mean(vals)) if vals else float("nan")

    for task, key, a, b in CONTRASTS:
        def pick(g, task=task):
            return [r for r in rows if r["task"] == task and (r["group"], r["variant"]) == g]
        ra, rb = pick(a), pick(b)
        if not ra or not rb:
            continue
        xa = [float(x[key]) for r in ra for x in r["rats"]]
        xb = [float(x[key]) for r in rb for x in r["rats"]]
        both = sorted({r["seed"] for r in ra} & {r["seed"] for r in rb})
        below = sum(mean([r for r in ra if r["seed"] == s], key)
                    < mean([r for r in rb if r["seed"] == s], key) for s in both)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            p = ttest_ind(xa, xb, equal_var=False).pvalue if np.std(xa) + np.std(xb) > 0 \
                else float("nan")
        out.append(f"| {task} | {key} | {a[0]} ({a[1]}) | {b[0]} ({b[1]}) | {np.mean(xa):.3f} | "
                   f"{np.mean(xb):.3f} | {np.mean(xa) - np.mean(xb):+.3f} | {p:.2g} | "
                   f"{below} of {len(both)} |")
    out += ["", "| task | group | variant | measure | mean | per seed |", "|" + "---|" * 6]
    first = {"tmaze": "sd", "reversal": "learned", "maze": "path", "dynmaze": "path",
             "serial": "acc"}
    keys = []
    for r in rows:
        k = (r["task"], r["group"], r["variant"])
        if k not in keys:
            keys.append(k)
    for task, group, v in keys:
        rs = [r for r in rows if (r["task"], r["group"], r["variant"]) == (task, group, v)]
        m = first[task]
        per = " / ".join(f"{mean([r for r in rs if r['seed'] == s], m):.2f}" for s in seeds
                         if any(r["seed"] == s for r in rs))
        out.append(f"| {task} | {group} | {v} | {m} | {mean(rs, m):.3f} | {per} |")
    return "\n".join(out) + "\n"


def main(argv=None) -> int:
    """Measure a study (``detour``, ``targets``, ``harness``) or ``render`` saved rows."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("what", choices=["detour", "targets", "harness", "render"])
    ap.add_argument("files", nargs="*", help="render: JSON files of rows")
    ap.add_argument("--seeds", type=int, nargs="+", default=list(range(777, 787)))
    ap.add_argument("--variants", nargs="+", default=list(VARIANTS))
    ap.add_argument("--json", help="append the rows to this file")
    ap.add_argument("--agent", default="{}", help="detour: further [agent] values (JSON) for "
                                                  "every reading, a side check")
    args = ap.parse_args(argv)
    if args.what == "render":
        rows = [r for name in args.files for r in json.load(open(name))]
        print("\n".join(x for x in (render_detour(rows), render_targets(rows),
                                     render_harness(rows)) if x))
        return 0
    for v in list(VARIANTS):
        if v not in args.variants:
            del VARIANTS[v]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", HcvstrWarning)
        if args.what == "detour":
            rows = detour(args.seeds, json.loads(args.agent))
        else:
            rows = {"targets": targets, "harness": harness}[args.what](args.seeds)
    if args.json:
        try:
            old = json.load(open(args.json))
        except FileNotFoundError:
            old = []
        with open(args.json, "w") as f:
            json.dump(old + rows, f, separators=(",", ":"))
    print(render_detour(rows) or render_targets(rows) or render_harness(rows))
    return 0


if __name__ == "__main__":
    sys.exit(main())
