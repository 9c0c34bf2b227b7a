"""Every figure of hcvstr's speed in one run: simulation, analysis, reproduction, memory, scale-out.

Usage::

    python benchmarks/run_all.py                          # this checkout (about 10 minutes)
    python benchmarks/run_all.py --compare /path/to/old   # interleaved with another checkout
    python benchmarks/run_all.py --skip reproduce         # leave out the slowest part

In order, each a fresh process of this checkout (and of ``--compare``'s, interleaved):

1. **simulation**: :mod:`bench_agents` — env-steps per CPU-second of every preset (the three
   model-free presets also against the minimal reference implementation), the memory of a
   100 × 100 maze × 40 rats, and a cohort's speed-up on a 2-worker Dask ``LocalCluster``;
2. **worlds**: :mod:`bench_worlds` — ``hcvstr validate`` of open 300², 1000², 3000² mazes
   (wall time, peak memory; target: 1000² under 5 s);
3. **run**: ``hcvstr run bett2012_spatial_reversal --jobs 2`` (a shipped protocol, timed; then
   ``--compare``'s), whose dataset the next step reads;
4. **analyze**: ``hcvstr analyze`` of that dataset (:mod:`bench_analysis`), 3 repeats;
5. **reproduce**: ``hcvstr reproduce huang2024 --jobs 2`` and ``hcvstr reproduce all --jobs 2``
   (:mod:`bench_analysis`), one repeat each.

Wall and CPU times are printed for each; CPU time is what to compare on a shared machine. The
speed and memory targets are printed beside the figures they concern.
"""

from __future__ import annotations

# basic
import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
PARTS = ("simulation", "worlds", "run", "analyze", "reproduce")


def _section(title: str) -> None:
    print(f"\n== {title} " + "=" * max(0, 90 - len(title)), flush=True)


def _python(script: str, *args: str) -> None:
    subprocess.run([sys.executable, str(HERE / script), *args], check=True)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--compare", type=Path, metavar="OTHER_TREE",
                    help="another checkout to interleave with")
    ap.add_argument("--skip", choices=PARTS, action="append", default=[],
                    help="leave out a part (repeatable)")
    ap.add_argument("--rounds", type=int, default=5, help="interleaved rounds per preset")
    args = ap.parse_args(argv)
    other = ["--compare", str(args.compare.resolve())] if args.compare else []
    against = ["--against", str(args.compare.resolve())] if args.compare else []
    print(f"hcvstr benchmarks of {ROOT}" + (f" against {args.compare}" if args.compare else "")
          + f"; {os.cpu_count()} cores, load average {os.getloadavg()[0]:.2f}", flush=True)
    t_all = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="hcvstr-bench-all-") as tmp:
        if "simulation" not in args.skip:
            _section("simulation: steps/s per preset, memory, Dask scale-out (bench_agents.py)")
            _python("bench_agents.py", "--rounds", str(args.rounds), *other)
        if "worlds" not in args.skip:
            _section("worlds: hcvstr validate of open N x N mazes (bench_worlds.py)")
            _python("bench_worlds.py", "--timeout", "120", *other)
        nc = Path(tmp) / "bett2012_spatial_reversal.nc"
        if "run" not in args.skip or "analyze" not in args.skip:
            _section("run: hcvstr run bett2012_spatial_reversal --jobs 2")
            trees = {"this": ROOT} | ({"old": args.compare.resolve()} if args.compare else {})
            for name, tree in trees.items():       # (interleaved with --compare's tree)
                env = {**os.environ, "PYTHONPATH": str(tree)}
                out = nc if name == "this" else Path(tmp) / f"{name}-run.nc"
                t0, c0 = time.perf_counter(), _children_cpu()
                subprocess.run([sys.executable, "-m", "hcvstr", "run",
                                "bett2012_spatial_reversal", "-o", str(out), "--jobs", "2",
                                "--quiet", "--force"], check=True, env=env, cwd=tree,
                               stdout=subprocess.DEVNULL)
                print(f"run {name} ({tree}): wall {time.perf_counter() - t0:.2f} s, cpu "
                      f"{_children_cpu() - c0:.2f} s", flush=True)
        if "analyze" not in args.skip:
            _section("analyze: the Bett spatial-reversal dataset (target: under 5 s warm)")
            _python("bench_analysis.py", "analyze", str(nc), "--repeats", "3", *against)
        if "reproduce" not in args.skip:
            _section("reproduce huang2024 --jobs 2 (target: under 60 s on 2 cores)")
            _python("bench_analysis.py", "reproduce", "huang2024", "--repeats", "1", *against)
            _section("reproduce all --jobs 2 (target: under 75 s on 2 cores)")
            _python("bench_analysis.py", "reproduce", "all", "--repeats", "1", *against)
    print(f"\nall benchmarks: {time.perf_counter() - t_all:.0f} s", flush=True)
    return 0


def _children_cpu() -> float:
    t = os.times()
    return t.children_user + t.children_system


if __name__ == "__main__":
    sys.exit(main())
