"""The shipped protocols' findings at other cohort seeds: a verdict per seed.

``hcvstr reproduce`` scores each shipped protocol at its own ``[cohort] seed`` (the evaluation
seed). A claim that holds only there is one draw of rats; this study reruns chosen protocols
with the root seed replaced (:meth:`hcvstr.protocol.Protocol.shortened`, everything else as
shipped), with the cohort runner (:func:`hcvstr.cohort.run_cohort`), and scores each run by the
reproduction's own rules: the findings of ``analysis/findings.toml``
(:func:`hcvstr.analysis.findings.scorecard`), Huang et al.'s claims that no single finding
covers where they need only this protocol's run (:func:`hcvstr.studies.huang2024.extra_checks`),
and, for ``tmaze_reversal``, the reversal criterion (:func:`reversal_criterion`).

Run it as::

    python -m hcvstr.studies.seeds --protocols tmaze_sweep_vs_nosweep,tmaze_reversal \\
        --seeds 7,11,12,13,14 -o reproduction-seeds

and it writes::

    <out>/seeds.csv        one row per (finding, protocol, seed): estimate, interval, p, verdict
    <out>/seeds.md         per protocol a table "verdict per seed" (rows = findings, columns =
                           seeds, and how many seeds each row held at)
    <out>/run.json         settings, provenance, wall and CPU time per run
    <datasets>/<protocol>-seed<N>.nc   the datasets (default ``<out>/datasets``; large, do not
                           commit them)

The committed tables are ``reproduction/seeds/`` (``docs/reproduction.md`` quotes them); the
datasets of that run were written outside the checkout (``--datasets DIR``).

Examples
--------
>>> run_seeds(["tmaze_sweep_vs_nosweep"], [7, 11], "seeds-run", jobs=1)  # doctest: +SKIP
PosixPath('seeds-run/seeds.md')
"""

from __future__ import annotations

# basic
import argparse
import datetime as _dt
import json
import sys
import time
from collections.abc import Callable, Iterable, Sequence
from pathlib import Path

# framework
import numpy as np
import pandas as pd

# hcvstr
from hcvstr import ConfigError, __version__
from hcvstr.protocol import Protocol, load_protocol, resolve_protocol

__all__ = ["DEFAULT_PROTOCOLS", "DEFAULT_SEEDS", "REVERSAL_LAST_TRIALS", "REVERSAL_SHARE",
           "VERDICTS", "plan", "score_dataset", "reversal_criterion", "run_seeds",
           "render_markdown", "main"]

#: The protocols whose rows must hold across seeds (T-maze, static maze, reversal, Bett serial
#: reversal), in the order the study runs them (the longest last).
DEFAULT_PROTOCOLS = ("tmaze_sweep_vs_nosweep", "tmaze_reversal", "bett2012_spatial_reversal",
                     "huang2024_static")

#: Seeds none of the shipped protocols uses (they use 1930, 2012 and 2024).
DEFAULT_SEEDS = (7, 11, 12, 13, 14)

#: Reversal criterion: a rat has relearned when it reaches the moved goal in each of its last
#: this many trials ...
REVERSAL_LAST_TRIALS = 10
#: ... and the criterion holds when at least this share of the ``vte-dyna-q`` rats has
#: (9 of 10 rats).
REVERSAL_SHARE = 0.9

#: Bett et al.'s serial reversal: the sham rats' accuracy (mean over rats of each rat's share of
#: correct trials) must reach this (the level the reproduction's defaults were chosen to keep).
SHAM_ACCURACY = 0.6

#: A scorecard's ``reproduced`` value -> the verdict of the per-seed table.
VERDICTS = {"yes": "reproduced", "no": "not reproduced", "not tested": "not estimable"}

#: Columns of ``seeds.csv``.
COLUMNS = ("id", "protocol", "seed", "shipped", "source", "estimate", "ci_low", "ci_high",
           "ci_level", "p", "p_adjusted", "verdict", "claim", "note")

#: The reversal criterion's row id (``seeds.csv``).
CRITERION_ID = "tmaze-reversal-relearned"
#: The sham-accuracy criterion's row id (``seeds.csv``).
ACCURACY_ID = "bett2012-sr-sham-accuracy"

