"""Compare a reproduction run with the committed tables (``hcvstr reproduce PAPER --check``).

Each paper's committed tables (``scorecard.csv``, and for huang2024 ``extra_checks.csv`` and
``path_lengths.csv``) are compared row by row with the run's:

- every verdict (the ``reproduced`` column) must be identical, and every text, but for the
  numbers written in it (a note's "variance at 0 (1e-10 of the total)");
- every number, in a column or in a text, must be equal to within a relative :data:`REL_TOL`
  or an absolute :data:`ABS_TOL`; NaN equals NaN;
- no row may be missing or added.

Why a tolerance, and why this one (``docs/reproduction.md``, "What is guaranteed across
machines"): the simulated data are the same bits on every machine, but the statistics are fitted
by statsmodels and scipy on the machine's BLAS and LAPACK, whose builds and thread counts round
differently in the last digits (seen here: the GEE columns of the Bett scorecard moved in the
14th-16th significant digit with the BLAS's threading), and an iterative fit (the mixed model)
can end its iterations a little elsewhere (from the same data, the Bett mixed model's
random-intercept share at its boundary is 1e-10 of the total in the committed run and 8e-10
here, an AMD EPYC). A relative 1e-6 leaves six significant digits, three more than any table
prints, and an absolute 1e-9 treats as equal what is zero to an optimizer's tolerance (p-values
below 1e-9 are not told apart; every verdict rule reads p < 0.05). Any change of the simulated
data moves the numbers far more: the portable ``exp``/``log`` moved every changed number of the
T-maze tables by at least 3 % relative.

Run it on an existing run with ``python -m hcvstr.studies.check RUN_DIR [PAPER ...]``.
"""

from __future__ import annotations

# basic
import argparse
import math
import re
import sys
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

# framework
import pandas as pd

__all__ = ["REL_TOL", "ABS_TOL", "TABLES", "Difference", "load_committed", "compare_paper",
           "format_differences", "main"]

#: Relative tolerance for every number of a compared table.
REL_TOL = 1e-6
#: Absolute tolerance (numbers that are 0 to an optimizer's tolerance, tiny p-values).
ABS_TOL = 1e-9
#: The compared tables and the columns that identify a row in each.
TABLES: dict[str, tuple[str, ...]] = {"scorecard.csv": ("protocol", "id"),
                                      "extra_checks.csv": ("id",),
                                      "path_lengths.csv": ("protocol", "group")}
#: Columns whose text must match exactly: the verdicts.
VERDICT_COLUMNS = ("reproduced",)


@dataclass(frozen=True)
class Difference:
    """One difference between the committed table and the run's."""

    paper: str
    table: str
    row: str
    column: str
    committed: str
    run: str
    verdict: bool = False

    @property
    def relative(self) -> float:
        """|run − committed| / |committed| for numbers (NaN for text)."""
        try:
            a, b = float(self.committed), float(self.run)
        except ValueError:
            return math.nan
        return abs(b - a) / abs(a) if a else math.inf


def _read(path: Path) -> pd.DataFrame:
    return pd.read_csv(path, dtype=str, keep_default_na=False)


def load_committed(reference: Path, papers: Iterable[str]) -> dict[str, dict[str, pd.DataFrame]]:
    """The committed tables of each paper (read before a run that may overwrite them)."""
    out: dict[str, dict[str, pd.DataFrame]] = {}
    for paper in papers:
        tables = {}
        for name in TABLES:
            path = reference / paper / name
            if path.is_file():
                tables[name] = _read(path)
        out[paper] = tables
    return out


def _number(text: str) -> float | None:
    try:
        return float(text)
    except ValueError:
        return None


#: A number written in a text (a note).
_NUMBER = re.compile(r"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?")


def _same_number(x: float, y: float) -> bool:
    if math.isnan(x) or math.isnan(y):
        return math.isnan(x) and math.isnan(y)
    return math.isclose(x, y, rel_tol=REL_TOL, abs_tol=ABS_TOL)


def _same(a: str, b: str) -> bool:
    if a == b:
        return True
    x, y = _number(a), _number(b)
    if x is not None and y is not None:
        return _same_number(x, y)
    if _NUMBER.sub("#", a) != _NUMBER.sub("#", b):              # the words differ
        return False
    return all(_same_number(float(u), float(v))
               for u, v in zip(_NUMBER.findall(a), _NUMBER.findall(b), strict=True))


def _label(row, keys: list[str]) -> str:
    return " / ".join(str(row[k]) for k in keys)


