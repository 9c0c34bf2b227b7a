"""Speed and scale of the simulation: env-steps/s per preset, memory, Dask scale-out, in one run.

Usage::

    python benchmarks/bench_agents.py                       # everything, this checkout only
    python benchmarks/bench_agents.py --compare /work/wt/b9 # and interleaved with another checkout
    python benchmarks/bench_agents.py --only speed --rounds 21
    python benchmarks/bench_agents.py --only speed --general-loop  # what the habit variant buys
    python benchmarks/bench_agents.py --check               # the reference reproduces hcvstr

**Speed** (env-steps per CPU-second, ``time.process_time``): one rat on one core in a 30×30 maze
with walls, episodes of at most 2000 steps in blocks of 50 at ε = 0.1, the rat learning throughout;
textbook Dyna-Q and Dyna-Q+ (``dyna-q-plus``, with its default κ) replay 20 times per step, the
other presets use the documented defaults. Compilation is excluded (a warm-up episode first). What
is compared runs in one process, interleaved: in each round every contestant does the same work
(the same seed, the same episodes, bit for bit), in alternating order; a round's ratios are paired,
and the median over rounds is printed, so that a busy machine moves the rates more than the ratios.
The contestants are this checkout (``hcvstr``), optionally another checkout (``--compare``, loaded
under another package name; the rounds are repeated in a fresh process with the other checkout's
code loaded first, and the two ratios' geometric mean printed, :func:`balanced_compare`), and for
SARSA, Q-learning and Dyna-Q the minimal reference implementation of the same work
(:mod:`reference_model_free`), and this checkout once more with
the ventral striatum lesioned (``no-certainty``: the same decisions, bit for bit, without the
softmax certainty every decision computes for the dataset's ``certainty_mean``,
``deliberation_fraction`` and events), which shows what that certainty costs. With
``--general-loop``, every preset that runs through the episode loop's habit variant (no sweep,
habit values: :func:`hcvstr.rat.specialises`) runs once more through its general variant
(``general-loop``: the same work, bit for bit), which shows what the compile-time
specialisation buys (docs/architecture.md, "One episode loop"). Targets (of the
performance work): dyna-q ≥ 1,000,000 and vte-dyna-q ≥ 300,000 env-steps/s on an idle core;
SARSA and Q-learning within 1.5× of the reference, Dyna-Q within 1.1×.

**Memory**: a cohort of 40 rats in a 100 × 100 maze (``vte-dyna-q``, the largest state),
run in a fresh process: the peak resident set size, and the arrays one rat allocates (the memory
target: < 1 GB).

**Scale-out**: the same cohort of rats run by :func:`hcvstr.cohort.run_cohort` on a Dask
``LocalCluster`` of 1 and of 2 workers (goal: ≥ 1.8× on 2 cores); the load average is printed
beside it, since other processes take cores from the workers, and the machine's own ceiling,
the same work in two plain processes against one (on the 2-core VM this was measured on, each
process runs about a third slower while the other is busy, so the ceiling is about 1.5×).
"""

from __future__ import annotations

import argparse
import dataclasses
import hashlib
import importlib.util
import json
import math
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
import warnings
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
sys.path.insert(0, str(HERE.parent))

from reference_model_free import ReferenceAgent  # noqa: E402

import hcvstr  # noqa: E402  (this checkout)

MODEL_FREE = ("sarsa", "q-learning", "dyna-q")


def maze_30() -> str:
    """A 30×30 walled maze: border, four interior walls with gaps, start and goal far apart."""
    return maze(30)


