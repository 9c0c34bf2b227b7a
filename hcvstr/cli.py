"""The ``hcvstr`` command: run, validate and list protocols, describe and analyse results.

::

    hcvstr run PROTOCOL [-o OUT.nc] [--subjects N] [--episodes-scale F] [--seed N]
                        [--jobs N] [--scheduler ADDRESS|local] [--force] [--quiet]
    hcvstr validate PROTOCOL
    hcvstr list
    hcvstr info RESULT.nc
    hcvstr analyze RESULT.nc -o REPORT_DIR [--jobs N] [--force] [--quiet]
    hcvstr reproduce huang2024|bett2012|tolman1930|all [-o DIR] [--jobs N] [--quick] [--force]

``PROTOCOL`` is a path or the name of a shipped protocol (``hcvstr list``). Bad input of any kind
prints one line on stderr naming the file or option, the key and what was expected, and exits
with status 2 without writing anything.
"""

from __future__ import annotations

# basic
import argparse
import os
import sys
from collections.abc import Sequence
from pathlib import Path

# hcvstr
from . import __version__
from .params import ConfigError

__all__ = ["main"]

EXIT_OK, EXIT_FAILED, EXIT_BAD_INPUT, EXIT_INTERRUPTED = 0, 1, 2, 130


class _Parser(argparse.ArgumentParser):
    """argparse with one-line usage errors (status 2)."""

    def error(self, message: str):
        """Print ``prog: message (see prog --help)`` and exit with status 2."""
        self.exit(EXIT_BAD_INPUT, f"{self.prog}: {message} (see {self.prog} --help)\n")


def _count(minimum: int):
    """An argparse type: an integer >= ``minimum``."""
    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            value = None
        if value is None or value < minimum:
            raise argparse.ArgumentTypeError(f"expected an integer >= {minimum}, got {text!r}")
        return value
    return parse


def _scale(text: str) -> float:
    """An argparse type: a number > 0."""
    try:
        value = float(text)
    except ValueError:
        value = float("nan")
    if not value > 0 or value == float("inf"):
        raise argparse.ArgumentTypeError(f"expected a number > 0 (e.g. 0.1), got {text!r}")
    return value


def _parser() -> argparse.ArgumentParser:
    ap = _Parser(prog="hcvstr", description="Rat maze experiments with the hippocampus–ventral "
                                            "striatum model of Huang, Zhang & Ruan (2024).")
    ap.add_argument("--version", action="version", version=f"hcvstr {__version__}")
    sub = ap.add_subparsers(dest="command", required=True, metavar="COMMAND")

    run = sub.add_parser("run", help="run a protocol's cohort to a netCDF dataset")
    run.add_argument("protocol", metavar="PROTOCOL", help="protocol file or shipped name")
    run.add_argument("-o", "--output", metavar="OUT.nc", type=Path,
                     help="dataset to write (default: results/<protocol>.nc)")
    run.add_argument("--subjects", type=_count(1), metavar="N",
                     help="subjects per group (overrides [cohort] subjects)")
    run.add_argument("--episodes-scale", type=_scale, metavar="F",
                     help="scale every phase's length by F, for short runs (e.g. 0.1)")
    run.add_argument("--seed", type=_count(0), metavar="N",
                     help="root seed (overrides [cohort] seed)")
    run.add_argument("--jobs", type=_count(1), default=1, metavar="N",
                     help="local processes (with --scheduler local: Dask workers)")
    run.add_argument("--scheduler", metavar="ADDRESS",
                     help="Dask scheduler address, or 'local' for a LocalCluster")
    run.add_argument("--force", action="store_true", help="overwrite an existing output")
    run.add_argument("--quiet", action="store_true", help="no progress bars")

    val = sub.add_parser("validate", help="check a protocol file and summarise it")
    val.add_argument("protocol", metavar="PROTOCOL")

    sub.add_parser("list", help="the shipped protocols, one line each")

    info = sub.add_parser("info", help="summarise a result dataset")
    info.add_argument("result", metavar="RESULT.nc", type=Path)

    ana = sub.add_parser("analyze", help="write the analysis report of a result dataset")
    ana.add_argument("result", metavar="RESULT.nc", type=Path)
    ana.add_argument("-o", "--output", metavar="REPORT_DIR", type=Path, required=True)
    ana.add_argument("--jobs", type=_count(1), default=2, metavar="N",
                     help="local processes for the report's steps (default: 2)")
    ana.add_argument("--force", action="store_true",
                     help="write into an existing report directory (its files are replaced)")
    ana.add_argument("--quiet", action="store_true", help="no progress messages")

    rep = sub.add_parser("reproduce", help="run, analyse and score a paper's shipped protocols",
                         description="Run a paper's shipped protocols at full size (each with "
                                     "its own [cohort] seed), analyse each dataset, and write "
                                     "DIR/<paper>/: datasets, reports, scorecard.csv, "
                                     "summary.md. See docs/reproduction.md.")
    rep.add_argument("paper", metavar="PAPER",
                     choices=("huang2024", "bett2012", "tolman1930", "all"),
                     help="huang2024, bett2012, tolman1930 or all")
    rep.add_argument("-o", "--output", metavar="DIR", type=Path,
                     help="output directory (default: reproduction/, with --quick "
                          "reproduction-quick/)")
    rep.add_argument("--jobs", type=_count(1), default=2, metavar="N",
                     help="local processes for the runs (default: 2)")
    rep.add_argument("--quick", action="store_true",
                     help="a shortened run (3 subjects per group, episodes x 0.2) that checks "
                          "the pipeline, not the results")
    rep.add_argument("--force", action="store_true", help="overwrite existing datasets")
    return ap


