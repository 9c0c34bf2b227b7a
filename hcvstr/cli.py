"""The ``hcvstr`` command: run, validate and list protocols, describe and analyse results.

::

    hcvstr run PROTOCOL [-o OUT.nc] [--subjects N] [--episodes-scale F] [--seed N]
                        [--jobs N] [--scheduler ADDRESS|local] [--force] [--quiet] [--strict]
                        [--yes]
    hcvstr validate PROTOCOL [--strict] [--probe | --no-probe]
    hcvstr list
    hcvstr params [PRESET] [--markdown] [--presets]
    hcvstr info RESULT.nc
    hcvstr analyze RESULT.nc -o REPORT_DIR [--jobs N] [--force] [--quiet]
    hcvstr import SESSION.toml -o RATS.nc [--force]
    hcvstr compare RATS.nc MODEL.nc -o REPORT_DIR [--margin M] [--z-within subject|session]
                   [--vte-threshold T] [--contrasts LIST] [--cohorts K] [--seed N] [--force]
                   [--quiet]
    hcvstr export RUN.nc --nwb DIR [--step-time S] [--cell-size CM] [--samples-per-step N]
                  [--force]
    hcvstr reproduce huang2024|bett2012|tolman1930|all [-o DIR | --update-committed]
                     [--allow-dirty] [--check] [--jobs N] [--quick] [--force]

``PROTOCOL`` is a path or the name of a shipped protocol (``hcvstr list``). Bad input of any kind
prints one line on stderr naming the file or option, the key and what was expected, and exits
with status 2 without writing anything. A parameter that the chosen preset never reads is a
one-line warning (an error with ``--strict``).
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


_STRICT_HELP = ("make a parameter that the chosen preset never reads an error (exit 2), "
                "not a warning")


def _load(name: str, strict: bool):
    """The protocol, its unread-parameter warnings printed on stderr, one line each."""
    import warnings

    from .params import UnreadParameterWarning
    from .protocol import load_protocol

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", UnreadParameterWarning)
        protocol = load_protocol(name, strict=strict)
    for w in caught:
        if issubclass(w.category, UnreadParameterWarning):
            print(f"warning: {w.message}", file=sys.stderr)
        else:
            warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)
    return protocol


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
    run.add_argument("--strict", action="store_true", help=_STRICT_HELP)
    run.add_argument("--yes", action="store_true",
                     help="run a grid design that the probe estimates at more than a day")

    val = sub.add_parser("validate", help="check a protocol file and summarise it")
    val.add_argument("protocol", metavar="PROTOCOL")
    val.add_argument("--strict", action="store_true", help=_STRICT_HELP)
    val.add_argument("--probe", action=argparse.BooleanOptionalAction, default=None,
                     help="estimate the run time from a short probe run (default: for a "
                          "protocol with [[grids]])")

    sub.add_parser("list", help="the shipped protocols, one line each")

    par = sub.add_parser("params", help="every parameter: its value and whether a preset reads it",
                         description="The parameters of the agent presets, grouped by the brain "
                                     "area that reads them, with their defaults and whether "
                                     "PRESET reads each (see docs/model.md, Parameters).")
    par.add_argument("preset", metavar="PRESET", nargs="?",
                     help="an agent preset (e.g. sarsa); without it, every parameter's readers")
    par.add_argument("--markdown", action="store_true",
                     help="print the parameter section of docs/model.md, as generated")
    par.add_argument("--presets", action="store_true",
                     help="print the table of each preset's own defaults (docs/model.md, "
                          "Presets), as generated")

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

    cmp = sub.add_parser("compare", help="compare a lab cohort with a model run of the same "
                                         "protocol (report directory)",
                         description="Put a cohort of rats (a dataset from `hcvstr import`) "
                                     "beside a model run of the same protocol: the published "
                                     "findings on each, within-subject zIdPhi contrasts "
                                     "model vs rats with an equivalence test, and a "
                                     "simulation check. See docs/real-data.md.")
    cmp.add_argument("rats", metavar="RATS.nc", type=Path)
    cmp.add_argument("model", metavar="MODEL.nc", type=Path)
    cmp.add_argument("-o", "--output", metavar="REPORT_DIR", type=Path, required=True)
    cmp.add_argument("--margin", type=_scale, metavar="M",
                     help="equivalence margin of 'matches', in zIdPhi units (default 0.3)")
    cmp.add_argument("--z-within", choices=("subject", "session"),
                     help="z-score IdPhi within subject (default) or session, on both sides")
    cmp.add_argument("--vte-threshold", type=float, metavar="T",
                     help="a VTE trial has zIdPhi > T (default 0.25)")
    cmp.add_argument("--contrasts", metavar="LIST",
                     help="comma-separated contrasts: discovery, switch (default both)")
    cmp.add_argument("--cohorts", type=_count(1), metavar="K",
                     help="model cohorts of the rats' size in the simulation check "
                          "(default 1000)")
    cmp.add_argument("--seed", type=_count(0), metavar="N",
                     help="seed of the simulation check's generator (default 0)")
    cmp.add_argument("--force", action="store_true",
                     help="write into an existing report directory (its files are replaced)")
    cmp.add_argument("--quiet", action="store_true", help="no progress messages")

    exp = sub.add_parser("export", help="write a run's subjects as NWB files (one per subject)",
                         description="Write one NWB file per simulated subject: position as "
                                     "a SpatialSeries at a nominal step time, the trials "
                                     "table, the choice-point passes, the lesion in the "
                                     "subject metadata. Needs pynwb (pip install "
                                     "'hcvstr[nwb]'). See docs/real-data.md.")
    exp.add_argument("result", metavar="RUN.nc", type=Path)
    exp.add_argument("--nwb", metavar="DIR", type=Path, required=True,
                     help="directory for the NWB files")
    exp.add_argument("--step-time", type=_scale, metavar="S",
                     help="seconds per model step (default 0.2)")
    exp.add_argument("--cell-size", type=_scale, metavar="CM",
                     help="centimetres per grid cell (default 10)")
    exp.add_argument("--samples-per-step", type=_count(1), metavar="N",
                     help="position samples per step, linearly between cells (default 1)")
    exp.add_argument("--force", action="store_true", help="overwrite existing NWB files")
    imp = sub.add_parser("import", help="import tracked rats (a session file) to a dataset",
                         description="Read the tracking and trial files a session file names "
                                     "(CSV, DeepLabCut CSV, SLEAP, NWB) into a dataset of the "
                                     "simulated runs' contract (source = tracking), with IdPhi "
                                     "on the rats' paths. See docs/real-data.md.")
    imp.add_argument("session", metavar="SESSION.toml", type=Path)
    imp.add_argument("-o", "--output", metavar="RATS.nc", type=Path, required=True)
    imp.add_argument("--force", action="store_true", help="overwrite an existing output")

    rep = sub.add_parser("reproduce", help="run, analyse and score a paper's shipped protocols",
                         description="Run a paper's shipped protocols at full size (each with "
                                     "its own [cohort] seed), analyse each dataset, and write "
                                     "DIR/<paper>/: datasets, reports, scorecard.csv, "
                                     "summary.md. See docs/reproduction.md.")
    rep.add_argument("paper", metavar="PAPER",
                     choices=("huang2024", "bett2012", "tolman1930", "all"),
                     help="huang2024, bett2012, tolman1930 or all")
    rep.add_argument("-o", "--output", metavar="DIR", type=Path,
                     help="output directory (default: reproduction-run/, with --quick "
                          "reproduction-quick/)")
    rep.add_argument("--update-committed", action="store_true",
                     help="write the checkout's committed reproduction/ (refused from a "
                          "modified checkout)")
    rep.add_argument("--allow-dirty", action="store_true",
                     help="with --update-committed: allow a modified checkout (an experiment; "
                          "run.json says so)")
    rep.add_argument("--check", action="store_true",
                     help="after the run, compare its tables with the committed ones: verdicts "
                          "identical, numbers within a relative 1e-6 (absolute 1e-9); exit 1 "
                          "if not")
    rep.add_argument("--jobs", type=_count(1), default=2, metavar="N",
                     help="local processes for the runs (default: 2)")
    rep.add_argument("--quick", action="store_true",
                     help="a shortened run (3 subjects per group, episodes x 0.2) that checks "
                          "the pipeline, not the results")
    rep.add_argument("--force", action="store_true", help="overwrite existing datasets")
    rep.add_argument("--quiet", action="store_true",
                     help="no progress lines or bars (the closing summary and errors only)")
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
    from .protocol import resolve_protocol

    if args.scheduler is not None and args.scheduler != "local" and args.jobs != 1:
        raise ConfigError("--jobs: applies to local processes or --scheduler local, not to a "
                          f"remote scheduler ({args.scheduler}); drop one of them")
    protocol = _load(args.protocol, args.strict).shortened(
        subjects=args.subjects, episodes_scale=args.episodes_scale, seed=args.seed)
    if args.scheduler in (None, "local"):   # a remote cluster's memory is its workers'
        from .memory import check_fits

        check_fits(protocol, jobs=args.jobs)
    if protocol.axes and not args.yes:      # a grid: refuse a design of more than a day
        from .probe import REFUSE_ABOVE, duration, probe

        jobs = args.jobs if args.scheduler in (None, "local") else 1
        seconds = probe(protocol).estimate(protocol, jobs=jobs)
        if seconds > REFUSE_ABOVE:
            raise ConfigError(f"{protocol.source}: the design ({_design(protocol)}) would take "
                              f"about {duration(seconds)} on {_n(jobs, 'process', 'es')} at a "
                              "short probe's speed, more than a day; pass --yes to run it, or "
                              "make it smaller (fewer axis values, --subjects, "
                              "--episodes-scale)")
    # the runner (xarray, pandas, the worker pools) only for a valid protocol: a bad one is
    # reported in half the time
    from .cohort import OutputError, WorkerDied, exit_at_next_interrupt, run_cohort

    out = args.output or Path("results") / f"{resolve_protocol(args.protocol).stem}.nc"
    try:                      # a cold cache: run_cohort shows the compilation first
        run_cohort(protocol, out, jobs=args.jobs, scheduler=args.scheduler, force=args.force,
                   progress=not args.quiet)
    except KeyboardInterrupt:
        exit_at_next_interrupt()
        print(f"interrupted; finished subjects are kept in {out}.parts/ — rerun the same "
              "command to resume", file=sys.stderr)
        return EXIT_INTERRUPTED
    except OutputError as err:
        print(f"hcvstr run: {err}", file=sys.stderr)
        return EXIT_FAILED
    except WorkerDied as err:
        print(f"hcvstr run: {err}; the finished subjects are kept in {out}.parts/ — rerun the "
              "same command to resume", file=sys.stderr)
        return EXIT_FAILED
    print(f"dataset written to {out}")
    return EXIT_OK


def _write_failed(command: str, err: OSError, where: Path, rerun: str) -> int:
    """Print one line for an ``OSError`` while writing; return :data:`EXIT_FAILED`.

    The line names the path, the error (a full disk: ENOSPC) and what rerunning does.
    """
    path = err.filename if isinstance(err.filename, (str, os.PathLike)) else where
    reason = (f"[Errno {err.errno}] {err.strerror}" if err.strerror
              else f"{type(err).__name__}: {err}")
    print(f"hcvstr {command}: {path}: cannot be written ({reason}); free space (or fix the "
          f"cause) and {rerun}", file=sys.stderr)
    return EXIT_FAILED


def _validate(args: argparse.Namespace) -> int:
    from .memory import available_memory, check_fits, format_bytes

    p = _load(args.protocol, args.strict)
    limit = available_memory()
    memory = check_fits(p, jobs=1, limit=limit)       # before the world is built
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
    fit = (f"; {format_bytes(limit[0])} {limit[1]}: {_n(limit[0] // memory.total, 'rat')} at "
           "once fit (--jobs)" if limit is not None else "")
    print(f"  memory: one rat about {memory.describe()}{fit}")
    print(f"  design: {_design(p)}")
    for line in _grid_lines(p):
        print(f"    {line}")
    if args.probe or (args.probe is None and p.axes):
        from .cohort import compile_status, compiled_code_is_cold
        from .probe import duration, probe

        sys.stdout.flush()
        with compile_status(compiled_code_is_cold()):
            run = probe(p)
        serial = run.estimate(p)
        print(f"  run time: about {duration(serial)} serially, "
              f"{duration(run.estimate(p, jobs=2))} with --jobs 2 (an estimate: "
              f"{_n(run.episodes, 'probe episode')} of one rat each of {', '.join(run.groups)} "
              f"took {duration(run.seconds)}; early episodes are the longest, so a run is "
              "usually faster)")
    print("\n".join(_parameter_lines(p)))
    return EXIT_OK


def _design(protocol) -> str:
    """``"7 groups × 10 rats × 300 episodes = 21000 rat-episodes"``."""
    p = protocol
    return (f"{_n(len(p.groups), 'group')} × {_n(p.subjects, 'rat')} × "
            f"{_n(p.n_episodes, 'episode')} = {p.n_subjects * p.n_episodes} rat-episodes")


def _grid_lines(protocol) -> list[str]:
    """Per grid: its axes and values, and its points (the groups it expands to)."""
    lines, hand = [], [g.name for g in protocol.groups if g.grid is None]
    if protocol.axes and hand:
        lines.append(f"written by hand: {', '.join(hand)}")
    for grid in dict.fromkeys(g.grid for g in protocol.groups if g.grid is not None):
        points = [g for g in protocol.groups if g.grid == grid]
        axes = {k: list(dict.fromkeys(g.point[k] for g in points)) for k in points[0].point}
        shape = " × ".join(str(len(v)) for v in axes.values())
        values = "; ".join(f"{k} = [{', '.join(_toml(v) for v in vs)}]" for k, vs in axes.items())
        shape = f"{shape} = " if len(axes) > 1 else ""
        lines.append(f"grid {grid}: {values} ({shape}{_n(len(points), 'point')}): "
                     f"{', '.join(g.name for g in points)}")
    return lines


def _parameter_lines(protocol) -> list[str]:
    """Each group's preset and the parameters it runs with away from their defaults.

    A value that differs from the :class:`~hcvstr.params.AgentParams` default, or from the
    preset's own default, is listed; one that is the preset's own default is marked
    ``(preset)``.
    """
    import dataclasses

    from .params import AgentParams
    from .rat import PRESETS

    defaults = AgentParams()
    lines = ["  parameters that differ from the defaults (hcvstr params PRESET lists them all):"]
    for g in protocol.groups:
        own = PRESETS[g.algorithm].defaults
        changed = []
        for f in dataclasses.fields(AgentParams):
            value = getattr(g.params, f.name)
            if value != getattr(defaults, f.name) or (f.name in own and value != own[f.name]):
                mark = " (preset)" if f.name in own and value == own[f.name] else ""
                changed.append(f"{f.name} = {_toml(value)}{mark}")
        lines.append(f"    {g.name} ({g.algorithm}): {', '.join(changed) or 'none'}")
    return lines


def _toml(value) -> str:
    """A parameter value as a protocol writes it."""
    if value is None:
        return "unset"
    return f'"{value}"' if isinstance(value, str) else repr(value)


def _n(count: int, noun: str, plural: str = "s") -> str:
    """``"1 phase"``, ``"2 phases"`` (``_n(2, "process", "es")``: ``"2 processes"``)."""
    return f"{count} {noun}{'' if count == 1 else plural}"


def _list(args: argparse.Namespace) -> int:
    from .protocol import load_protocol, shipped_protocols

    for name in shipped_protocols():
        print(f"{name:34s} {load_protocol(name).description}")
    return EXIT_OK


def _params(args: argparse.Namespace) -> int:
    from .rat import PRESETS
    from .readers import parameter_docs, preset_docs, preset_parameters, readers_text

    if args.markdown:
        print(parameter_docs(PRESETS))
        return EXIT_OK
    if args.presets:
        print(preset_docs(PRESETS), end="")
        return EXIT_OK
    import dataclasses

    if args.preset is None:
        from .params import AgentParams

        for f in dataclasses.fields(AgentParams):
            print(f"{f.name:18s} {f.metadata['area']:17s} read by "
                  f"{readers_text(f.name, PRESETS)}")
        print("(the defaults each preset sets for itself: hcvstr params --presets)")
        return EXIT_OK
    if args.preset not in PRESETS:
        from .params import did_you_mean

        raise ConfigError(f"hcvstr params: PRESET: expected one of {', '.join(PRESETS)}, got "
                          f"{args.preset!r}{did_you_mean(args.preset, PRESETS)} "
                          "(e.g. hcvstr params sarsa)")
    from .params import AgentParams

    defaults = {f.name: f.default for f in dataclasses.fields(AgentParams)}
    print(f"{args.preset}: {PRESETS[args.preset].description}")
    area = None
    for row in preset_parameters(PRESETS[args.preset]):
        if row["area"] != area:
            area = row["area"]
            print(f"{area}:")
        read = "" if row["read"] == "yes" else f"  (not read{row['read'][2:]})" \
            if row["read"].startswith("no") else f"  (read only {row['read']})"
        own = f"  (the preset's default; AgentParams': {_toml(defaults[row['name']])})" \
            if row["preset_default"] == "yes" and row["value"] != _toml(defaults[row["name"]]) \
            else ""
        print(f"  {row['name']:18s} = {row['value']}{own}{read}")
    return EXIT_OK


def _info(args: argparse.Namespace) -> int:
    import xarray as xr

    from .dataset import describe_result

    print(describe_result(args.result))
    with xr.open_dataset(args.result, engine="netcdf4") as ds:
        tracked = ds.attrs.get("source") == "tracking"
    if not tracked:                 # tracked rats have no agent parameters
        print("\n".join(_stored_parameter_lines(args.result)))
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


def _stored_parameter_lines(result: Path) -> list[str]:
    """:func:`_parameter_lines` of the protocol stored in a dataset (read by this hcvstr)."""
    import warnings

    import xarray as xr

    from .protocol import parse_protocol

    with xr.open_dataset(result, engine="netcdf4") as ds:
        text, name = ds.attrs.get("protocol"), ds.attrs.get("protocol_file", str(result))
    if not text:
        return []
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            protocol = parse_protocol(text, source=name)
    except ConfigError as err:
        return [f"  parameters: its protocol does not validate with this hcvstr ({err})"]
    return _parameter_lines(protocol)


def _analyze(args: argparse.Namespace) -> int:
    if not args.result.is_file():
        raise ConfigError(f"{args.result}: no such result file (e.g. results/tmaze_reversal.nc)")
    out = args.output
    _report_dir(out, args.force)
    try:
        from hcvstr.analysis.report import write_report
    except ImportError as err:
        raise ConfigError(f"hcvstr analyze: the analysis layer is not available ({err})") from None

    def say(*parts, **_) -> None:
        if not args.quiet:
            print(" ".join(str(p) for p in parts), file=sys.stderr)

    try:
        report = write_report(args.result, args.output, progress=say, jobs=args.jobs)
    except OSError as err:
        return _write_failed("analyze", err, out, "rerun the same command with --force to write "
                             "the report again (the dataset is not changed)")
    print(f"report written to {report.path}")
    if report.failed:
        for step, err in report.failed:
            print(f"report step failed: {step} ({err}); traceback in "
                  f"{args.output / 'errors.log'}", file=sys.stderr)
        return EXIT_FAILED
    return EXIT_OK


def _report_dir(out: Path, force: bool) -> None:
    """Refuse a report directory that is a file, or exists without ``--force``."""
    if out.exists() and not out.is_dir():
        raise ConfigError(f"{out}: is a file; expected a report directory (e.g. -o report)")
    if out.exists() and not force:
        raise ConfigError(f"{out}: exists; pass --force to write the report into it")
    from .cohort import check_writable

    check_writable(out / "report.md", "a report directory that can be created (e.g. -o report)")


def _compare(args: argparse.Namespace) -> int:
    for path in (args.rats, args.model):
        if not path.is_file():
            raise ConfigError(f"{path}: no such dataset (e.g. rats.nc from `hcvstr import`, "
                              "model.nc from `hcvstr run`)")
    _report_dir(args.output, args.force)
    try:
        from hcvstr.analysis.compare import CompareParams, compare
    except ImportError as err:
        raise ConfigError(f"hcvstr compare: the analysis layer is not available ({err})"
                          ) from None
    given = {"margin": args.margin, "z_within": args.z_within,
             "vte_threshold": args.vte_threshold, "n_cohorts": args.cohorts, "seed": args.seed,
             "contrasts": (tuple(c.strip() for c in args.contrasts.split(",") if c.strip())
                           if args.contrasts is not None else None)}
    params = CompareParams(**{k: v for k, v in given.items() if v is not None})
    result = compare(args.rats, args.model, params=params,
                     names={"rats": str(args.rats), "model": str(args.model)})

    def say(line: str) -> None:
        if not args.quiet:
            print(line, file=sys.stderr)

    try:
        path = result.write(args.output, progress=say)
    except OSError as err:
        return _write_failed("compare", err, args.output, "rerun the same command with --force")
    for line in result.summary():
        print(line)
    print(f"report written to {path}")
    return EXIT_OK


def _export(args: argparse.Namespace) -> int:
    if not args.result.is_file():
        raise ConfigError(f"{args.result}: no such dataset (e.g. results/tmaze_reversal.nc "
                          "from `hcvstr run`)")
    out = args.nwb
    if out.exists() and not out.is_dir():
        raise ConfigError(f"{out}: is a file; expected a directory for the NWB files "
                          "(e.g. --nwb nwb/)")
    try:
        from hcvstr.analysis.export import ExportParams, export_nwb
    except ImportError as err:
        raise ConfigError(f"hcvstr export: the analysis layer is not available ({err})"
                          ) from None
    given = {"step_time": args.step_time, "cell_size": args.cell_size,
             "samples_per_step": args.samples_per_step}
    params = ExportParams(**{k: v for k, v in given.items() if v is not None})
    try:
        paths = export_nwb(args.result, out, params=params, force=args.force)
    except OSError as err:
        return _write_failed("export", err, out, "rerun the same command with --force")
    print(f"wrote {len(paths)} NWB file{'s' if len(paths) != 1 else ''} to {out}")
    return EXIT_OK


def _import(args: argparse.Namespace) -> int:
    out = args.output
    if out.exists() and not args.force:
        raise ConfigError(f"{out}: exists; pass --force to overwrite it")
    if out.suffix != ".nc":
        raise ConfigError(f"{out}: expected a netCDF file name ending in .nc (e.g. -o rats.nc)")
    from .cohort import check_writable

    check_writable(out, "a netCDF file that can be created (e.g. -o rats.nc)")
    try:
        from hcvstr.analysis.tracking import import_sessions
    except ImportError as err:
        raise ConfigError(f"hcvstr import: the analysis layer is not available ({err})") from None
    from .dataset import write_atomic

    ds = import_sessions(args.session)          # every check before anything is written
    try:
        write_atomic(ds, out)
    except OSError as err:
        return _write_failed("import", err, out, "rerun the same command")
    n_trials = int(ds["trial_present"].sum())
    print(f"dataset written to {out} ({ds.sizes['subject']} subjects, {n_trials} trials, "
          f"{ds.sizes['sample']} samples)")
    return EXIT_OK


def _reproduce(args: argparse.Namespace) -> int:
    import os
    import time

    try:
        from hcvstr.studies.runner import paper_names, reproduce
    except ImportError as err:
        raise ConfigError(f"hcvstr reproduce: the analysis layer is not available ({err})"
                          ) from None
    from hcvstr.studies.runner import DEFAULT_OUTPUT, committed_dir

    reference = committed_dir()
    if args.update_committed:
        if args.output is not None:
            raise ConfigError("hcvstr reproduce: --update-committed writes the checkout's "
                              "reproduction/; give it or -o DIR, not both")
        if reference is None:
            raise ConfigError("hcvstr reproduce --update-committed: hcvstr is not running from "
                              "a git checkout, so there is no committed reproduction/ to update")
        out = reference
    else:
        out = args.output or Path("reproduction-quick" if args.quick else DEFAULT_OUTPUT)
    papers = paper_names(args.paper)
    committed = None
    if args.check:
        from hcvstr.studies.check import load_committed

        if args.quick:
            raise ConfigError("hcvstr reproduce --check: a --quick run cannot be compared with "
                              "the committed full-size tables; drop --quick")
        if reference is None or not reference.is_dir():
            raise ConfigError("hcvstr reproduce --check: no committed reproduction/ to compare "
                              "with (hcvstr is not running from a checkout)")
        committed = load_committed(reference, papers)     # before the run may overwrite them
    from hcvstr.studies import runner

    # refused before anything is printed or compiled (reproduce() checks again)
    runner.check_reference_run(out, runner.environment(), quick=args.quick,
                               allow_dirty=args.allow_dirty)
    started = time.perf_counter()

    def say(line: str) -> None:
        if not args.quiet:
            print(line, file=sys.stderr, flush=True)

    from hcvstr.cohort import OutputError, WorkerDied

    # (a cold cache: on a terminal the first run's status line says it compiles; no line up
    # front, which a bad -o or --force would follow with its own)
    resume = ("rerun the same command with --force to resume (finished subjects are kept in "
              "the datasets' .parts/ directories)")
    try:
        written = reproduce(papers, out, jobs=args.jobs, quick=args.quick, force=args.force,
                            progress=say, allow_dirty=args.allow_dirty,
                            bars=False if args.quiet else None)
    except OutputError as err:
        print(f"hcvstr reproduce: {err.path}: cannot be written ({err.reason}); free space (or "
              f"fix the cause) and {resume}", file=sys.stderr)
        return EXIT_FAILED
    except WorkerDied as err:
        print(f"hcvstr reproduce: {err}; {resume}", file=sys.stderr)
        return EXIT_FAILED
    except OSError as err:
        return _write_failed("reproduce", err, out, resume)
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
    mismatch = False
    if committed is not None:
        from hcvstr.studies.check import compare_paper, format_differences, summary_line

        diffs = [d for p in papers for d in compare_paper(p, committed[p], out)]
        print(format_differences(diffs))
        print(f"check against the committed {reference}/: {summary_line(diffs)}")
        mismatch = bool(diffs)
    return EXIT_FAILED if failed or mismatch else EXIT_OK


def _json(path: Path) -> dict:
    import json

    return json.loads(path.read_text(encoding="utf-8"))


_COMMANDS = {"run": _run, "validate": _validate, "list": _list, "params": _params, "info": _info,
             "analyze": _analyze, "import": _import, "compare": _compare,
             "export": _export, "reproduce": _reproduce}