_REVERSAL = "tmaze_reversal"
_SERIAL = "bett2012_spatial_reversal"
_MODEL = "vte-dyna-q"


# ----------------------------------------------------------------------------------------------
# Scoring one run
# ----------------------------------------------------------------------------------------------

def reversal_criterion(trials: pd.DataFrame, *, group: str = _MODEL,
                       last: int = REVERSAL_LAST_TRIALS,
                       share: float = REVERSAL_SHARE) -> dict:
    """Whether enough rats reach the (moved) goal in each of their last trials.

    Parameters
    ----------
    trials : pandas.DataFrame
        A run's :func:`~hcvstr.analysis.measures.trial_table` (``algorithm``, ``subject``,
        ``episode``, ``reached_goal``).
    group : str, default="vte-dyna-q"
        The rats' algorithm.
    last : int, default=REVERSAL_LAST_TRIALS
        Trials at the end of each rat's run that must all reach the goal.
    share : float, default=REVERSAL_SHARE
        Share of the rats that must.

    Returns
    -------
    dict
        A ``seeds.csv`` row without ``protocol`` and ``seed``: ``estimate`` is the number of
        rats that relearned, ``ci_low``/``ci_high`` the threshold and the number of rats; the
        verdict is ``reproduced`` when ``estimate ≥ share × rats``, ``not estimable`` without
        such rats.
    """
    d = trials[trials["algorithm"] == group].sort_values("episode")
    row = dict(id=CRITERION_ID, source="criterion",
               claim=f"at least {share:.0%} of the {group} rats reach the moved goal in each of "
                     f"their last {last} trials", p=np.nan, p_adjusted=np.nan, ci_level=np.nan)
    if d.empty:
        return row | dict(estimate=np.nan, ci_low=np.nan, ci_high=np.nan,
                          verdict=VERDICTS["not tested"], note=f"no {group} rats")
    ok = d.groupby("subject")["reached_goal"].apply(
        lambda s: bool(len(s) >= last and s.tail(last).astype(bool).all()))
    n, k = len(ok), int(ok.sum())
    need = int(np.ceil(share * n - 1e-9))
    return row | dict(estimate=float(k), ci_low=float(need), ci_high=float(n),
                      verdict=VERDICTS["yes" if k >= need else "no"],
                      note=f"{k} of {n} rats (needs {need})")


def sham_accuracy(trials: pd.DataFrame, *, group: str = "sham",
                  threshold: float = SHAM_ACCURACY) -> dict:
    """Whether the sham rats' accuracy reaches ``threshold``.

    Parameters
    ----------
    trials : pandas.DataFrame
        A run's trial table (``group``, ``subject``, ``correct``).
    group : str, default="sham"
        The rats' group.
    threshold : float, default=SHAM_ACCURACY
        The accuracy to reach: the mean over rats of each rat's mean of ``correct``.

    Returns
    -------
    dict
        A ``seeds.csv`` row without ``protocol`` and ``seed``: ``estimate`` the accuracy,
        ``ci_low``/``ci_high`` the lowest and highest rat's.
    """
    row = dict(id=ACCURACY_ID, source="criterion", p=np.nan, p_adjusted=np.nan,
               ci_level=np.nan, claim=f"the {group} rats' accuracy is at least {threshold:g}")
    d = trials[trials["group"] == group]
    per_rat = d.groupby("subject")["correct"].mean().astype(float).dropna()
    if per_rat.empty:
        return row | dict(estimate=np.nan, ci_low=np.nan, ci_high=np.nan,
                          verdict=VERDICTS["not tested"], note=f"no {group} rats' choices")
    acc = float(per_rat.mean())
    return row | dict(estimate=acc, ci_low=float(per_rat.min()), ci_high=float(per_rat.max()),
                      verdict=VERDICTS["yes" if acc >= threshold else "no"],
                      note=f"{acc:.3f} (range over rats {per_rat.min():.3f}–{per_rat.max():.3f})")


