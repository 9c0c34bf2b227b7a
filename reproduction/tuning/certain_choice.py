"""What a certain rat should do, and what the certainty gate does without a sweep, on tuning tasks.

Runs the tuning tasks of :mod:`hcvstr.studies.tuning` (unshipped mazes; root seeds that are not
the shipped protocols') with the gated presets appended as groups (appended, so that every
existing group's rats keep their generators), under ``certain_choice`` = each of ``--choices``.
Groups whose preset does not read ``certain_choice`` (no gate) run once, under the default.
Per rat: the final path and its within-rat SD, goal reaching, reversal success and serial-reversal
accuracy. Writes JSON (``--json``) and prints the markdown tables (``--render``).

Usage::

    cd reproduction/tuning && PYTHONPATH=$PWD/../.. python certain_choice.py \\
        --seeds 777 778 779 780 781 782 783 784 785 786 --json certain-choice.json
    PYTHONPATH=$PWD/../.. python certain_choice.py --render certain-choice.json
"""

from __future__ import annotations

import argparse
import json
import sys
import time
import warnings

import numpy as np

from hcvstr.params import AgentParams, HcvstrWarning
from hcvstr.protocol import parse_protocol
from hcvstr.rat import PRESETS
from hcvstr.readers import reads
from hcvstr.studies.tuning import TASK_DIR
from hcvstr.task import run_subject

#: Textbook Dyna-Q's settings (Sutton & Barto 2018, section 8.2): a last-outcome model and
#: sampled one-step replay at alpha (replay_alpha = alpha = 0.1).
TEXTBOOK = 'replay_backup = "sample", replay_alpha = 0.1, model_memory = 1'
#: The paper's model with textbook replay: sampled one-step backups at alpha.
SAMPLED = 'replay_backup = "sample", replay_alpha = 0.1'
#: Groups appended to each tuning task: (name, algorithm, further [agent] keys as TOML).
EXTRA = {
    "tmaze": [("gated-no-sweep", "gated-no-sweep", "")],
    "reversal": [("gated-no-sweep", "gated-no-sweep", "")],
    "maze": [("no-sweep", "no-sweep", ""), ("gated-no-sweep", "gated-no-sweep", ""),
             ("gated-dyna-q", "gated-dyna-q", ""), ("dyna-q-textbook", "dyna-q", TEXTBOOK),
             ("gated-dyna-q-textbook", "gated-dyna-q", TEXTBOOK),
             ("vte-dyna-q-sampled", "vte-dyna-q", SAMPLED)],
    "dynmaze": [("no-sweep", "no-sweep", ""), ("gated-no-sweep", "gated-no-sweep", ""),
                ("gated-dyna-q", "gated-dyna-q", ""), ("dyna-q-textbook", "dyna-q", TEXTBOOK),
                ("gated-dyna-q-textbook", "gated-dyna-q", TEXTBOOK),
                ("vte-dyna-q-sampled", "vte-dyna-q", SAMPLED)],
    "serial": [("gated-sham", "gated-no-sweep", "")],
}
#: Rats per group and task (short cohorts).
N_RATS = {"tmaze": 10, "reversal": 10, "maze": 5, "dynmaze": 5, "serial": 8}


def _protocol(task: str, choice: str, seed: int):
    text = (TASK_DIR / f"{task}.toml").read_text(encoding="utf-8")
    for name, algorithm, more in EXTRA[task]:
        more = f", {more}" if more else ""
        text += f'\n[[groups]]\nname = "{name}"\nagent = {{ algorithm = "{algorithm}"{more} }}\n'
    return parse_protocol(text, source=f"{task}.toml", overrides={
        "agent": {"certain_choice": choice}, "cohort": {"seed": seed}})


def _per_rat(task: str, proto, run) -> dict:
    ep = run.episodes
    path = np.asarray(ep["path_length"], float)
    reached = np.asarray(ep["reached_goal"], bool)
    if task == "tmaze":
        return {"path": float(path[20:].mean()), "sd": float(path[20:].std())}
    if task == "reversal":
        switch = proto.phase_offsets[1]
        return {"learned": bool(reached[-10:].all()), "path_end": float(path[-10:].mean()),
                "first_b": int(np.argmax(reached[switch:])) if reached[switch:].any() else -1}
    if task in ("maze", "dynmaze"):
        tail = proto.n_episodes // 10
        return {"path": float(path[-tail:].mean()), "sd": float(path[-tail:].std()),
                "reach": float(reached[-tail:].mean())}
    correct = np.asarray(ep["choice"] == ep["goal"])
    return {"acc": float(correct.mean())}


