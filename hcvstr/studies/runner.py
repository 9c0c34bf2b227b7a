"""The generic study runner: run a paper's shipped protocols, analyse, score and summarise them.

``hcvstr reproduce huang2024 | bett2012 | tolman1930 | all`` calls :func:`reproduce`. For each
paper it runs the paper's shipped protocols at full size with each protocol's own
``[cohort].seed`` (the evaluation seeds), analyses each dataset with
:func:`hcvstr.analysis.report.write_report`, and writes::

    <out>/<paper>/<protocol>.nc        the datasets (large; not committed)
    <out>/<paper>/<protocol>/          each run's full report (report.md, figures, tables)
    <out>/<paper>/scorecard.csv        every finding of the paper's protocols, one row each,
                                       with the verdict and each side's mean ± SD over rats
    <out>/<paper>/extra_checks.csv     the paper's claims that are not single-dataset findings
                                       (convergence, steadiness, static vs dynamic maze)
    <out>/<paper>/path_lengths.csv     huang2024: Tables 3 and 4 in the paper's form
    <out>/<paper>/run.json             settings, provenance, wall and CPU times
    <out>/<paper>/figures/*.png        the figures the summary and docs/reproduction.md show
                                       (small palette PNGs)
    <out>/<paper>/summary.md           one page: per experiment the paper's claim, our numbers,
                                       the figures and the verdicts

What is particular to a paper (its protocols, key and extra figures, extra tables) is its
:class:`~hcvstr.studies.Paper` in :mod:`hcvstr.studies.huang2024` and
:mod:`hcvstr.studies.bett2012`; this loop names no protocol. The summary and the tables of
``docs/reproduction.md`` are rendered by
:mod:`hcvstr.studies.reproduction_tables` from the CSV and JSON files alone, so they can be
regenerated after a new run.

The committed reference tables live in the checkout's ``reproduction/`` (:func:`committed_dir`);
a run writes there only when asked to (``hcvstr reproduce --update-committed``), and not from a
checkout whose code differs from its commit (:func:`check_reference_run`). Any other output
directory is an experiment; :mod:`hcvstr.studies.check` compares one with the committed tables.

Examples
--------
>>> reproduce(["huang2024"], "reproduction-run", jobs=2)  # doctest: +SKIP
{'huang2024': PosixPath('reproduction-run/huang2024/summary.md')}
"""

from __future__ import annotations

# basic
import datetime as _dt
import json
import multiprocessing
import os
import signal
import sys
import time
from collections.abc import Callable, Iterable, Iterator, Sequence
from concurrent.futures import Future, ProcessPoolExecutor
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

# framework
import pandas as pd

# hcvstr
from hcvstr import ConfigError, __version__
from hcvstr.analysis.data import MissingData, open_result
from hcvstr.analysis.findings import counted, load_findings
from hcvstr.analysis.measures import trial_table
from hcvstr.analysis.report import write_report
from hcvstr.cohort import LocalWorkers, check_output, local_workers, run_cohort
from hcvstr.protocol import Protocol, load_protocol
from hcvstr.provenance import checkout_root, environment

from . import Paper, bett2012, huang2024, scoring, tolman1930
from .huang2024 import FINAL_EPISODES

__all__ = [
    "PAPERS",
    "PAPER_NAMES",
    "QUICK_SUBJECTS",
    "QUICK_SCALE",
    "DEFAULT_OUTPUT",
    "Paper",
    "check_reference_run",
    "committed_dir",
    "paper_names",
    "reproduce",
]

#: The papers ``hcvstr reproduce`` knows, by name.
PAPERS: dict[str, Paper] = {p.name: p for p in (huang2024.PAPER, bett2012.PAPER,
                                                 tolman1930.PAPER)}
#: The names ``hcvstr reproduce`` accepts (``all``: every paper).
PAPER_NAMES = (*PAPERS, "all")

#: Where ``hcvstr reproduce`` writes by default (relative to the working directory; git-ignored
#: in a checkout): never the committed ``reproduction/``.
DEFAULT_OUTPUT = "reproduction-run"

