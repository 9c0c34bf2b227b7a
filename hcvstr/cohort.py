"""Run a protocol's cohort — serially, on local processes, or on a Dask cluster — to one file.

Each subject is an independent job (:func:`subject_job`): its generator derives from the root seed
and its (group, subject) position, so the dataset is identical bit for bit however the jobs are
spread. Finished subjects are kept in ``<OUT>.parts/`` as they arrive; rerunning the same
command after an interruption runs only the missing ones. The final file is combined from the
subjects (those of this run from memory, resumed ones from their parts) and written
atomically; then the parts are removed. Several protocols can share one pool of worker
processes (:func:`local_workers`), so that each worker imports hcvstr and loads its compiled
code once (``hcvstr reproduce`` does).

Examples
--------
>>> from pathlib import Path
>>> from hcvstr.protocol import load_protocol
>>> from hcvstr.cohort import run_cohort
>>> p = load_protocol("tmaze_reversal").shortened(subjects=2, episodes_scale=0.1)
>>> run_cohort(p, Path("results/tmaze_short.nc"), progress=False)   # doctest: +SKIP
PosixPath('results/tmaze_short.nc')
"""

from __future__ import annotations

# basic
import logging
import multiprocessing
import os
import signal
import sys
import threading
import time
from collections.abc import Callable, Iterator
from concurrent.futures import ProcessPoolExecutor, as_completed
from concurrent.futures.process import BrokenProcessPool
from contextlib import contextmanager
from dataclasses import dataclass, field
from functools import partial
from pathlib import Path

# framework
import xarray as xr
from tqdm import tqdm

# hcvstr
from ._numba_cache import LOOPS, ensure_fresh
from .dataset import PartStore, combine, run_key, subject_dataset, write_atomic
from .params import ConfigError
from .protocol import Protocol
from .task import run_subject

__all__ = ["subject_job", "check_output", "check_writable", "compiled_code_is_cold",
           "COMPILING", "COMPILED", "warm_up", "compile_status", "exit_at_next_interrupt",
           "LocalWorkers", "local_workers", "run_cohort", "run_protocol", "OutputError",
           "WorkerDied"]

class OutputError(Exception):
    """A run's output (a subject's part or the final dataset) could not be written.

    The message is one line: the path, the error, where the finished subjects are kept and that
    rerunning the same command resumes.

    Attributes
    ----------
    path : Path
        The file or directory that could not be written.
    reason : str
        The error (``"[Errno 28] No space left on device"``).
    parts : Path
        The directory that keeps the run's finished subjects.
    """

    def __init__(self, path: Path, err: OSError | str, parts: Path):
        self.path, self.parts = path, parts
        if isinstance(err, str):
            self.reason = err
        elif err.strerror:
            self.reason = f"[Errno {err.errno}] {err.strerror}"
        else:
            self.reason = f"{type(err).__name__}: {err}"
        super().__init__(f"{path}: cannot be written ({self.reason}); the finished subjects are "
                         f"kept in {parts}/ — free space (or fix the cause) and rerun the same "
                         "command to resume")


class WorkerDied(Exception):
    """A local worker process died while it ran a subject (a signal, the out-of-memory killer).

    The message names the subject and how the process ended (``str(err)``, one line).
    """


def subject_job(protocol: Protocol, subject: int,
                progress: Callable[[int], object] | None = None) -> xr.Dataset:
    """Run one subject (by its index in the cohort) and return its one-subject dataset."""
    group, index = protocol.subject(subject)
    return subject_dataset(protocol, run_subject(protocol, group, index, progress=progress))


#: A worker's CPU time when it last reported (see :func:`_timed_job`).
_REPORTED_CPU = 0.0


#: In a pool worker: where it announces each subject it starts (see :func:`_announce`).
_ANNOUNCE = None


def _announce(subject: int) -> None:
    """Tell the parent that this worker process starts ``subject`` (read if the worker dies).

    One small write to a pipe shared by the pool's workers, without a lock (a write of less
    than ``PIPE_BUF`` bytes is atomic), so that a worker killed at any moment cannot block the
    others. Nothing is announced outside a pool.
    """
    if _ANNOUNCE is not None:
        try:
            _ANNOUNCE.send_bytes(f"{os.getpid()} {subject}".encode())
        except OSError:
            pass