def compare_paper(paper: str, committed: dict[str, pd.DataFrame], run_dir: Path
                  ) -> list[Difference]:
    """Every difference between a paper's committed tables and those in ``run_dir/<paper>/``."""
    diffs: list[Difference] = []
    for name, want in committed.items():
        path = run_dir / paper / name
        if not path.is_file():
            diffs.append(Difference(paper, name, "(table)", "", "present", "missing", True))
            continue
        got = _read(path)
        keys = [k for k in TABLES[name] if k in want.columns and k in got.columns]
        want_rows = {_label(r, keys): r for _, r in want.iterrows()}
        got_rows = {_label(r, keys): r for _, r in got.iterrows()}
        for key in want_rows.keys() - got_rows.keys():
            diffs.append(Difference(paper, name, key, "(row)", "present", "missing", True))
        for key in got_rows.keys() - want_rows.keys():
            diffs.append(Difference(paper, name, key, "(row)", "missing", "present", True))
        for col in [c for c in want.columns if c not in got.columns]:
            diffs.append(Difference(paper, name, "(all)", col, "present", "missing", True))
        for key in [k for k in want_rows if k in got_rows]:
            w, g = want_rows[key], got_rows[key]
            for col in want.columns:
                if col in got.columns and not _same(w[col], g[col]):
                    diffs.append(Difference(paper, name, key, col, w[col], g[col],
                                            col in VERDICT_COLUMNS))
    return diffs


def format_differences(diffs: list[Difference], limit: int = 60) -> str:
    """A plain-text table of the differences (verdicts first), at most ``limit`` rows."""
    if not diffs:
        return "no differences"
    rows = sorted(diffs, key=lambda d: (not d.verdict, d.paper, d.table, d.row, d.column))
    head = ("paper", "table", "row", "column", "committed", "this run", "rel. diff")
    body = [(d.paper, d.table, d.row, d.column, d.committed[:24], d.run[:24],
             "verdict" if d.verdict else ("" if math.isnan(d.relative) else f"{d.relative:.2g}"))
            for d in rows[:limit]]
    widths = [max(len(str(r[i])) for r in [head, *body]) for i in range(len(head))]
    lines = ["  ".join(str(c).ljust(w) for c, w in zip(r, widths, strict=True)).rstrip()
             for r in [head, *body]]
    if len(rows) > limit:
        lines.append(f"... and {len(rows) - limit} more")
    return "\n".join(lines)


def summary_line(diffs: list[Difference]) -> str:
    """One line: how many verdicts and numbers differ."""
    n_verdict = sum(d.verdict for d in diffs)
    return (f"{n_verdict} verdict or row difference(s), {len(diffs) - n_verdict} number or text "
            f"difference(s) beyond a relative {REL_TOL:g}")


def main(argv: list[str] | None = None) -> int:
    """``python -m hcvstr.studies.check RUN_DIR [PAPER ...]``.

    Exit status 0 if the tables agree, 1 if not, 2 on bad input.
    """
    from .runner import PAPERS, committed_dir

    ap = argparse.ArgumentParser(prog="python -m hcvstr.studies.check",
                                 description="Compare a reproduction run's tables with the "
                                             "committed ones.")
    ap.add_argument("run_dir", type=Path, metavar="RUN_DIR")
    ap.add_argument("papers", nargs="*", metavar="PAPER", help="default: every paper in RUN_DIR")
    ap.add_argument("--reference", type=Path, help="default: the checkout's reproduction/")
    args = ap.parse_args(argv)
    ref = args.reference or committed_dir()
    if ref is None or not ref.is_dir():
        print(f"{ref or 'reproduction/'}: no committed tables to compare with (run from a "
              "checkout, or give --reference DIR)", file=sys.stderr)
        return 2
    papers = args.papers or [p for p in PAPERS if (args.run_dir / p).is_dir()]
    unknown = [p for p in papers if p not in PAPERS]
    if unknown or not papers:
        print(f"{args.run_dir}: {'unknown paper ' + unknown[0] if unknown else 'no paper'}; "
              f"expected one of {', '.join(PAPERS)}", file=sys.stderr)
        return 2
    committed = load_committed(ref, papers)
    diffs = [d for p in papers for d in compare_paper(p, committed[p], args.run_dir)]
    print(format_differences(diffs))
    print(f"check against {ref}: {summary_line(diffs)}")
    return 1 if diffs else 0


if __name__ == "__main__":
    sys.exit(main())