#: ``--quick``: subjects per group and episode scale of the shortened runs.
QUICK_SUBJECTS = 3
QUICK_SCALE = 0.2

_REPORT_OUTPUTS = ("report.md", "scorecard.csv", "errors.log", "figures/*.png", "figures/*.pdf",
                   "tables/*.csv", "tables/*.csv.gz")


def paper_names(which: str) -> list[str]:
    """The papers of a ``hcvstr reproduce`` argument (``"all"``: every paper).

    Raises
    ------
    ConfigError
        For an unknown name.
    """
    if which == "all":
        return list(PAPERS)
    if which not in PAPERS:
        raise ConfigError(f"{which}: unknown paper; expected one of {', '.join(PAPER_NAMES)} "
                          "(e.g. hcvstr reproduce huang2024)")
    return [which]


def _small_png(src: Path, dst: Path) -> None:
    """Copy a figure as a 64-colour palette PNG (about a quarter of the size)."""
    from PIL import Image

    dst.parent.mkdir(parents=True, exist_ok=True)
    with Image.open(src) as im:
        rgb = im.convert("RGB")
        q = rgb.quantize(colors=64, method=Image.Quantize.MEDIANCUT, dither=Image.Dither.NONE)
        q.save(dst, optimize=True)


# ----------------------------------------------------------------------------------------------
# The run
# ----------------------------------------------------------------------------------------------

def committed_dir() -> Path | None:
    """The checkout's ``reproduction/``, whose tables are committed (None outside a checkout)."""
    root = checkout_root()
    return None if root is None else root / "reproduction"


def _is_committed(out: Path) -> bool:
    ref = committed_dir()
    return ref is not None and out.resolve() == ref.resolve()


def check_reference_run(out: str | Path, env: dict, *, quick: bool = False,
                        allow_dirty: bool = False) -> None:
    """Refuse to write the committed tables from code that is not a commit.

    Parameters
    ----------
    out : str or Path
        The output directory of the run.
    env : dict
        :func:`hcvstr.provenance.environment` of this process.
    quick, allow_dirty : bool
        A quick run never writes the committed tables; ``allow_dirty`` (``--allow-dirty``)
        lets an experiment from a modified checkout write them (``run.json`` then says
        ``git_dirty: true``).

    Raises
    ------
    ConfigError
        When ``out`` is the checkout's ``reproduction/`` and the run is quick, or the
        checkout's code differs from its commit (or git cannot tell) without ``allow_dirty``.
    """
    if not _is_committed(Path(out)):
        return
    if quick:
        raise ConfigError(f"{out}: a --quick run cannot replace the committed reference tables; "
                          "give another -o DIR (default reproduction-quick/)")
    if env.get("git_dirty") is not False and not allow_dirty:
        what = ("git cannot tell whether the checkout is modified" if env.get("git_dirty") is None
                else "the checkout has changes not committed (" +
                ", ".join(env.get("git_changes", [])[:5]) + ")")
        raise ConfigError(f"{out}: the committed reference run must be made from a commit, but "
                          f"{what}; commit them, or add --allow-dirty for an experiment")


def _clear_report(out: Path) -> None:
    """Remove the files a previous report of this protocol wrote (nothing else)."""
    for pattern in _REPORT_OUTPUTS:
        for p in out.glob(pattern):
            if p.is_file():
                p.unlink()


def _fmt_s(seconds: float) -> str:
    return f"{seconds:.1f} s" if seconds < 120 else f"{seconds / 60:.1f} min"


def _plan(papers: Sequence[str], out: Path, quick: bool, force: bool
          ) -> dict[str, list[tuple[str, Protocol, Path]]]:
    """Load every protocol and check every output before anything runs."""
    if out.exists() and not out.is_dir():
        raise ConfigError(f"{out}: is a file; expected a directory for the reproduction "
                          "(e.g. -o reproduction-run)")
    plan = {}
    for name in papers:
        items = []
        for stem in PAPERS[name].protocols:
            p = load_protocol(stem)
            if quick:
                p = p.shortened(subjects=QUICK_SUBJECTS, episodes_scale=QUICK_SCALE)
            nc = out / name / f"{stem}.nc"
            check_output(nc, force=force)
            items.append((stem, p, nc))
        plan[name] = items
    return plan