def _timed_job(protocol: Protocol, subject: int) -> tuple[xr.Dataset, float]:
    """:func:`subject_job` in a pool worker, with the worker's CPU seconds since its last report.

    The first report of a worker includes its start (interpreter, imports, loading the
    compiled code), so the reports of a pool sum to its workers' CPU time while it lives.
    """
    global _REPORTED_CPU
    _announce(subject)
    ds = subject_job(protocol, subject)
    now = time.process_time()
    used, _REPORTED_CPU = now - _REPORTED_CPU, now
    return ds, used


#: The status line while a run first compiles the model (numba's cache is cold), with the
#: elapsed seconds; ``hcvstr reproduce`` prints it once, before its first run.
COMPILING = "compiling the model (once; later runs reuse the compiled code)"

#: The line that ends the status: ``COMPILED.format(seconds)``.
COMPILED = "compiled the model in {:.0f} s (once; later runs reuse the compiled code)"


def warm_up(protocol: Protocol) -> None:
    """Compile the model in this process: one subject of each group, one episode per phase.

    Every group's preset and lesion takes its compiled path once, so the runs that follow (in
    this process, or in local workers, which load numba's cache) start at once. Nothing of it
    is kept; each subject's generator is its own (the run's results do not change).
    """
    short = protocol.shortened(subjects=1, episodes_scale=1e-9)
    for group in range(len(short.groups)):
        run_subject(short, group, 0)


@contextmanager
def compile_status(show: bool, stream=None) -> Iterator[None]:
    """While the block compiles the model: one status line with the elapsed time.

    On a terminal the line updates every second (``compiling the model (...) … 42 s``) and ends
    as :data:`COMPILED`; otherwise only that final line is printed. ``show=False``: nothing.
    """
    stream = sys.stderr if stream is None else stream
    start = time.monotonic()
    tty = show and hasattr(stream, "isatty") and stream.isatty()
    stop = threading.Event()

    def tick() -> None:
        while True:
            stream.write(f"\r{COMPILING} … {time.monotonic() - start:.0f} s")
            stream.flush()
            if stop.wait(1.0):
                return

    ticker = threading.Thread(target=tick, name="hcvstr-compile-status", daemon=True)
    if tty:
        ticker.start()
    try:
        yield
    except BaseException:
        if tty:
            stop.set()
            ticker.join()
            stream.write("\n")
        raise
    if tty:
        stop.set()
        ticker.join()
    if show:
        stream.write(("\r\033[K" if tty else "")
                     + COMPILED.format(time.monotonic() - start) + "\n")
        stream.flush()


def _compile_first(protocol: Protocol, local: bool, show: bool) -> None:
    """Before a run's bars: compile the model here if numba's cache is cold (local runs only).

    The bars then start with the first episode, and their rate and ETA leave the compilation
    out; local workers load the compiled code instead of each compiling it. A remote Dask
    cluster's workers have caches of their own.
    """
    if local and compiled_code_is_cold():
        with compile_status(show):
            warm_up(protocol)


def _cache_dirs() -> list[Path]:
    """Where numba caches hcvstr's compiled code: ``hcvstr/__pycache__``, ``NUMBA_CACHE_DIR``."""
    dirs = [Path(__file__).resolve().parent / "__pycache__"]
    if os.environ.get("NUMBA_CACHE_DIR"):
        dirs.append(Path(os.environ["NUMBA_CACHE_DIR"]))
    return dirs


def compiled_code_is_cold() -> bool:
    """Whether the next run must compile the model: numba has not cached every episode loop.

    Cheap (a directory listing): numba keeps one ``<module>.<function>-<line>.<python>.nbi``
    index per compiled function in ``hcvstr/__pycache__`` (or under ``NUMBA_CACHE_DIR``); the
    cache is warm when each of :data:`hcvstr._numba_cache.LOOPS` has one (a half-finished
    compilation leaves some), and :func:`hcvstr._numba_cache.ensure_fresh` (called first)
    deletes them all when a compiled source changed.
    """
    ensure_fresh()
    missing = set(LOOPS)
    for place in _cache_dirs():
        try:
            missing -= {f for f in missing if next(place.rglob(f"{f}-*.nbi"), None) is not None}
        except OSError:
            continue
    return bool(missing)


def check_output(out: Path, *, force: bool) -> None:
    """Refuse an output path that cannot be written, or that exists without ``force``.

    Raises
    ------
    ConfigError
        One line naming the path and what to do.
    """
    if out.is_dir():
        raise ConfigError(f"{out}: is a directory; expected a file name (e.g. -o results/run.nc)")
    if out.exists() and not force:
        raise ConfigError(f"{out}: exists; pass --force to overwrite it")
    check_writable(out, "a file name in a writable directory (e.g. -o results/run.nc)")


