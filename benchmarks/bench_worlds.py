"""Big mazes: ``hcvstr validate`` of open N × N mazes, wall time and peak memory, and where it goes.

Usage::

    python benchmarks/bench_worlds.py                      # 300², 1000², 3000²
    python benchmarks/bench_worlds.py --sizes 300,1000 --compare /path/to/old/checkout
    python benchmarks/bench_worlds.py --profile 1000       # cProfile of one validate

Each maze is open: a border of ``#``, ``S`` in the top-left corner, the goal ``G`` in the
bottom-right one (:func:`open_maze`), one group of 2 vte-dyna-q rats. Each ``validate`` runs in
a fresh process (``python -m hcvstr validate``, its own interpreter start included, as a user
runs it): wall time, and peak resident set size (the child's own ``VmHWM``). With
``--compare`` the other checkout's validate of the same file runs right after this one's
(interleaved), with a ``--timeout`` (the per-cell loops took minutes for 3000²). Target:
1000² under 5 s.

The first validate of a checkout compiles the breadth-first search and the successor table
(numba, cached afterwards); a warm-up validate of a small maze runs first.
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

#: Run in the child: validate, then print the peak resident set size (Linux VmHWM) on stderr.
_CHILD = """
import runpy, sys
sys.argv = ["hcvstr", "validate", sys.argv[1]]
try:
    runpy.run_module("hcvstr", run_name="__main__")
except SystemExit as e:
    code = e.code
else:
    code = 0
with open("/proc/self/status") as f:
    hwm = next((int(ln.split()[1]) * 1024 for ln in f if ln.startswith("VmHWM:")), -1)
print(f"PEAK_RSS {hwm}", file=sys.stderr)
sys.exit(code)
"""


def open_maze(n: int) -> str:
    """An open n × n maze: a border of ``#``, ``S`` at (1, 1), ``G`` at (n-2, n-2)."""
    inner = "#" + "." * (n - 2) + "#"
    rows = ["#" * n] + [inner] * (n - 2) + ["#" * n]
    rows[1] = "#S" + rows[1][2:]
    rows[n - 2] = rows[n - 2][:n - 2] + "G#"
    return "\n".join(rows)


def open_protocol(n: int) -> str:
    """A protocol of one group of 2 rats, 10 episodes, in :func:`open_maze` ``(n)``."""
    return f'''[protocol]
name = "open-{n}x{n}"
description = "an open {n} x {n} maze (benchmarks/bench_worlds.py)"
[maze]
layout = """
{open_maze(n)}
"""
[[phases]]
name = "train"
episodes = 10
goal = "G"
[[groups]]
name = "rats"
agent = {{ algorithm = "vte-dyna-q" }}
[cohort]
subjects = 2
seed = 1
'''


def validate(tree: Path, path: Path, timeout: float) -> dict:
    """Wall time, peak RSS and exit status of ``hcvstr validate path`` with ``tree``'s code."""
    env = {**os.environ, "PYTHONPATH": str(tree)}
    t0 = time.perf_counter()
    try:
        r = subprocess.run([sys.executable, "-c", _CHILD, str(path)], env=env, cwd=tree,
                           capture_output=True, text=True, timeout=timeout)
    except subprocess.TimeoutExpired:
        return {"wall_s": None, "peak_rss": None, "status": f"still running after {timeout:.0f} s"}
    wall = time.perf_counter() - t0
    peak = next((int(ln.split()[1]) for ln in r.stderr.splitlines()
                 if ln.startswith("PEAK_RSS ")), None)
    memory = next((ln.strip() for ln in r.stdout.splitlines() if "memory: one rat" in ln), "")
    return {"wall_s": wall, "peak_rss": peak, "status": f"exit {r.returncode}",
            "memory": memory, "stderr": [ln for ln in r.stderr.splitlines()
                                         if not ln.startswith("PEAK_RSS ")]}


def _fmt(res: dict) -> str:
    if res["wall_s"] is None:
        return res["status"]
    return (f"{res['wall_s']:6.2f} s, peak RSS {res['peak_rss'] / 2**20:7.0f} MB "
            f"({res['status']})")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", default="300,1000,3000", help="maze sides, comma-separated")
    ap.add_argument("--compare", type=Path, metavar="OTHER_TREE",
                    help="another checkout, interleaved")
    ap.add_argument("--timeout", type=float, default=300, help="seconds per validate")
    ap.add_argument("--profile", type=int, metavar="N", help="cProfile one validate of N × N")
    args = ap.parse_args(argv)
    trees = {"this": ROOT} | ({"other": args.compare.resolve()} if args.compare else {})
    with tempfile.TemporaryDirectory(prefix="hcvstr-bench-worlds-") as tmp:
        if args.profile:
            path = Path(tmp) / f"open{args.profile}.toml"
            path.write_text(open_protocol(args.profile))
            subprocess.run([sys.executable, "-m", "cProfile", "-s", "tottime", "-m", "hcvstr",
                            "validate", str(path)], env={**os.environ, "PYTHONPATH": str(ROOT)},
                           cwd=ROOT, check=False)
            return 0
        warm = Path(tmp) / "warm.toml"
        warm.write_text(open_protocol(20))
        for tree in trees.values():
            validate(tree, warm, args.timeout)
        print(f"hcvstr validate of open N x N mazes ({os.cpu_count()} cores, load average "
              f"{os.getloadavg()[0]:.2f}); target: 1000 x 1000 under 5 s", flush=True)
        for n in (int(s) for s in args.sizes.split(",")):
            path = Path(tmp) / f"open{n}.toml"
            path.write_text(open_protocol(n))
            for name, tree in trees.items():
                res = validate(tree, path, args.timeout)
                print(f"{n:5d} x {n:<5d} {name:5s}: {_fmt(res)}", flush=True)
                if name == "this" and res.get("memory"):
                    print(f"              {res['memory']}", flush=True)
                for line in res.get("stderr", [])[-1:]:
                    print(f"              stderr: {line}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