def measure(seeds: list[int], choices: list[str]) -> list[dict]:
    """One row per (task, seed, group, certain_choice): the per-rat values."""
    rows = []
    for seed in seeds:
        for task in N_RATS:
            for choice in choices:
                proto = _protocol(task, choice, seed)
                for g, spec in enumerate(proto.groups):
                    gates = reads("certain_choice", PRESETS[spec.algorithm])
                    if not gates and choice != AgentParams().certain_choice:
                        continue             # does not read it: the default's run stands
                    t0 = time.perf_counter()
                    rats = [_per_rat(task, proto, run_subject(proto, g, s))
                            for s in range(N_RATS[task])]
                    rows.append({"task": task, "seed": seed, "group": spec.name,
                                 "algorithm": spec.algorithm,
                                 "certain_choice": choice if gates else "(not read)",
                                 "rats": rats})
                    print(f"{task} seed {seed} {spec.name} {rows[-1]['certain_choice']}: "
                          f"{time.perf_counter() - t0:.0f} s", file=sys.stderr, flush=True)
    return rows


def _rounded(row: dict) -> dict:
    """A row with its per-rat floats at 4 decimals (the file's precision)."""
    return {**row, "rats": [{k: round(v, 4) if isinstance(v, float) else v for k, v in x.items()}
                            for x in row["rats"]]}


def _mean(rows, key):
    vals = [r[key] for row in rows for r in row["rats"]]
    return float(np.mean(vals)) if vals else float("nan")


def render(rows: list[dict]) -> str:
    """Markdown: per task, group and choice, pooled over seeds, and per seed."""
    seeds = sorted({r["seed"] for r in rows})
    out = []
    cols = {"tmaze": [("path", "path, ep. ≥ 20"), ("sd", "within-rat SD")],
            "reversal": [("learned", "relearned (all of last 10)"),
                         ("path_end", "path, last 10"), ("first_b", "trials to first B")],
            "maze": [("path", "final path (last 10 %)"), ("sd", "within-rat SD"),
                     ("reach", "reach")],
            "dynmaze": [("path", "final path (last 10 %)"), ("sd", "within-rat SD"),
                        ("reach", "reach")],
            "serial": [("acc", "accuracy")]}
    for task, cs in cols.items():
        sel = [r for r in rows if r["task"] == task]
        if not sel:
            continue
        out += [f"### {task} ({N_RATS[task]} rats a group, seeds {', '.join(map(str, seeds))})",
                "",
                "| group | certain_choice | " + " | ".join(t for _, t in cs) +
                " | between-rat SD of the first | per seed: " + cs[0][1] + " |",
                "|" + "---|" * (len(cs) + 4)]
        keys = []
        for r in sel:
            k = (r["group"], r["certain_choice"])
            if k not in keys:
                keys.append(k)
        for group, choice in keys:
            rs = [r for r in sel if (r["group"], r["certain_choice"]) == (group, choice)]
            first = [x[cs[0][0]] for r in rs for x in r["rats"]]
            per_seed = []
            for s in seeds:
                one = [r for r in rs if r["seed"] == s]
                per_seed.append(f"{_mean(one, cs[0][0]):.2f}" if one else "–")
            out.append(f"| {group} | {choice} | " +
                       " | ".join(f"{_mean(rs, k):.3f}" for k, _ in cs) +
                       f" | {np.std(first):.3f} | {' / '.join(per_seed)} |")
        out.append("")
    return "\n".join(out)