def check_writable(out: Path, expected: str) -> None:
    """Refuse a path whose nearest existing directory cannot be written; nothing is created.

    The check writes (and deletes) an empty temporary file in the nearest existing ancestor of
    ``out``: permission bits alone do not tell (``root`` passes ``os.access`` on ``/proc``).

    Raises
    ------
    ConfigError
        ``"<out>: cannot be written (<why>); expected <expected>"``.
    """
    import tempfile

    parent = next((p for p in out.absolute().parents if p.exists()), None)
    if parent is None or not parent.is_dir():
        raise ConfigError(f"{out}: cannot be written ({parent} is a file, not a directory); "
                          f"expected {expected}")
    try:
        fd, probe = tempfile.mkstemp(prefix=".hcvstr-write-check-", dir=parent)
    except OSError as err:
        raise ConfigError(f"{out}: cannot be written ({parent} is not writable: "
                          f"{err.strerror or err}); expected {expected}") from None
    os.close(fd)
    os.unlink(probe)


def run_cohort(protocol: Protocol, out: Path, *, jobs: int = 1, scheduler: str | None = None,
               force: bool = False, progress: bool = True,
               workers: LocalWorkers | None = None) -> Path:
    """Run every subject of the protocol and write the dataset to ``out``.

    Parameters
    ----------
    protocol : Protocol
        The validated (possibly shortened) experiment.
    out : Path
        The netCDF file to write.
    jobs : int, default=1
        Local processes (1: run in this process); with ``scheduler="local"``, the number of
        workers of the local Dask cluster.
    scheduler : str, optional
        ``"local"`` for a Dask ``LocalCluster`` on this machine, or the address of a running
        Dask scheduler (e.g. ``"tcp://10.0.0.5:8786"``).
    force : bool, default=False
        Overwrite an existing ``out`` (and discard parts of a different run).
    progress : bool, default=True
        Show progress bars (subjects and episodes) on stderr.
    workers : LocalWorkers, optional
        A pool of local worker processes to run the subjects on (from :func:`local_workers`),
        kept for the caller's next run; ``jobs`` and ``scheduler`` are then ignored.

    Returns
    -------
    Path
        ``out``.

    Raises
    ------
    ConfigError
        For an output that exists without ``force``, parts of another run, or a scheduler that
        cannot be reached or is not installed.
    OutputError
        When a part or the dataset cannot be written (a full disk, any ``OSError``): the parts
        written so far stay, and the same call resumes.
    WorkerDied
        When a local worker process died while it ran a subject.
    """
    check_output(out, force=force)
    n_ep = protocol.n_episodes
    bars = dict(disable=not progress, file=sys.stderr, dynamic_ncols=True)
    fresh: dict[int, xr.Dataset] = {}
    parts = out.with_name(out.name + ".parts")
    where = (_shared(workers) if workers is not None        # bad --scheduler: nothing written
             else _workers(jobs, scheduler))
    with where as run_subjects:
        with _writing(parts, parts):
            store = PartStore(out, run_key(protocol), discard_other=force)
        done = store.done()
        todo = [s for s in range(protocol.n_subjects) if s not in done]
        if todo:
            _compile_first(protocol, workers is not None or scheduler in (None, "local"),
                           progress)
        with tqdm(total=protocol.n_subjects, initial=len(done), desc="subjects", unit="rat",
                  position=0, **bars) as subjects, \
                tqdm(total=protocol.n_subjects * n_ep, initial=len(done) * n_ep,
                     desc="episodes", unit="ep", position=1, **bars) as episodes:
            for subject, ds in run_subjects(protocol, todo, episodes.update):
                with _ctrl_c_after(), _writing(store.dir, parts):
                    store.write(subject, ds)
                fresh[subject] = ds
                subjects.update(1)
    # a subject of this run as it came (equal to its part read back: tests/test_cohort.py)
    final = combine([fresh[s] if s in fresh else store.read(s)
                     for s in range(protocol.n_subjects)], protocol)
    with _writing(out, parts):
        write_atomic(final, out)
    store.remove()
    return out


