"""Wall and CPU time of ``hcvstr analyze`` and ``hcvstr reproduce``, each a fresh process.

Usage::

    python benchmarks/bench_analysis.py analyze RESULT.nc [--repeats R] [--jobs N]
                                        [--against OLD_TREE]
    python benchmarks/bench_analysis.py reproduce huang2024|bett2012|all [--repeats R]
                                        [--jobs N] [--against OLD_TREE]

Each repeat runs ``python -m hcvstr analyze`` (or ``reproduce``) of this tree as a fresh
process (imports included: what a user waits for) into a temporary directory, and prints its
wall time and its CPU time (user + system of the process and every process it waited for,
``resource.getrusage(RUSAGE_CHILDREN)``); then the median over the repeats. CPU time is the
figure to compare on a shared machine: other jobs stretch the wall time, not the CPU time.
With ``--against OLD_TREE`` (e.g. a checkout of the previous commit) the same command of that
tree runs interleaved with this one's, one repeat each in turn, so both see the same load.

Targets (the speeds the performance work aimed at): ``analyze`` of the shipped Bett
spatial-reversal dataset (20 rats × 300 trials) under 5 s warm; ``reproduce huang2024 --jobs 2``
under 60 s and ``reproduce all`` under 75 s on a 2-core machine, warm (numba's on-disk cache
filled by an earlier run).
"""

from __future__ import annotations

# basic
import argparse
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _children_cpu() -> float:
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def timed(tree: Path, args: list[str]) -> tuple[float, float]:
    """``(wall_s, cpu_s)`` of ``python -m hcvstr ARGS`` run from ``tree``."""
    env = {**os.environ, "PYTHONPATH": str(tree)}
    c0, t0 = _children_cpu(), time.perf_counter()
    subprocess.run([sys.executable, "-m", "hcvstr", *args], cwd=tree, env=env, check=True,
                   stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    return time.perf_counter() - t0, _children_cpu() - c0


def _command(what: str, target: str, out: Path, jobs: int, tree: Path) -> list[str]:
    if what == "analyze":
        args = ["analyze", str(Path(target).resolve()), "-o", str(out), "--force"]
        # a tree from before `analyze --jobs` runs its steps serially
        if "--jobs N" in (tree / "hcvstr" / "cli.py").read_text(encoding="utf-8").split(
                "hcvstr analyze", 1)[1].split("\n", 1)[0]:
            args += ["--jobs", str(jobs)]
        return args
    return ["reproduce", target, "-o", str(out), "--jobs", str(jobs), "--force"]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("what", choices=("analyze", "reproduce"))
    ap.add_argument("target", help="RESULT.nc for analyze; huang2024, bett2012 or all")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--against", type=Path, metavar="OLD_TREE",
                    help="also time this tree's hcvstr, interleaved")
    args = ap.parse_args(argv)
    trees = {"this": ROOT} | ({"old": args.against.resolve()} if args.against else {})
    times: dict[str, list[tuple[float, float]]] = {k: [] for k in trees}
    print(f"{args.what} {args.target} --jobs {args.jobs}; load average "
          f"{os.getloadavg()[0]:.2f}, {os.cpu_count()} cores")
    with tempfile.TemporaryDirectory(prefix="hcvstr-bench-") as tmp:
        for rep in range(args.repeats):
            for name, tree in trees.items():
                out = Path(tmp) / f"{name}-{rep}"
                wall, cpu = timed(tree, _command(args.what, args.target, out, args.jobs, tree))
                times[name].append((wall, cpu))
                print(f"  {name:4s} repeat {rep + 1}: wall {wall:6.2f} s  cpu {cpu:6.2f} s",
                      flush=True)
    for name, ts in times.items():
        wall = statistics.median(w for w, _ in ts)
        cpu = statistics.median(c for _, c in ts)
        print(f"{args.what} {name} ({trees[name]}): median wall {wall:.2f} s, cpu {cpu:.2f} s "
              f"over {len(ts)} repeats")
    return 0


if __name__ == "__main__":
    sys.exit(main())