def maze(n: int, marks: bool = False) -> str:
    """An n×n walled maze (n ≥ 30): border, three walls with gaps, a stub, S and G far apart.

    With ``marks`` the wall gaps are marked ``C``, the choice points whose decisions are events
    (as in the shipped obstacle mazes); unmarked, every cell with more than two open neighbours
    is one, nearly the whole maze (the speed benchmark's maze, as before).
    """
    g = [["." for _ in range(n)] for _ in range(n)]
    for i in range(n):
        g[0][i] = g[n - 1][i] = g[i][0] = g[i][n - 1] = "#"
    a, b, c = (n * 8) // 30, (n * 16) // 30, (n * 23) // 30
    for x in range(1, n - 8):       # horizontal wall, gap on the right
        g[a][x] = "#"
    for x in range(8, n - 1):       # horizontal wall, gap on the left
        g[b][x] = "#"
    for x in range(1, n - 8):
        g[c][x] = "#"
    for y in range(c - 4, c):       # a vertical stub
        g[y][n // 2 - 1] = "#"
    if marks:
        for row, gap in ((a, range(n - 8, n - 1)), (b, range(1, 8)), (c, range(n - 8, n - 1))):
            for x in gap:
                g[row][x] = "C"
    g[n - 3][2] = "S"
    g[3][n - 3] = "G"
    return "\n".join("".join(r) for r in g)


def load_checkout(root: Path, name: str):
    """Import another checkout's ``hcvstr`` package under the name ``name`` (same process).

    The package is imported from a copy in the temporary directory (kept between runs, keyed
    on its sources): numba's cache index records the package name, so compiling the checkout
    in place under another name would spoil its cache for normal runs.
    """
    src = root / "hcvstr"
    digest = hashlib.sha256(b"".join(f.read_bytes() for f in sorted(src.glob("*.py"))))
    pkg = Path(tempfile.gettempdir()) / f"hcvstr-bench-{digest.hexdigest()[:12]}" / "hcvstr"
    if not pkg.exists():
        shutil.copytree(src, pkg, ignore=shutil.ignore_patterns("__pycache__"))
    spec = importlib.util.spec_from_file_location(name, pkg / "__init__.py",
                                                  submodule_search_locations=[str(pkg)])
    mod = importlib.util.module_from_spec(spec)
    sys.modules[name] = mod
    spec.loader.exec_module(mod)
    return mod


class _Contestant:
    """Runs the benchmark's work with one implementation."""

    def __init__(self, label: str, make):
        self.label, self.make = label, make

    def work(self, preset: str, seed: int, blocks: int) -> tuple[int, float]:
        agent = self.make(preset, seed)
        agent.run(["G"], epsilons=[0.5])                    # warm-up (and compile once)
        t0 = time.process_time()
        n = 0
        for _ in range(blocks):                             # blocks of 50 episodes, ε = 0.1
            out = agent.run(["G"] * 50, epsilons=[0.1] * 50)
            n += int((out.episodes if hasattr(out, "episodes") else out)["steps"].sum())
        return n, time.process_time() - t0


def _hcvstr_contestant(label: str, pkg, lesion: dict | None = None,
                       specialise: bool = True) -> _Contestant:
    # the values this checkout's rat of the preset runs with (its own defaults included) for
    # every parameter the other checkout knows, so that both do the same work when a default
    # has changed since (e.g. beta, or dyna-q's textbook defaults)
    known = {f.name for f in dataclasses.fields(pkg.AgentParams)}

    def make(preset, seed):
        ours = _effective(preset)
        params = {f.name: getattr(ours, f.name) for f in dataclasses.fields(ours)
                  if f.name in known}
        world = pkg.GridWorld(maze_30(), rewards={"max_steps": 2000})
        with warnings.catch_warnings():     # every parameter is passed, read or not
            warnings.simplefilter("ignore", UserWarning)
            rat = pkg.Rat(world, preset, params, lesion, rng=np.random.default_rng(seed))
        if not specialise:
            rat.specialise = False          # the general variant of the episode loop
        return rat
    return _Contestant(label, make)


def _runs_habit_variant(preset: str) -> bool:
    """Whether this checkout runs the benchmark's rat of ``preset`` through the habit variant."""
    from hcvstr.rat import specialises
    rat = _hcvstr_contestant("probe", hcvstr).make(preset, 0)
    return rat.specialise and specialises(rat._settings())


def _effective(preset: str):
    """The parameters hcvstr's rat of ``preset`` runs with, given ``n_plan = 20`` (the preset's
    own defaults included: the reference does the same work, the textbook Dyna-Q's included)."""
    return hcvstr.PRESETS[preset].params(hcvstr.AgentParams(n_plan=20))


def _reference_contestant() -> _Contestant:
    def make(preset, seed):
        world = hcvstr.GridWorld(maze_30(), rewards={"max_steps": 2000})
        return ReferenceAgent(world, preset, _effective(preset),
                              rng=np.random.default_rng(seed))
    return _Contestant("reference", make)


#: ``--results-differ``: the ``--compare`` checkout is a version whose results differ on purpose
#: (its rats take other paths), so the contestants' step counts may differ by up to this share;
#: the rates are per environment step, so they stay comparable, and the largest difference is
#: printed with the rates.
RESULTS_DIFFER_TOLERANCE = 0.05


def bench_speed(presets, rounds: int, compare: Path | None, other_first: bool = False,
                general_loop: bool = False, results_differ: bool = False) -> dict:
    """Interleaved rounds; per preset the median rate of each contestant and paired ratios.

    ``other_first``: the ``--compare`` checkout leads each preset's first round, so its compiled
    code is loaded into the process before this checkout's (see :func:`balanced_compare`).
    ``general_loop``: the presets that run through the episode loop's habit variant run once
    more through its general variant (``general-loop``, ``Rat.specialise = False``: the same
    work, bit for bit), which shows what the compile-time specialisation buys.
    """
    contestants = [_hcvstr_contestant("hcvstr", hcvstr)]
    other = None
    if compare is not None:
        other = load_checkout(compare, "hcvstr_compare")
        contestants.append(_hcvstr_contestant(f"compare({compare.name})", other))
        if other_first:
            contestants.reverse()
    ref = _reference_contestant()
    # the model-free presets once more without the ventral striatum's certainty (a lesion that
    # changes no decision of theirs): what the certainty the dataset records costs per step
    no_cert = _hcvstr_contestant("no-certainty", hcvstr, {"ventral_striatum": True})
    results = {}
    for preset in presets:
        # a preset the other checkout does not have (e.g. one added since) runs without it
        field = [c for c in contestants if c.label == "hcvstr" or preset in other.PRESETS]
        field += [ref, no_cert] if preset in MODEL_FREE else []
        if general_loop and _runs_habit_variant(preset):
            field.append(_hcvstr_contestant("general-loop", hcvstr, specialise=False))
        blocks = 40 if preset in ("sarsa", "q-learning") else 12
        rates: dict[str, list[float]] = {c.label: [] for c in field}
        worst = 0.0
        for r in range(rounds):
            order = field if r % 2 == 0 else field[::-1]
            steps = set()
            for c in order:
                n, t = c.work(preset, r, blocks)
                rates[c.label].append(n / t)
                steps.add(n)
            spread = (max(steps) - min(steps)) / max(steps)
            worst = max(worst, spread)
            if spread > (RESULTS_DIFFER_TOLERANCE if results_differ else 0.0):
                raise AssertionError(f"{preset}: the contestants did different work: {steps}"
                                     + ("" if results_differ else " (a --compare checkout "
                                        "whose results differ on purpose: --results-differ)"))
        first = rates["hcvstr"]
        row = {"steps_per_s": {k: statistics.median(v) for k, v in rates.items()},
               "ratio_to_hcvstr": {k: statistics.median(np.divide(v, first))
                                   for k, v in rates.items() if k != "hcvstr"}}
        results[preset] = row
        text = "  ".join(f"{k} {v / 1e6:.3f} M" for k, v in row["steps_per_s"].items())
        ratios = "  ".join(f"{k}/hcvstr {v:.2f}" for k, v in row["ratio_to_hcvstr"].items())
        differ = f"; work differs by up to {worst:.2%}" if worst else ""
        print(f"{preset:18s} {text}   ({ratios}{differ})", flush=True)
    return results


# -- memory --------------------------------------------------------------------------------------

def balanced_compare(presets, rounds: int, compare: Path, results: dict,
                     results_differ: bool = False) -> dict:
    """The ``--compare`` ratios with the order of loading balanced out.

    In one process, the checkout whose compiled code is loaded first runs faster: a checkout
    interleaved with a copy of itself measured 0.75–0.8 with the copy loaded second and
    1.2–1.3 with it loaded first (SARSA, 6 rounds each, 2026-12-15). ``results`` (this process:
    this checkout first) is therefore repeated in a fresh process with the other checkout first,
    and each ratio reported as the geometric mean of the two, in which that bias cancels.
    """
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "other-first.json"
        subprocess.run([sys.executable, __file__, "--only", "speed", "--rounds", str(rounds),
                        "--presets", ",".join(presets), "--compare", str(compare),
                        "--other-first", "--json", str(out)]
                       + (["--results-differ"] if results_differ else []), check=True,
                       stdout=subprocess.DEVNULL,
                       env={**os.environ, "PYTHONPATH": str(HERE.parent)})
        flipped = json.loads(out.read_text())["speed"]
    label = f"compare({compare.name})"
    balanced = {}
    for preset, row in results.items():
        a = row["ratio_to_hcvstr"].get(label)
        b = flipped.get(preset, {}).get("ratio_to_hcvstr", {}).get(label)
        if a is None or b is None:
            continue
        balanced[preset] = {"this_first": a, "other_first": b, "balanced": math.sqrt(a * b)}
        print(f"{preset:18s} {label}/hcvstr {a:.2f} with this checkout loaded first, {b:.2f} "
              f"with the other first: {math.sqrt(a * b):.2f} balanced "
              f"(hcvstr {1 / math.sqrt(a * b):.2f}x the other)", flush=True)
    return balanced


def _cohort_protocol(n: int, subjects: int, episodes: int, algorithm: str = "vte-dyna-q",
                     record: bool = True):
    """A protocol of ``subjects`` rats in an n×n maze (the maze's gaps are its choice points).

    With ``record`` the first and last episodes are traced step by step, sweeps included.
    """
    from hcvstr.protocol import parse_protocol
    layout = maze(n, marks=True)
    text = f'''
[protocol]
name = "bench-{n}x{n}"
description = "benchmark cohort"
[maze]
layout = """
{layout}
"""
max_steps = {4 * n * n // 10}
[[phases]]
name = "train"
episodes = {episodes}
goal = "G"
[[groups]]
name = "{algorithm}"
agent = {{ algorithm = "{algorithm}" }}
[cohort]
subjects = {subjects}
seed = 1
''' + ("[record]\nepisodes = [0, -1]\n" if record else "")
    return parse_protocol(text, source=f"bench-{n}x{n}.toml")


def _peak_rss() -> int | None:
    """This process's peak resident set size in bytes (Linux ``VmHWM``), or None elsewhere.

    Not ``ru_maxrss``: Linux carries it over an ``exec`` from the process that was forked, so a
    child started by a large parent (this benchmark, after its speed rounds) reports at least
    the parent's size.
    """
    try:
        with open("/proc/self/status") as f:
            for line in f:
                if line.startswith("VmHWM:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    return None


def _memory_child(n: int, subjects: int, episodes: int, record: int) -> None:
    """In a fresh process: run the cohort in memory; print peak RSS and one rat's arrays."""
    import resource

    from hcvstr.cohort import run_protocol

    protocol = _cohort_protocol(n, subjects, episodes, record=bool(record))
    world = protocol.world()
    rat = hcvstr.Rat(world, "vte-dyna-q", rng=np.random.default_rng(0))
    arrays = {"hippocampus": sum(a.nbytes for a in rat.hippocampus.model),
              "values": rat.Q.nbytes + rat.scale.nbytes,
              "recorder": sum(a.nbytes for a in rat._recorder)}
    del rat
    t0 = time.perf_counter()
    ds = run_protocol(protocol)
    wall = time.perf_counter() - t0
    peak = _peak_rss() or resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
    print(json.dumps({"maze": f"{n}x{n}", "cells": world.n_cells, "subjects": subjects,
                      "recorded": len(protocol.record),
                      "episodes": episodes, "peak_rss": peak, "rat_arrays": arrays,
                      "dataset": int(ds.nbytes), "events": int(ds.sizes.get("event", 0)),
                      "wall_s": wall}))


def bench_memory(n: int = 100, subjects: int = 40, episodes: int = 5) -> list[dict]:
    """Peak memory of the 100 × 100 × 40-rat cohort, with and without traced episodes.

    Each in a fresh process (``ru_maxrss`` is the process's maximum).
    """
    mb = 1 << 20
    rows = []
    for record in (1, 0):
        out = subprocess.run([sys.executable, __file__, "--memory-child", str(n), str(subjects),
                              str(episodes), str(record)], capture_output=True, text=True,
                             check=True, env={**os.environ, "PYTHONPATH": str(HERE.parent)})
        m = json.loads(out.stdout.strip().splitlines()[-1])
        arr = m["rat_arrays"]
        traced = f"{m['recorded']} episodes traced" if m["recorded"] else "no episode traced"
        print(f"memory: {m['maze']} maze ({m['cells']} cells) x {m['subjects']} rats x "
              f"{m['episodes']} episodes (vte-dyna-q, {traced}): peak RSS "
              f"{m['peak_rss'] / mb:.0f} MB (goal < 1024 MB); dataset "
              f"{m['dataset'] / mb:.1f} MB; one rat's arrays {sum(arr.values()) / mb:.1f} MB "
              f"(hippocampus {arr['hippocampus'] / mb:.1f}, values {arr['values'] / mb:.1f}, "
              f"step record and event buffers {arr['recorder'] / mb:.1f}), so 40 rats alive "
              f"at once {40 * sum(arr.values()) / mb:.0f} MB; {m['wall_s']:.0f} s", flush=True)
        rows.append(m)
    return rows


# -- scale-out -----------------------------------------------------------------------------------

def _warm_process(protocol) -> None:
    """A pool worker's initializer: load the compiled code before anything is timed."""
    from hcvstr.cohort import subject_job
    subject_job(protocol, 0)


def _nap(seconds: float) -> int:
    time.sleep(seconds)
    return os.getpid()


def _ceiling(protocol, warm, subjects: int) -> float:
    """This machine's own two-process speed-up on the same work, without Dask.

    The cohort's subjects run in one and in two warmed, plain worker processes
    (``ProcessPoolExecutor``): what two cores give at best, whatever the scheduler. On a
    virtual machine whose two cores share one physical core or its caches, each process runs
    slower when both are busy, and no scheduler can do better than this.
    """
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor

    from hcvstr.cohort import subject_job

    times = {}
    for workers in (1, 2):
        with ProcessPoolExecutor(workers, mp_context=multiprocessing.get_context("spawn"),
                                 initializer=_warm_process, initargs=(warm,)) as pool:
            # every worker started and warmed (each nap holds one worker until all exist)
            assert len(set(pool.map(_nap, [1.0] * workers))) == workers
            t0 = time.perf_counter()
            list(pool.map(subject_job, [protocol] * subjects, range(subjects)))
            times[workers] = time.perf_counter() - t0
    return times[1] / times[2]


def bench_dask(subjects: int = 16, episodes: int = 6000, n: int = 30) -> dict:
    """Wall time of one cohort on a Dask LocalCluster of 1 worker and of 2 workers.

    The cohort runner's own Dask path (:mod:`hcvstr.cohort`: one task per subject). The
    cluster's start-up (worker processes, importing hcvstr, loading the compiled code) is timed
    apart: a warm-up subject runs first on *every* worker (``Client.run``; a warm-up cohort
    submitted as tasks could land on one worker and leave the other to load the compiled code,
    about 1.5 s, inside the timed run), so the timed run measures the scale-out of the work
    itself; the start-up is printed beside it. Beside it, :func:`_ceiling`: the speed-up two
    plain processes get on the same work, the most any scheduler can get on this machine.
    """
    from hcvstr.cohort import _dask_client, _on_dask, subject_job

    protocol = _cohort_protocol(n, subjects, episodes, record=False)
    warm = _cohort_protocol(n, 1, 1, record=False)
    times: dict[int, list[float]] = {1: [], 2: []}
    start: dict[int, list[float]] = {1: [], 2: []}
    loads = [os.getloadavg()[0]]
    for workers in (1, 2, 2, 1):                            # interleaved, each twice
        t0 = time.perf_counter()
        with _dask_client("local", workers) as client:
            assert len(client.run(subject_job, warm, 0)) == workers
            start[workers].append(time.perf_counter() - t0)
            t1 = time.perf_counter()
            done = sum(1 for _ in _on_dask(client, protocol, list(range(subjects)),
                                           lambda k: None))
            times[workers].append(time.perf_counter() - t1)
        assert done == subjects
        loads.append(os.getloadavg()[0])
    ceiling = _ceiling(protocol, warm, subjects)
    loads.append(os.getloadavg()[0])
    one, two = min(times[1]), min(times[2])
    print(f"scale-out: {subjects} rats x {episodes} episodes ({n}x{n} maze, vte-dyna-q), one "
          f"task per rat on a Dask LocalCluster: 1 worker {one:.1f} s, 2 workers {two:.1f} s, "
          f"speed-up {one / two:.2f}x (goal >= 1.8x; best of two runs each; cluster start-up "
          f"and warm-up {min(start[1]):.1f} s / {min(start[2]):.1f} s, not included); the same "
          f"work in 2 plain processes against 1 (this machine's ceiling): {ceiling:.2f}x, so "
          f"Dask gets {one / two / ceiling:.0%} of it; {os.cpu_count()} cores, load average "
          f"{min(loads):.1f}-{max(loads):.1f} (1-minute, including this run)", flush=True)
    return {"one_worker_s": times[1], "two_workers_s": times[2], "speedup": one / two,
            "ceiling": ceiling, "startup_s": start, "load": loads}


def check_reference(n_seeds: int = 3) -> None:
    """The reference reproduces hcvstr: every per-episode series and the final Q tables."""
    for preset in MODEL_FREE:
        for seed in range(n_seeds):
            p = _effective(preset)
            rat = hcvstr.Rat(hcvstr.GridWorld(maze_30(), rewards={"max_steps": 2000}), preset,
                             p, rng=np.random.default_rng(seed))
            ref = ReferenceAgent(hcvstr.GridWorld(maze_30(), rewards={"max_steps": 2000}),
                                 preset, p, rng=np.random.default_rng(seed))
            for _ in range(3):
                eps = list(np.linspace(0.5, 0.05, 50))
                h, o = rat.run(["G"] * 50, epsilons=eps), ref.run(["G"] * 50, epsilons=eps)
                for k, v in o.items():
                    np.testing.assert_array_equal(h.episodes[k], v, err_msg=f"{preset} {k}")
            np.testing.assert_array_equal(rat.Q, ref.Q, err_msg=f"{preset} Q")
        print(f"reference {preset}: bit-identical to hcvstr ({n_seeds} seeds x 150 episodes)",
              flush=True)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=9, help="interleaved rounds per preset")
    ap.add_argument("--presets", default=",".join(hcvstr.PRESETS))
    ap.add_argument("--compare", type=Path, help="another checkout to interleave with")
    ap.add_argument("--only", choices=("speed", "memory", "scale-out"), action="append")
    ap.add_argument("--check", action="store_true", help="check the reference and stop")
    ap.add_argument("--general-loop", action="store_true",
                    help="also run the presets of the loop's habit variant through its general "
                         "variant (what the specialisation buys)")
    ap.add_argument("--json", type=Path, help="also write the results here")
    ap.add_argument("--memory-child", nargs=4, type=int, help=argparse.SUPPRESS)
    ap.add_argument("--other-first", action="store_true", help=argparse.SUPPRESS)
    ap.add_argument("--results-differ", action="store_true",
                    help="--compare with a version whose results differ on purpose: the step "
                         "counts may differ by up to 5 %% (rates are per step)")
    args = ap.parse_args()
    if args.memory_child:
        _memory_child(*args.memory_child)
        return
    if args.check:
        check_reference()
        return
    only = set(args.only or ("speed", "memory", "scale-out"))
    print(f"hcvstr {Path(hcvstr.__file__).parent.parent}; {os.cpu_count()} cores, load average "
          f"{os.getloadavg()[0]:.1f}", flush=True)
    res: dict = {}
    if "speed" in only:
        presets = args.presets.split(",")
        res["speed"] = bench_speed(presets, args.rounds, args.compare, args.other_first,
                                   args.general_loop, args.results_differ)
        if args.compare is not None and not args.other_first:
            res["compare_balanced"] = balanced_compare(presets, args.rounds, args.compare,
                                                       res["speed"], args.results_differ)
    if "memory" in only:
        res["memory"] = bench_memory()
    if "scale-out" in only:
        res["scale_out"] = bench_dask()
    if args.json:
        args.json.write_text(json.dumps(res, indent=1))


if __name__ == "__main__":
    main()