@contextmanager
def _writing(path: Path, parts: Path) -> Iterator[None]:
    """Turn an ``OSError`` of the block (a write of ``path``) into an :class:`OutputError`.

    The netCDF library reports a full disk as ``RuntimeError("NetCDF: HDF error")``, without
    an errno: that error names the space left on the file system instead.
    """
    try:
        yield
    except OSError as err:
        where = Path(err.filename) if isinstance(err.filename, (str, os.PathLike)) else path
        raise OutputError(where, err, parts) from None
    except RuntimeError as err:
        if not str(err).startswith("NetCDF:"):
            raise
        try:
            import shutil

            free = shutil.disk_usage(path.absolute().parent).free
            space = f"; {free / 1e6:.1f} MB free on its file system"
        except OSError:
            space = ""
        raise OutputError(path, f"{err}{space}", parts) from None


def run_protocol(protocol: Protocol | str | Path, *, jobs: int = 1,
                 scheduler: str | None = None, progress: bool = False) -> xr.Dataset:
    """Run every subject of a protocol in memory and return the run's dataset.

    The same dataset as the file :func:`run_cohort` writes (``docs/datasets.md``; equal to it
    read back, but for the ``created`` and ``history`` attributes), for Python users: nothing
    is written and nothing is resumed.

    Parameters
    ----------
    protocol : Protocol, str or Path
        A validated protocol, or a protocol file or shipped name (``hcvstr list``).
    jobs, scheduler : optional
        Where the subjects run, as for :func:`run_cohort`.
    progress : bool, default=False
        Show progress bars on stderr.

    Returns
    -------
    xarray.Dataset

    Examples
    --------
    >>> from hcvstr.cohort import run_protocol
    >>> from hcvstr.protocol import load_protocol
    >>> ds = run_protocol(load_protocol("tmaze_reversal").shortened(subjects=2,
    ...                                                             episodes_scale=0.1))
    >>> ds.sizes["subject"]
    2
    """
    if not isinstance(protocol, Protocol):
        from .protocol import load_protocol

        protocol = load_protocol(protocol)
    parts: dict[int, xr.Dataset] = {}
    bars = dict(disable=not progress, file=sys.stderr, dynamic_ncols=True)
    with _workers(jobs, scheduler) as run_subjects:
        _compile_first(protocol, scheduler in (None, "local"), progress)
        with tqdm(total=protocol.n_subjects * protocol.n_episodes, desc="episodes", unit="ep",
                  **bars) as episodes:
            for subject, ds in run_subjects(protocol, list(range(protocol.n_subjects)),
                                            episodes.update):
                parts[subject] = ds
    return combine([parts[s] for s in range(protocol.n_subjects)], protocol)


Runner = Callable[[Protocol, list[int], Callable[[int], object]],
                  Iterator[tuple[int, xr.Dataset]]]


@contextmanager
def _workers(jobs: int, scheduler: str | None) -> Iterator[Runner]:
    """Where the subjects run: a runner yielding ``(subject, dataset)`` as each finishes.

    The runner reports each subject's episodes to its ``progress`` callable: live when the
    subjects run in this process, when each subject finishes elsewhere.
    """
    ensure_fresh()             # here, not in each worker: they start together
    if scheduler is not None:
        with _dask_client(scheduler, jobs) as client:
            yield partial(_on_dask, client)
    elif jobs == 1:
        yield _in_process
    else:
        with local_workers(jobs) as workers:       # Ctrl-C: stops the running subjects now
            yield partial(_on_pool, workers.pool, workers=workers)


@dataclass
class LocalWorkers:
    """A pool of local worker processes that several cohort runs share (:func:`local_workers`).

    Attributes
    ----------
    jobs : int
        Worker processes.
    cpu_s : float
        CPU seconds its workers have reported so far (each with a finished subject; a worker's
        first report includes its start), so a caller can time each run's work.
    """

    jobs: int
    pool: ProcessPoolExecutor
    cpu_s: float = 0.0
    announced: object = None
    running: dict = field(default_factory=dict)

    def read_announcements(self) -> None:
        """Note which subject each worker process started last (``running``: pid → subject)."""
        conn = self.announced
        try:
            while conn is not None and conn.poll(0):
                pid, subject = conn.recv_bytes().split()
                self.running[int(pid)] = int(subject)
        except (OSError, EOFError, ValueError):
            pass