def _cpu() -> float:
    """CPU seconds so far of this process and of every child process it has waited for."""
    t = os.times()
    return t.user + t.system + t.children_user + t.children_system


@dataclass
class _Analysis:
    """What the analysis of one protocol's dataset gives the paper's summary."""

    skipped: list[str]
    failed: list[str]
    card: pd.DataFrame
    tables: Any                 # the paper's PaperTables with this protocol added, or None
    shown: list[dict[str, str]]
    seconds: float
    cpu_s: float
    step_cpu_s: dict[str, float]
    finished: float             # time.monotonic() when it finished


def _analyse(name: str, stem: str, nc: Path, rdir: Path, jobs: int, t_run: float,
             tag: str, progress: Callable[[str], object]) -> _Analysis:
    """Report, extra figures, scorecard sides, paper tables and key figures of one dataset."""
    paper = PAPERS[name]
    pdir = rdir.parent
    findings = _findings()
    t1, c1 = time.perf_counter(), _cpu()
    _clear_report(rdir)
    ds = open_result(nc)
    t = trial_table(ds)
    report = write_report(nc, rdir, progress=lambda line: progress(f"    {line}"), jobs=jobs,
                          dataset=ds, trials=t)
    skipped = [f"{step}: skipped — {why}" for step, why in report.skipped]
    failed = [f"{step}: FAILED — {err}" for step, err in report.failed]
    for label, draw in paper.extra_figures.get(stem, ()):
        try:
            made = draw(t, rdir, findings)
            progress(f"    extra figure: {made}")
        except MissingData as err:
            skipped.append(f"figure: {label}: skipped — {err}")
            progress(f"    extra figure: {label}: skipped — {err}")
    card = (pd.read_csv(rdir / "scorecard.csv", keep_default_na=False,
                        na_values=["", "nan", "NaN"])
            if (rdir / "scorecard.csv").is_file() else pd.DataFrame())
    if len(card):
        sides = pd.DataFrame([scoring.finding_sides(findings[fid], t) for fid in card["id"]])
        card = pd.concat([card.reset_index(drop=True), sides], axis=1)
        card.insert(0, "protocol", stem)
    tables = None
    if paper.tables is not None:
        tables = paper.tables()
        tables.add(stem, ds, t)
    ds.close()
    for p in pdir.glob(f"figures/{stem}-*.png"):
        p.unlink()
    shown = []
    for fig, caption in paper.key_figures.get(stem, ()):
        src = rdir / "figures" / f"{fig}.png"
        if src.is_file():
            _small_png(src, pdir / "figures" / f"{stem}-{fig}.png")
            shown.append(dict(name=fig, caption=caption, path=f"figures/{stem}-{fig}.png"))
    t_an, cpu_an = time.perf_counter() - t1, _cpu() - c1
    claims = counted(card) if len(card) else card
    n_yes = int((claims["reproduced"] == "yes").sum()) if len(card) else 0
    progress(f"{tag}: {n_yes} of {len(claims)} findings reproduced{_controls(card)}; "
             f"{_fmt_s(t_run + t_an)} (run {_fmt_s(t_run)}, analysis {_fmt_s(t_an)}, "
             f"{cpu_an:.1f} s CPU)")
    return _Analysis(skipped, failed, card, tables, shown, t_an, cpu_an,
                     dict(report.step_cpu_s), time.monotonic())


def _controls(card: pd.DataFrame) -> str:
    """", and k controls beside them" for a scorecard with ablations or variants (else "")."""
    n = len(card) - len(counted(card)) if len(card) else 0
    return f" (and {n} control{'s' if n != 1 else ''} beside them, not counted)" if n else ""


_FINDINGS: dict | None = None


def _findings() -> dict:
    global _FINDINGS
    if _FINDINGS is None:
        _FINDINGS = {f.id: f for f in load_findings()}
    return _FINDINGS