def entry() -> None:
    """The ``hcvstr`` command and ``python -m hcvstr``: :func:`main`, then exit with its status.

    After a Ctrl-C the finished subjects are on disk and the message is printed, so the process
    leaves at once (``os._exit`` after flushing): the interpreter's exit would otherwise join
    the thread that managed the terminated worker pool, which can wait for ever on a worker
    killed mid-message (seen once in CI: no exit within 30 s of the second Ctrl-C).
    """
    process_settings()
    status = main()
    if status == EXIT_INTERRUPTED:
        for stream in (sys.stdout, sys.stderr):
            try:
                stream.flush()
            except (OSError, ValueError):
                pass
        os._exit(status)
    sys.exit(status)


#: Environment settings of a command's process, made by :func:`process_settings`.
#: ``OPENBLAS_THREAD_TIMEOUT``: OpenBLAS (numpy's BLAS) keeps each idle worker thread spinning
#: for 2**28 cycles after a threaded call; between the calls of a statistics fit that spin is
#: pure CPU taken from the other processes (``hcvstr analyze --jobs``, ``reproduce``'s lanes).
#: The timeout sets how a thread waits, not what it computes (docs/analysis.md).
PROCESS_ENVIRONMENT = {"OPENBLAS_THREAD_TIMEOUT": "4"}