def score_dataset(stem: str, nc: str | Path) -> pd.DataFrame:
    """Score one run by the reproduction's rules: its findings, its extra checks, its criterion.

    Parameters
    ----------
    stem : str
        The shipped protocol's name (``tmaze_reversal`` adds :func:`reversal_criterion`,
        ``bett2012_spatial_reversal`` :func:`sham_accuracy`).
    nc : str or Path
        The run's dataset.

    Returns
    -------
    pandas.DataFrame
        :data:`COLUMNS` without ``protocol`` and ``seed``; ``source`` is ``finding``
        (``analysis/findings.toml``), ``extra check``
        (:func:`hcvstr.studies.huang2024.extra_checks`, those that need only this protocol) or
        ``criterion``.
    """
    from hcvstr.analysis.data import open_result
    from hcvstr.analysis.findings import counted, scorecard
    from hcvstr.analysis.measures import trial_table

    from .huang2024 import Tables, extra_checks

    ds = open_result(nc)
    try:
        t = trial_table(ds)
        card = scorecard(ds, trials=t).assign(source="finding")
        tables = Tables()
        tables.add(stem, ds, t)
    finally:
        ds.close()
    # the claims only: a control (an ablation, the model as printed) says what carries a claim,
    # and is not a row that must hold across seeds
    parts = [counted(card)]
    if tables.trials:
        extra = extra_checks(tables.trials, tables.criterion)
        parts.append(counted(extra).assign(source="extra check"))
    out = pd.concat(parts, ignore_index=True)
    out["verdict"] = out["reproduced"].map(VERDICTS).fillna(out["reproduced"])
    if stem == _REVERSAL:
        out = pd.concat([out, pd.DataFrame([reversal_criterion(t)])], ignore_index=True)
    if stem == _SERIAL:
        out = pd.concat([out, pd.DataFrame([sham_accuracy(t)])], ignore_index=True)
    cols = [c for c in COLUMNS if c not in ("protocol", "seed")]
    return out.reindex(columns=cols)


# ----------------------------------------------------------------------------------------------
# The study
# ----------------------------------------------------------------------------------------------

def plan(protocols: Iterable[str], seeds: Iterable[int], datasets: Path, *,
         subjects: int | None = None, episodes_scale: float | None = None,
         shipped: bool = False) -> list[tuple[str, int, Protocol, Path]]:
    """Every (protocol, seed) run: the shipped protocol with its ``[cohort] seed`` replaced.

    With ``shipped``, each protocol's own seed comes first (when ``seeds`` lacks it).

    Raises
    ------
    ConfigError
        For an unknown protocol, a seed that is not an integer ≥ 0, or no protocol or seed.
    """
    protocols, seeds = list(protocols), list(seeds)
    if not protocols or not seeds:
        raise ConfigError("--protocols/--seeds: expected at least one protocol and one seed "
                          "(e.g. --protocols tmaze_reversal --seeds 7,11)")
    for s in seeds:
        if isinstance(s, bool) or not isinstance(s, (int, np.integer)) or s < 0:
            raise ConfigError(f"--seeds: expected integers >= 0 (e.g. 7,11,12), got {s!r}")
    items = []
    for stem in protocols:
        resolve_protocol(stem)          # one line naming the shipped protocols when unknown
        base = load_protocol(stem)
        for s in ([base.seed] if shipped and base.seed not in seeds else []) + seeds:
            p = base.shortened(subjects=subjects, episodes_scale=episodes_scale, seed=int(s))
            items.append((stem, int(s), p, datasets / f"{stem}-seed{int(s)}.nc"))
    return items


def _reusable(nc: Path, p: Protocol) -> bool:
    """Whether ``nc`` is a dataset of exactly this (shortened, reseeded) protocol."""
    from hcvstr.analysis.data import open_result

    if not nc.is_file():
        return False
    ds = open_result(nc)
    try:
        a = ds.attrs
        return (str(a.get("protocol_name")) == p.name and int(a.get("root_seed", -1)) == p.seed
                and int(a.get("subjects_per_group", -1)) == p.subjects
                and float(a.get("episodes_scale", -1.0)) == float(p.episodes_scale))
    finally:
        ds.close()