#: The contrasts reported: (task, metric, (group, certain_choice) A, B); "<" means A below B.
GIP, DEF, NR = "greedy-if-paid", "epsilon-greedy", "(not read)"
CONTRASTS = [
    ("tmaze", "path", ("sweep", GIP), ("nosweep", NR)),
    ("tmaze", "sd", ("sweep", GIP), ("nosweep", NR)),
    ("tmaze", "sd", ("sweep", DEF), ("nosweep", NR)),
    ("tmaze", "sd", ("gated-no-sweep", GIP), ("sweep", GIP)),
    ("maze", "path", ("vte-dyna-q", GIP), ("vte-dyna-q", DEF)),
    ("maze", "path", ("vte-dyna-q", GIP), ("dyna-q", NR)),
    ("maze", "path", ("vte-dyna-q", DEF), ("dyna-q", NR)),
    ("maze", "path", ("vte-dyna-q", GIP), ("dyna-q-textbook", NR)),
    ("maze", "path", ("gated-dyna-q-textbook", GIP), ("vte-dyna-q", GIP)),
    ("maze", "path", ("vte-dyna-q-sampled", GIP), ("dyna-q-textbook", NR)),
    ("maze", "path", ("gated-dyna-q-textbook", GIP), ("vte-dyna-q-sampled", GIP)),
    ("maze", "sd", ("vte-dyna-q", GIP), ("dyna-q", NR)),
    ("maze", "path", ("gated-dyna-q", GIP), ("vte-dyna-q", GIP)),
    ("maze", "path", ("gated-no-sweep", GIP), ("vte-dyna-q", GIP)),
    ("maze", "path", ("vte-dyna-q", "scaled-epsilon"), ("vte-dyna-q", DEF)),
    ("dynmaze", "path", ("vte-dyna-q", GIP), ("vte-dyna-q", DEF)),
    ("dynmaze", "path", ("vte-dyna-q", GIP), ("dyna-q", NR)),
    ("dynmaze", "path", ("vte-dyna-q", DEF), ("dyna-q", NR)),
    ("dynmaze", "path", ("vte-dyna-q", GIP), ("dyna-q-textbook", NR)),
    ("dynmaze", "path", ("gated-dyna-q-textbook", GIP), ("vte-dyna-q", GIP)),
    ("dynmaze", "path", ("vte-dyna-q-sampled", GIP), ("dyna-q-textbook", NR)),
    ("dynmaze", "path", ("gated-dyna-q-textbook", GIP), ("vte-dyna-q-sampled", GIP)),
    ("dynmaze", "path", ("gated-dyna-q", GIP), ("vte-dyna-q", GIP)),
    ("dynmaze", "path", ("gated-no-sweep", GIP), ("vte-dyna-q", GIP)),
    ("serial", "acc", ("sham", GIP), ("sham", DEF)),
    ("serial", "acc", ("sham", "greedy"), ("sham", DEF)),
    ("serial", "acc", ("gated-sham", GIP), ("sham", GIP)),
]


def contrasts(rows: list[dict]) -> str:
    """Welch tests of the :data:`CONTRASTS` over the rats pooled across seeds; seeds A < B.

    Two-sided, unadjusted; "seeds A < B" counts the seeds in which A's mean is below B's.
    """
    from scipy.stats import ttest_ind

    out = ["| task | metric | A | B | mean A | mean B | A − B | Welch p | seeds A < B |",
           "|" + "---|" * 9]
    for task, key, a, b in CONTRASTS:
        def pick(g, task=task):
            return [r for r in rows if r["task"] == task
                    and (r["group"], r["certain_choice"]) == g]
        ra, rb = pick(a), pick(b)
        if not ra or not rb:
            continue
        xa = [x[key] for r in ra for x in r["rats"]]
        xb = [x[key] for r in rb for x in r["rats"]]
        seeds = sorted({r["seed"] for r in ra} & {r["seed"] for r in rb})
        below = sum(_mean([r for r in ra if r["seed"] == s], key)
                    < _mean([r for r in rb if r["seed"] == s], key) for s in seeds)
        with warnings.catch_warnings():       # nearly identical samples (SD 0 in the T-maze)
            warnings.simplefilter("ignore", RuntimeWarning)
            p = ttest_ind(xa, xb, equal_var=False).pvalue if np.std(xa) + np.std(xb) > 0 \
                else float("nan")
        out.append(f"| {task} | {key} | {a[0]} ({a[1]}) | {b[0]} ({b[1]}) | {np.mean(xa):.3f} | "
                   f"{np.mean(xb):.3f} | {np.mean(xa) - np.mean(xb):+.3f} | {p:.2g} | "
                   f"{below} of {len(seeds)} |")
    return "\n".join(out) + "\n"


def main(argv=None) -> int:
    """Measure (``--seeds``, ``--choices``, ``--tasks``) or ``--render`` saved rows."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--seeds", type=int, nargs="+", default=[777, 778, 779, 780, 781])
    ap.add_argument("--choices", nargs="+", default=["epsilon-greedy", "greedy", "greedy-if-paid",
                                                      "scaled-epsilon", "scaled-epsilon-if-paid"])
    ap.add_argument("--tasks", nargs="+", default=list(N_RATS))
    ap.add_argument("--json", help="write the rows here (appending to a file's rows)")
    ap.add_argument("--render", nargs="+", help="print the tables of these JSON files")
    args = ap.parse_args(argv)
    if args.render:
        rows = [r for name in args.render for r in json.load(open(name))]
        print(contrasts(rows))
        print(render(rows))
        return 0
    for t in list(N_RATS):
        if t not in args.tasks:
            del N_RATS[t]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", HcvstrWarning)
        rows = measure(args.seeds, args.choices)
    if args.json:
        try:
            old = json.load(open(args.json))
        except FileNotFoundError:
            old = []
        with open(args.json, "w") as f:
            json.dump(old + [_rounded(r) for r in rows], f, separators=(",", ":"))
    print(render(rows))
    return 0


if __name__ == "__main__":
    sys.exit(main())