@contextmanager
def local_workers(jobs: int) -> Iterator[LocalWorkers]:
    """Local worker processes for several :func:`run_cohort` calls (``workers=``).

    Each worker process imports hcvstr and loads the compiled model once, instead of once per
    run (about 2 s of CPU per worker and run). Ctrl-C inside the block stops the workers at
    once, as a run's own pool does.

    Examples
    --------
    >>> with local_workers(2) as workers:                                # doctest: +SKIP
    ...     for name in ("tmaze_reversal", "tmaze_sweep_vs_nosweep"):
    ...         run_cohort(load_protocol(name), Path(f"{name}.nc"), workers=workers)
    """
    ensure_fresh()
    pool, announced = _spawn_pool(jobs)
    try:
        yield LocalWorkers(jobs, pool, announced=announced)
    except BaseException:
        exit_at_next_interrupt()
        _terminate(pool)
        raise
    finally:
        pool.shutdown(wait=False, cancel_futures=True)
        announced.close()


@contextmanager
def _shared(workers: LocalWorkers) -> Iterator[Runner]:
    yield partial(_on_pool, workers.pool, workers=workers)


def _spawn_pool(jobs: int):
    """The worker processes, and the reading end of the pipe they announce their subjects on."""
    context = multiprocessing.get_context("spawn")
    reader, writer = context.Pipe(duplex=False)
    pool = ProcessPoolExecutor(max_workers=jobs, mp_context=context, initializer=_start_worker,
                               initargs=(writer,))
    return pool, reader


@contextmanager
def _ctrl_c_after() -> Iterator[None]:
    """Hold a Ctrl-C until the block (a part's write) is done, then raise it.

    A part is then whole or absent, never a half-written temporary file that the next run must
    clean up (a part takes a few milliseconds to write). When parts were netCDF, a
    KeyboardInterrupt inside the library's write could also leave the lock xarray holds around
    it taken, and ``reproduce``'s next write waited for it for ever.
    """
    main = threading.current_thread() is threading.main_thread()
    if not main or signal.getsignal(signal.SIGINT) is not signal.default_int_handler:
        yield
        return
    held: list[int] = []
    signal.signal(signal.SIGINT, lambda signum, frame: held.append(signum))
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, signal.default_int_handler)
    if held:
        raise KeyboardInterrupt


def _start_worker(announce) -> None:
    """In a worker: leave Ctrl-C to the parent; keep the pipe to announce subjects on.

    The parent handles Ctrl-C (no traceback from each worker); see :func:`_announce`.
    """
    global _ANNOUNCE
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    _ANNOUNCE = announce


def exit_at_next_interrupt() -> None:
    """While an interrupted run cleans up, a second Ctrl-C exits at once (status 130).

    Called on the first Ctrl-C; a no-op outside the main thread.
    """
    if threading.current_thread() is not threading.main_thread():
        return

    def now(signum, frame):
        os.write(2, b"interrupted again; exiting now\n")
        os._exit(130)

    signal.signal(signal.SIGINT, now)


def _terminate(pool: ProcessPoolExecutor) -> None:
    """Stop the pool's worker processes without waiting for their subjects to finish."""
    procs = list((getattr(pool, "_processes", None) or {}).values())
    for proc in procs:
        proc.terminate()
    for proc in procs:
        proc.join(timeout=1.0)
        if proc.is_alive():
            proc.kill()


def _in_process(protocol: Protocol, todo: list[int],
                progress: Callable[[int], object]) -> Iterator[tuple[int, xr.Dataset]]:
    for s in todo:
        yield s, subject_job(protocol, s, progress)


def _on_pool(pool: ProcessPoolExecutor, protocol: Protocol, todo: list[int],
             progress: Callable[[int], object], workers: LocalWorkers | None = None
             ) -> Iterator[tuple[int, xr.Dataset]]:
    # the workers start at the first submit: with SIGINT ignored, they never see a Ctrl-C
    # (ignored signals stay ignored in a spawned interpreter, even during its start-up)
    main = threading.current_thread() is threading.main_thread()
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN) if main else None
    try:
        futures = {pool.submit(_timed_job, protocol, s): s for s in todo}
    finally:
        if main:
            signal.signal(signal.SIGINT, previous)
    for f in as_completed(futures):     # (a failure ends the caller's pool too)
        try:
            ds, cpu = f.result()
        except BrokenProcessPool:
            raise WorkerDied(_death(pool, workers, protocol)) from None
        if workers is not None:
            workers.cpu_s += cpu
            workers.read_announcements()
        progress(protocol.n_episodes)
        yield futures[f], ds