def process_settings() -> None:
    """Make the settings that hold for a whole command's process and the workers it starts.

    Called by :func:`entry` (the ``hcvstr`` command, ``python -m hcvstr``) before anything loads
    numpy, which reads them once, so ``import hcvstr`` leaves the environment alone. Each of
    :data:`PROCESS_ENVIRONMENT` is set unless the user set it; the workers inherit them.
    """
    if "numpy" in sys.modules:        # too late for this process: keep it consistent
        return
    for key, value in PROCESS_ENVIRONMENT.items():
        os.environ.setdefault(key, value)


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; returns the exit status (0 ok, 2 bad input, 130 interrupted).

    ``hcvstr analyze`` and ``hcvstr reproduce`` return 1 when they finished but a report step
    failed (each failed step is named on stderr).
    """
    args = _parser().parse_args(argv)
    try:
        status = _COMMANDS[args.command](args)
        sys.stdout.flush()            # a closed pipe (hcvstr list | head -1) shows up here
        return status
    except ConfigError as err:
        print(err, file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:         # outside the commands' own handlers: no traceback
        print("interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    except BrokenPipeError:
        # the reader stopped reading: stop quietly, and keep Python's flush at exit quiet too
        import os

        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return EXIT_OK


def _run(args: argparse.Namespace) -> int:
    from .cohort import exit_at_next_interrupt, run_cohort
    from .protocol import load_protocol, resolve_protocol

    if args.scheduler is not None and args.scheduler != "local" and args.jobs != 1:
        raise ConfigError("--jobs: applies to local processes or --scheduler local, not to a "
                          f"remote scheduler ({args.scheduler}); drop one of them")
    protocol = load_protocol(args.protocol).shortened(
        subjects=args.subjects, episodes_scale=args.episodes_scale, seed=args.seed)
    out = args.output or Path("results") / f"{resolve_protocol(args.protocol).stem}.nc"
    try:                      # a cold cache: run_cohort shows the compilation first
        run_cohort(protocol, out, jobs=args.jobs, scheduler=args.scheduler, force=args.force,
                   progress=not args.quiet)
    except KeyboardInterrupt:
        exit_at_next_interrupt()
        print(f"interrupted; finished subjects are kept in {out}.parts/ — rerun the same "
              "command to resume", file=sys.stderr)
        return EXIT_INTERRUPTED
    print(f"dataset written to {out}")
    return EXIT_OK


def _validate(args: argparse.Namespace) -> int:
    from .protocol import load_protocol

    p = load_protocol(args.protocol)
    phases = ", ".join(f"{ph.name} {ph.episodes}" for ph in p.phases)
    groups = ", ".join(g.name for g in p.groups)
    world = p.world()
    extra = "".join([f", {p.moves} moves" if p.moves != 8 else "",
                     *(f", phase {ph.name} has its own layout" for ph in p.phases if ph.layout),
                     *(f", {g.name}'s lesion from {g.lesion_from}" for g in p.groups
                       if g.lesion_from)])
    print(f"{p.source}: ok — {p.name}: {_n(len(p.groups), 'group')} ({groups}) × {p.subjects} "
          f"subjects, {p.n_episodes} episodes in {_n(len(p.phases), 'phase')} ({phases}); maze "
          f"{world.width}×{world.height}, places {', '.join(world.place_names)}, "
          f"{_n(int(world.choice_cells.sum()), 'choice-point cell')}, "
          f"{_n(len(p.movers), 'moving obstacle')}{extra}; "
          f"{_n(len(p.record), 'recorded episode')}")
    return EXIT_OK


def _n(count: int, noun: str) -> str:
    """``"1 phase"``, ``"2 phases"``."""
    return f"{count} {noun}{'' if count == 1 else 's'}"


def _list(args: argparse.Namespace) -> int:
    from .protocol import load_protocol, shipped_protocols

    for name in shipped_protocols():
        print(f"{name:34s} {load_protocol(name).description}")
    return EXIT_OK


def _info(args: argparse.Namespace) -> int:
    import xarray as xr

    from .dataset import describe_result

    print(describe_result(args.result))
    try:
        from hcvstr.analysis.anomalies import find_anomalies
    except ImportError:  # the analysis layer is not installed: the summary alone
        return EXIT_OK
    with xr.open_dataset(args.result, engine="netcdf4") as ds:   # reads four variables only
        found = find_anomalies(ds)
    if found:
        print("warnings:")
        for a in found:
            print(f"  - {a.message}")
    return EXIT_OK


def _analyze(args: argparse.Namespace) -> int:
    from .cohort import check_writable

    if not args.result.is_file():
        raise ConfigError(f"{args.result}: no such result file (e.g. results/tmaze_reversal.nc)")
    out = args.output
    if out.exists() and not out.is_dir():
        raise ConfigError(f"{out}: is a file; expected a report directory (e.g. -o report)")
    if out.exists() and not args.force:
        raise ConfigError(f"{out}: exists; pass --force to write the report into it")
    check_writable(out / "report.md", "a report directory that can be created (e.g. -o report)")
    try:
        from hcvstr.analysis.report import write_report
    except ImportError as err:
        raise ConfigError(f"hcvstr analyze: the analysis layer is not available ({err})") from None

    def say(*parts, **_) -> None:
        if not args.quiet:
            print(" ".join(str(p) for p in parts), file=sys.stderr)

    report = write_report(args.result, args.output, progress=say, jobs=args.jobs)
    print(f"report written to {report.path}")
    if report.failed:
        for step, err in report.failed:
            print(f"report step failed: {step} ({err}); traceback in "
                  f"{args.output / 'errors.log'}", file=sys.stderr)
        return EXIT_FAILED
    return EXIT_OK


def _reproduce(args: argparse.Namespace) -> int:
    import os
    import time

    try:
        from hcvstr.studies.runner import paper_names, reproduce
    except ImportError as err:
        raise ConfigError(f"hcvstr reproduce: the analysis layer is not available ({err})"
                          ) from None
    out = args.output or Path("reproduction-quick" if args.quick else "reproduction")
    papers = paper_names(args.paper)
    started = time.perf_counter()

    def say(line: str) -> None:
        print(line, file=sys.stderr, flush=True)

    # (a cold cache: on a terminal the first run's status line says it compiles; no line up
    # front, which a bad -o or --force would follow with its own)
    try:
        written = reproduce(papers, out, jobs=args.jobs, quick=args.quick, force=args.force,
                            progress=say)
    except KeyboardInterrupt:
        from .cohort import exit_at_next_interrupt

        exit_at_next_interrupt()
        print("interrupted; finished subjects are kept in the datasets' .parts/ directories — "
              "rerun with --force to resume", file=sys.stderr)
        return EXIT_INTERRUPTED
    failed = []
    for paper, summary in written.items():
        meta = _json(summary.with_name("run.json"))
        for r in meta["protocols"]:
            log = summary.parent / r["protocol"] / "errors.log"
            failed += [f"{paper} {r['protocol']}: {step}; traceback in {log}"
                       for step in r["failed"]]
            cpu = f"; CPU {r['total_cpu_s']:.1f} s" if "total_cpu_s" in r else ""
            print(f"{paper} {r['protocol']}: {r['total_s']:.1f} s (run {r['run_s']:.1f} s, "
                  f"analysis {r['analysis_s']:.1f} s{cpu})")
        cpu = f" (CPU {meta['cpu_s']:.1f} s)" if "cpu_s" in meta else ""
        print(f"{paper}: {meta['wall_s']:.1f} s{cpu}; summary {summary}")
    print(f"total wall time {time.perf_counter() - started:.1f} s")
    cpu = os.times()
    print(f"total CPU time {cpu.user + cpu.system + cpu.children_user + cpu.children_system:.1f}"
          " s (this process and its workers)")
    for line in failed:
        print(f"report step failed: {line}", file=sys.stderr)
    return EXIT_FAILED if failed else EXIT_OK


def _json(path: Path) -> dict:
    import json

    return json.loads(path.read_text(encoding="utf-8"))


_COMMANDS = {"run": _run, "validate": _validate, "list": _list, "info": _info,
             "analyze": _analyze, "reproduce": _reproduce}