def run_seeds(protocols: Iterable[str] = DEFAULT_PROTOCOLS,
              seeds: Iterable[int] = DEFAULT_SEEDS, out_dir: str | Path = "reproduction-seeds",
              *, datasets: str | Path | None = None, jobs: int = 1,
              subjects: int | None = None, episodes_scale: float | None = None,
              force: bool = False, reuse: bool = False, shipped: bool = False,
              bars: bool = False, progress: Callable[[str], object] = print) -> Path:
    """Run and score each protocol at each seed; write ``seeds.csv``, ``seeds.md``, ``run.json``.

    Parameters
    ----------
    protocols : iterable of str, default=DEFAULT_PROTOCOLS
        Shipped protocol names, run one after the other.
    seeds : iterable of int, default=DEFAULT_SEEDS
        Root seeds replacing each protocol's ``[cohort] seed``.
    out_dir : str or Path
        Where the tables go.
    datasets : str or Path, optional
        Where the datasets go (default ``<out_dir>/datasets``).
    jobs : int, default=1
        Local processes of the cohort runner.
    subjects, episodes_scale : optional
        A shortened study (:meth:`~hcvstr.protocol.Protocol.shortened`) that checks the pipeline.
    force : bool, default=False
        Overwrite existing datasets.
    reuse : bool, default=False
        Score an existing dataset instead of rerunning it when it is of the same protocol, seed,
        subjects and episode scale (e.g. made before by ``hcvstr run PROTOCOL --seed N``);
        any other existing dataset is still an error without ``force``.
    shipped : bool, default=False
        Also run each protocol at its own ``[cohort] seed`` (the reproduction's); the table
        shows it beside the others but does not count it in "held at".
    bars : bool, default=False
        The cohort runner's progress bars.
    progress : callable, default=print
        Called with one line per run.

    Returns
    -------
    Path
        ``seeds.md``.

    Raises
    ------
    ConfigError
        For an unknown protocol, a bad seed, or an existing dataset (without ``force`` or a
        reusable one with ``reuse``); checked before anything runs.
    """
    from hcvstr.cohort import check_output, run_cohort
    from hcvstr.provenance import environment

    out = Path(out_dir)
    dsets = Path(datasets) if datasets is not None else out / "datasets"
    seeds = list(seeds)
    items = plan(protocols, seeds, dsets, subjects=subjects, episodes_scale=episodes_scale,
                 shipped=shipped)
    own = {stem: load_protocol(stem).seed for stem in dict.fromkeys(i[0] for i in items)}
    reused = set()
    for stem, s, p, nc in items:
        if reuse and not force and _reusable(nc, p):
            reused.add((stem, s))
        else:
            check_output(nc, force=force)
    out.mkdir(parents=True, exist_ok=True)
    dsets.mkdir(parents=True, exist_ok=True)
    env = environment()
    rows, runs = [], []
    for n, (stem, s, p, nc) in enumerate(items, 1):
        tag = f"[{n}/{len(items)}] {stem} seed {s}"
        t0, c0 = time.perf_counter(), time.process_time()
        if (stem, s) in reused:
            progress(f"{tag}: reusing {nc}")
        else:
            progress(f"{tag}: run {len(p.groups)} groups × {p.subjects} rats × {p.n_episodes} "
                     f"episodes (jobs {jobs})")
            run_cohort(p, nc, jobs=jobs, force=force, progress=bars)
        t_run = time.perf_counter() - t0
        card = score_dataset(stem, nc).assign(protocol=stem, seed=s, shipped=s == own[stem])
        rows.append(card)
        t_all = time.perf_counter() - t0
        k = int((card["verdict"] == VERDICTS["yes"]).sum())
        progress(f"{tag}: {k} of {len(card)} rows reproduced ({t_run:.1f} s run, "
                 f"{t_all - t_run:.1f} s scoring)")
        runs.append(dict(protocol=stem, seed=s, shipped_seed=s == own[stem],
                         subjects=p.subjects, episodes=p.n_episodes,
                         episodes_scale=p.episodes_scale, dataset=nc.name,
                         reused=(stem, s) in reused, run_s=round(t_run, 2),
                         total_s=round(t_all, 2),
                         main_process_cpu_s=round(time.process_time() - c0, 2)))
    table = pd.concat(rows, ignore_index=True).reindex(columns=list(COLUMNS))
    table.to_csv(out / "seeds.csv", index=False)
    shortened = subjects is not None or (episodes_scale not in (None, 1.0))
    meta = dict(study="verdict per seed", protocols=list(dict.fromkeys(i[0] for i in items)),
                seeds=seeds, shortened=shortened, subjects=subjects,
                episodes_scale=episodes_scale, jobs=jobs, hcvstr_version=__version__,
                git_commit=env["git_commit"], git_dirty=env["git_dirty"],
                created=_dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
                cpu_model=env["cpu_model"], runs=runs)
    (out / "run.json").write_text(json.dumps(meta, indent=2) + "\n", encoding="utf-8")
    md = out / "seeds.md"
    md.write_text(render_markdown(table, shortened=shortened), encoding="utf-8")
    progress(f"wrote {out / 'seeds.csv'} ({len(table)} rows) and {md}")
    return md