#: The progress callable of the analysis lane (inherited by its forked worker).
_LANE_PROGRESS: Callable[[str], object] = print


def _lane_init() -> None:
    """In the analysis lane's worker: Ctrl-C is the parent's to handle."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def _lane_analyse(*args) -> _Analysis:
    return _analyse(*args, progress=_LANE_PROGRESS)


def _lane(jobs: int, progress: Callable[[str], object]) -> ProcessPoolExecutor | None:
    """One forked process that analyses each dataset while the next protocol runs.

    With ``jobs`` > 1 the analysis of a protocol overlaps the simulation of the next (the
    analysis has serial stretches; the cohort's workers wait on their slowest subject). Made
    before any other process or thread exists, so the fork copies a quiet process; None where
    the platform cannot fork, or with ``jobs == 1`` (everything then runs here, in order).
    """
    global _LANE_PROGRESS
    if jobs < 2 or "fork" not in multiprocessing.get_all_start_methods():
        return None
    _LANE_PROGRESS = progress
    _findings()
    lane = ProcessPoolExecutor(max_workers=1, mp_context=multiprocessing.get_context("fork"),
                               initializer=_lane_init)
    lane.submit(int).result()           # fork now
    return lane


def _stop(lane: ProcessPoolExecutor) -> None:
    """Stop the lane's worker without waiting for its analysis to finish (Ctrl-C)."""
    procs = list((getattr(lane, "_processes", None) or {}).values())
    lane.shutdown(wait=False, cancel_futures=True)
    for proc in procs:
        proc.terminate()
        proc.join(timeout=1.0)


@dataclass
class _PaperRun:
    """A paper in progress: its start, its protocols' runs and their analyses."""

    name: str
    started: float
    load: float | None
    runs: list[dict[str, Any]] = field(default_factory=list)
    analyses: list[Future | _Analysis] = field(default_factory=list)


def reproduce(papers: Iterable[str], out_dir: str | Path = DEFAULT_OUTPUT, *, jobs: int = 2,
              quick: bool = False, force: bool = False, bars: bool | None = None,
              progress: Callable[[str], object] = print,
              allow_dirty: bool = False) -> dict[str, Path]:
    """Run, analyse and summarise the shipped protocols of each paper.

    Parameters
    ----------
    papers : iterable of str
        Names from :data:`PAPERS`.
    out_dir : str or Path, default=DEFAULT_OUTPUT
        The output directory; each paper writes ``<out_dir>/<paper>/``. The checkout's
        committed ``reproduction/`` only from a clean checkout (:func:`check_reference_run`).
    jobs : int, default=2
        Local processes for the cohort runs (:func:`hcvstr.cohort.run_cohort`) and for each
        report's steps (:func:`~hcvstr.analysis.report.write_report`). With more than one,
        each dataset is analysed in a forked process while the next protocol runs.
    quick : bool, default=False
        A shortened run (:data:`QUICK_SUBJECTS` subjects per group, every phase scaled by
        :data:`QUICK_SCALE`) that checks the pipeline, not the results.
    force : bool, default=False
        Overwrite existing datasets. Without it an existing dataset is an error (checked for
        every protocol before anything runs).
    bars : bool, optional
        The cohort runner's progress bars (default: when stderr is a terminal).
    progress : callable, default=print
        Called with one line per protocol and step.
    allow_dirty : bool, default=False
        Let a modified checkout write the committed ``reproduction/`` (an experiment).

    Returns
    -------
    dict of str to Path
        Each paper's ``summary.md``.

    Raises
    ------
    ConfigError
        For an unknown paper, an output that exists without ``force``, an output directory
        that is a file, or the committed ``reproduction/`` from a modified checkout; nothing is
        written then.

    Notes
    -----
    ``run.json`` records per protocol the wall time (``run_s``, ``analysis_s``) and the CPU
    time (``run_cpu_s``, ``analysis_cpu_s``: user + system of every process that did the work,
    workers included, and per report step ``analysis_step_cpu_s``), and per paper ``wall_s``
    (from its start until its last analysis finished, plus its summary) and ``cpu_s``. CPU time
    is what to compare across runs on a shared machine. It also records where the run was
    made: :func:`hcvstr.provenance.environment` (hcvstr's, Python's and the libraries' versions,
    the CPU model, the platform and C library, the git commit and whether the checkout was
    modified).
    """
    names = list(papers)
    for n in names:
        paper_names(n)
    out = Path(out_dir)
    env = environment()
    check_reference_run(out, env, quick=quick, allow_dirty=allow_dirty)
    plan = _plan(names, out, quick, force)
    bars = sys.stderr.isatty() if bars is None else bars
    lane = _lane(jobs, progress)
    written: dict[str, Path] = {}
    try:
        todo: list[_PaperRun] = []
        with _cohort_workers(jobs) as workers:       # started once, for every protocol
            for name in names:
                todo.append(_run_paper(name, plan[name], out, jobs, quick, force, bars, lane,
                                       workers, progress))
                while todo and _ready(todo[0]):      # summarise each paper once it is done
                    pr = todo.pop(0)
                    written[pr.name] = _finish_paper(pr, out, jobs, quick, env, progress)
        for pr in todo:
            written[pr.name] = _finish_paper(pr, out, jobs, quick, env, progress)
    except BaseException:
        if lane is not None:
            _stop(lane)
        raise
    if lane is not None:
        lane.shutdown(wait=True)
    return written


@contextmanager
def _cohort_workers(jobs: int) -> Iterator[LocalWorkers | None]:
    """The worker processes every protocol's cohort runs on (None with ``jobs == 1``)."""
    if jobs < 2:
        yield None
        return
    with local_workers(jobs) as workers:
        yield workers


def _ready(pr: _PaperRun) -> bool:
    return all(not isinstance(a, Future) or a.done() for a in pr.analyses)


def _run_paper(name: str, items: list[tuple[str, Protocol, Path]], out: Path, jobs: int,
               quick: bool, force: bool, bars: bool, lane: ProcessPoolExecutor | None,
               workers: LocalWorkers | None, progress: Callable[[str], object]) -> _PaperRun:
    """Run each protocol of a paper; analyse each dataset (in the lane, or here)."""
    pdir = out / name
    pr = _PaperRun(name, time.monotonic(),
                   os.getloadavg()[0] if hasattr(os, "getloadavg") else None)
    size = (f"quick: {QUICK_SUBJECTS} subjects per group, episodes × {QUICK_SCALE:g}"
            if quick else "full size")
    progress(f"reproduce {name} ({size}, {len(items)} protocols) -> {pdir}/")
    runs: list[dict[str, Any] | None] = [None] * len(items)
    analyses: list[Future | _Analysis | None] = [None] * len(items)
    for n, i in enumerate(sorted(range(len(items)), key=lambda i: -_work(items[i][1])), 1):
        stem, protocol, nc = items[i]
        tag = f"[{name} {n}/{len(items)}] {stem}"
        t0, cpu0 = time.perf_counter(), _cpu()
        w0 = workers.cpu_s if workers is not None else 0.0
        progress(f"{tag}: run {len(protocol.groups)} groups × {protocol.subjects} rats × "
                 f"{protocol.n_episodes} episodes (seed {protocol.seed}, jobs {jobs})")
        run_cohort(protocol, nc, jobs=jobs, force=force, progress=bars, workers=workers)
        t_run = time.perf_counter() - t0
        cpu_run = _cpu() - cpu0 + (workers.cpu_s - w0 if workers is not None else 0.0)
        progress(f"{tag}: dataset {nc} in {_fmt_s(t_run)} ({cpu_run:.1f} s CPU)")
        runs[i] = dict(protocol=stem, name=protocol.name, seed=protocol.seed,
                       groups=[g.name for g in protocol.groups],
                       subjects=protocol.subjects, episodes=protocol.n_episodes,
                       episodes_scale=protocol.episodes_scale, dataset=nc.name,
                       report=f"{stem}/report.md", run_s=round(t_run, 2),
                       run_cpu_s=round(cpu_run, 2))
        args = (name, stem, nc, pdir / stem, jobs, t_run, tag)
        if lane is None:
            analyses[i] = _analyse(*args, progress=progress)
        else:
            analyses[i] = lane.submit(_lane_analyse, *args)
    pr.runs = [r for r in runs if r is not None]
    pr.analyses = [a for a in analyses if a is not None]
    return pr


def _work(protocol: Protocol) -> int:
    """A protocol's size for ordering the runs: subjects × episodes × steps allowed per episode.

    The largest runs first, so that the analysis left when the last run ends (the only one
    nothing overlaps) is a small one; the runs' results do not depend on the order.
    """
    return protocol.n_subjects * protocol.n_episodes * protocol.rewards.max_steps


def _finish_paper(pr: _PaperRun, out: Path, jobs: int, quick: bool, env: dict,
                  progress: Callable[[str], object]) -> Path:
    """Wait for the paper's analyses; write scorecard.csv, its tables, run.json, summary.md."""
    from .reproduction_tables import render_summary

    name, paper, pdir = pr.name, PAPERS[pr.name], out / pr.name
    results = [a.result() if isinstance(a, Future) else a for a in pr.analyses]
    t2, c2 = time.monotonic(), time.process_time()
    cards, runs = [], []
    tables = paper.tables() if paper.tables is not None else None
    for run, a in zip(pr.runs, results, strict=True):
        if len(a.card):
            cards.append(a.card)
        if tables is not None and a.tables is not None:
            tables.merge(a.tables)
        head = {k: v for k, v in run.items() if k not in ("run_s", "run_cpu_s")}
        runs.append(dict(head, figures=a.shown, skipped=a.skipped, failed=a.failed,
                         run_s=run["run_s"], analysis_s=round(a.seconds, 2),
                         total_s=round(run["run_s"] + a.seconds, 2),
                         run_cpu_s=run["run_cpu_s"], analysis_cpu_s=round(a.cpu_s, 2),
                         total_cpu_s=round(run["run_cpu_s"] + a.cpu_s, 2),
                         analysis_step_cpu_s=a.step_cpu_s))
    card = pd.concat(cards, ignore_index=True) if cards else pd.DataFrame()
    card.to_csv(pdir / "scorecard.csv", index=False)
    if tables is not None:
        tables.write(pdir)
    meta = dict(paper=name, citation=paper.citation, quick=quick,
                quick_subjects=QUICK_SUBJECTS if quick else None,
                quick_scale=QUICK_SCALE if quick else None, jobs=jobs,
                hcvstr_version=__version__, git_commit=env["git_commit"],
                git_dirty=env["git_dirty"], git_changes=env["git_changes"],
                created=_dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
                cpu_count=os.cpu_count(), load_average_at_start=pr.load,
                python=env["python"], python_implementation=env["python_implementation"],
                versions=env["versions"], cpu_model=env["cpu_model"], machine=env["machine"],
                platform=env["platform"], libc=env["libc"],
                final_episodes=FINAL_EPISODES, protocols=runs)
    summary = pdir / "summary.md"
    done = max([pr.started, *(a.finished for a in results)])
    cpu = sum(r["total_cpu_s"] for r in runs) + time.process_time() - c2
    meta["wall_s"] = round(done - pr.started + time.monotonic() - t2, 2)
    meta["cpu_s"] = round(cpu, 2)
    (pdir / "run.json").write_text(json.dumps(meta, indent=2) + "\n", encoding="utf-8")
    summary.write_text(render_summary(pdir), encoding="utf-8")
    claims = counted(card) if len(card) else card
    n_yes = int((claims["reproduced"] == "yes").sum()) if len(card) else 0
    progress(f"[{name}] wrote {summary}, scorecard.csv ({len(card)} findings) in "
             f"{_fmt_s(time.monotonic() - t2)}; {n_yes} of {len(claims)} findings "
             f"reproduced{_controls(card)}; wall time {_fmt_s(meta['wall_s'])}, "
             f"CPU {_fmt_s(meta['cpu_s'])}")
    return summary