def _death(pool: ProcessPoolExecutor, workers: LocalWorkers | None, protocol: Protocol) -> str:
    """One line: which subject's worker process died, and how (its signal or exit status).

    The pool ends its other workers when one dies (with SIGTERM): the dead one is the process
    that had already ended when the failure arrived, or else the one not ended by SIGTERM.
    """
    procs = dict(getattr(pool, "_processes", None) or {})
    ended = {pid: p.exitcode for pid, p in procs.items() if p.exitcode is not None}
    # one ended by the pool's SIGTERM may be seen before the one that died (a loaded machine):
    # then wait for the others too, and the dead one is the one not ended by SIGTERM
    if len(ended) != 1 or -signal.SIGTERM in ended.values():
        for p in procs.values():
            p.join(timeout=2.0)
        codes = {pid: p.exitcode for pid, p in procs.items() if p.exitcode is not None}
        ended = ({pid: c for pid, c in codes.items() if c != -signal.SIGTERM}
                 or codes)
    running = {}
    if workers is not None:
        workers.read_announcements()
        running = workers.running
    if not ended:
        return "a worker process died (its exit status is unknown)"
    said = []
    for pid, code in sorted(ended.items()):
        if code < 0:
            try:
                sig = signal.Signals(-code)
                how = f"died of signal {sig.name} ({signal.strsignal(sig) or sig.name})"
            except ValueError:
                how = f"died of signal {-code}"
            if code == -signal.SIGKILL:
                how += "; the system may have run out of memory"
        else:
            how = f"exited with status {code}"
        subject = running.get(pid)
        if subject is None:
            said.append(f"a worker process (pid {pid}) {how} before it started a subject")
        else:
            group, index = protocol.subject(subject)
            said.append(f"subject {subject} ({protocol.groups[group].name} rat {index}): its "
                        f"worker process (pid {pid}) {how}")
    return "; ".join(said)


def _on_dask(client, protocol: Protocol, todo: list[int],
             progress: Callable[[int], object]) -> Iterator[tuple[int, xr.Dataset]]:
    from dask.distributed import as_completed as dask_completed

    futures = {client.submit(subject_job, protocol, s, pure=False): s for s in todo}
    try:
        for f in dask_completed(futures, loop=client.loop):   # not the default client's
            progress(protocol.n_episodes)
            yield futures[f], f.result()
    finally:
        client.cancel(list(futures))


@contextmanager
def _dask_client(scheduler: str, jobs: int):
    """A client of an existing scheduler, or of a LocalCluster started (and stopped) here."""
    try:
        from dask.distributed import Client, LocalCluster
    except ImportError:
        raise ConfigError("--scheduler: needs dask.distributed, which is not installed "
                          "(pip install 'hcvstr[dask]')") from None
    if scheduler == "local":
        # the workers start with Ctrl-C ignored (it is this process's to handle: it closes the
        # cluster), as the local pool's do; ignored signals stay ignored in a spawned process.
        # CRITICAL: as the cluster goes, its workers would log each failed heartbeat; a task's
        # error still reaches the client as its exception
        main = threading.current_thread() is threading.main_thread()
        previous = signal.signal(signal.SIGINT, signal.SIG_IGN) if main else None
        try:
            cluster = LocalCluster(n_workers=jobs, threads_per_worker=1, dashboard_address=None,
                                   silence_logs=logging.CRITICAL)
        finally:
            if main:
                signal.signal(signal.SIGINT, previous)
        with cluster, Client(cluster, set_as_default=False) as client:
            try:
                yield client
            except BaseException:      # closing the cluster takes seconds: a second Ctrl-C
                exit_at_next_interrupt()   # leaves at once (its workers follow their parent)
                raise
        return
    # set_as_default=False: the subjects go to this client by name, and a default client is
    # process-wide state — a Client that fails to connect would otherwise leave dask (and so
    # xarray's next netCDF write in this process) pointed at a scheduler that is not there
    try:
        client = Client(scheduler, timeout="10s", set_as_default=False)
    except (OSError, TimeoutError, ValueError) as err:
        reason = str(err).splitlines()[0] if str(err) else type(err).__name__
        raise ConfigError(f"--scheduler {scheduler}: cannot reach a Dask scheduler there "
                          f"({reason}); expected an address such as tcp://10.0.0.5:8786, or "
                          "--scheduler local") from None
    with client:
        yield client