# ----------------------------------------------------------------------------------------------
# The table
# ----------------------------------------------------------------------------------------------

_CELL = {"reproduced": "yes", "not reproduced": "**no**", "not estimable": "n/e"}


def _held(verdicts: pd.Series) -> str:
    return f"{int((verdicts == VERDICTS['yes']).sum())} of {len(verdicts)}"


def render_markdown(table: pd.DataFrame, *, shortened: bool = False) -> str:
    """The "verdict per seed" tables of ``seeds.csv``: one per protocol.

    Rows are the protocol's findings (in the scorecard's order), columns the seeds (yes =
    reproduced, **no** = not reproduced, n/e = not estimable), the protocol's own seed first
    when the table has it (column ``shipped`` true), then "held at": at how many of the other
    seeds the row was reproduced; the last line counts each seed's reproduced rows.
    """
    if "shipped" not in table:
        table = table.assign(shipped=False)
    table = table.assign(shipped=table["shipped"].astype(str).str.lower().isin(["true", "1"]))
    lines = ["# Verdict per seed", ""]
    if shortened:
        lines += ["**A shortened run (fewer rats, fewer episodes): it checks the pipeline, not "
                  "the results.**", ""]
    lines += ["Each shipped protocol rerun with its `[cohort] seed` replaced (nothing else "
              "changed) and scored by the reproduction's rules (`analysis/findings.toml`; † the "
              "extra checks of `hcvstr.studies.huang2024`; ‡ a criterion of `hcvstr.studies."
              f"seeds`: at least {REVERSAL_SHARE:.0%} of the rats reach the moved goal in each "
              f"of their last {REVERSAL_LAST_TRIALS} trials, or the sham rats' accuracy is at "
              f"least {SHAM_ACCURACY:g}). yes = reproduced, **no** = not reproduced, n/e = not "
              "estimable. The protocol's own seed (shipped) is shown, not counted in \"held "
              "at\". Regenerate with `python -m hcvstr.studies.seeds --shipped -o DIR`.", ""]
    for stem, d in table.groupby("protocol", sort=False):
        own = sorted({int(s) for s in d.loc[d["shipped"], "seed"]})
        seeds = own + list(dict.fromkeys(int(s) for s in d.loc[~d["shipped"], "seed"]))
        lines += [f"## `{stem}`", ""]
        head = ["row", *(f"seed {s}" + (" (shipped)" if s in own else "") for s in seeds),
                f"held at (seeds {', '.join(str(s) for s in seeds if s not in own)})"]
        lines += ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
        for fid, r in d.groupby("id", sort=False):
            mark = {"extra check": " †", "criterion": " ‡"}.get(str(r["source"].iloc[0]), "")
            by_seed = dict(zip(r["seed"].astype(int), r["verdict"], strict=True))
            cells = [_CELL.get(by_seed.get(s, ""), "–") for s in seeds]
            if str(r["source"].iloc[0]) == "criterion":
                notes = dict(zip(r["seed"].astype(int), r["note"], strict=True))
                cells = [f"{c} ({notes[s].split(' (')[0]})" if s in notes else c
                         for c, s in zip(cells, seeds, strict=True)]
            held = _held(r.loc[~r["shipped"], "verdict"])
            lines.append(f"| `{fid}`{mark} | " + " | ".join(cells) + f" | {held} |")
        per_seed = [_held(d.loc[d["seed"] == s, "verdict"]) for s in seeds]
        lines += ["| **rows reproduced** | " + " | ".join(per_seed) + " | |", ""]
    return "\n".join(lines)


# ----------------------------------------------------------------------------------------------
# Command line
# ----------------------------------------------------------------------------------------------

def _words(values: Sequence[str]) -> list[str]:
    return [w for v in values for w in v.replace(",", " ").split()]


def _seeds(values: Sequence[str]) -> list[int]:
    out = []
    for w in _words(values):
        try:
            s = int(w)
        except ValueError:
            s = -1
        if s < 0:
            raise ConfigError(f"--seeds: expected integers >= 0 (e.g. --seeds 7,11,12), got {w!r}")
        out.append(s)
    return out


class _Parser(argparse.ArgumentParser):
    """argparse with one-line usage errors (status 2)."""

    def error(self, message: str):
        """Print ``prog: message`` on one line and exit with status 2."""
        self.exit(2, f"{self.prog}: {message} (see {self.prog} --help)\n")


def _render_only(out: Path) -> int:
    """Rewrite ``seeds.md`` from ``seeds.csv`` and ``run.json`` (e.g. after a wording change)."""
    csv, meta = out / "seeds.csv", out / "run.json"
    if not csv.is_file():
        raise ConfigError(f"{csv}: no such file; expected the seeds.csv of a finished study "
                          "(e.g. -o reproduction/seeds)")
    shortened = bool(json.loads(meta.read_text(encoding="utf-8")).get("shortened")
                     if meta.is_file() else False)
    table = pd.read_csv(csv, keep_default_na=False, na_values=["", "nan", "NaN"])
    (out / "seeds.md").write_text(render_markdown(table, shortened=shortened), encoding="utf-8")
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m hcvstr.studies.seeds``; exit status 0, or 2 on bad input."""
    ap = _Parser(prog="python -m hcvstr.studies.seeds",
                 description="Rerun shipped protocols at other [cohort] seeds and tabulate "
                             "each finding's verdict per seed.")
    ap.add_argument("--protocols", nargs="+", default=[",".join(DEFAULT_PROTOCOLS)],
                    metavar="NAME", help="shipped protocols, comma- or space-separated "
                                         f"(default: {','.join(DEFAULT_PROTOCOLS)})")
    ap.add_argument("--seeds", nargs="+", default=[",".join(map(str, DEFAULT_SEEDS))],
                    metavar="N", help="root seeds (default: "
                                      f"{','.join(map(str, DEFAULT_SEEDS))})")
    ap.add_argument("-o", "--output", type=Path, default=Path("reproduction-seeds"),
                    metavar="DIR", help="tables (default: reproduction-seeds/)")
    ap.add_argument("--datasets", type=Path, metavar="DIR",
                    help="datasets (default: DIR/datasets); keep them out of the checkout")
    ap.add_argument("--jobs", type=int, default=1, metavar="N", help="local processes")
    ap.add_argument("--quick", action="store_true",
                    help="3 rats per group, episodes × 0.2: checks the pipeline, not the results")
    ap.add_argument("--force", action="store_true", help="overwrite existing datasets")
    ap.add_argument("--reuse", action="store_true",
                    help="score an existing dataset of the same protocol, seed and size")
    ap.add_argument("--shipped", action="store_true",
                    help="also run each protocol at its own seed (shown, not counted)")
    ap.add_argument("--render-only", action="store_true",
                    help="only rewrite DIR/seeds.md from DIR/seeds.csv (no run)")
    ap.add_argument("--quiet", action="store_true", help="no progress lines")
    args = ap.parse_args(argv)
    try:
        if args.jobs < 1:
            raise ConfigError(f"--jobs: expected an integer >= 1, got {args.jobs}")
        if args.render_only:
            return _render_only(args.output)
        protocols, seeds = _words(args.protocols), _seeds(args.seeds)
        plan(protocols, seeds, args.output)     # bad input: one line before the runner loads
        from .runner import QUICK_SCALE, QUICK_SUBJECTS

        run_seeds(protocols, seeds, args.output,
                  datasets=args.datasets, jobs=args.jobs,
                  subjects=QUICK_SUBJECTS if args.quick else None,
                  episodes_scale=QUICK_SCALE if args.quick else None, force=args.force,
                  reuse=args.reuse, shipped=args.shipped, bars=False,
                  progress=(lambda line: None) if args.quiet else print)
    except ConfigError as err:
        print(err, file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
