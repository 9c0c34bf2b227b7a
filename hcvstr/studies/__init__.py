"""Studies: reproduce a paper's experiments from its shipped protocols and score them.

This layer sits above :mod:`hcvstr.analysis` (which only reads datasets): it runs cohorts,
calls the analysis, and writes reproductions and documentation tables.

- :mod:`hcvstr.studies.runner` — :func:`~hcvstr.studies.runner.reproduce`, the generic run →
  report → scorecard → summary loop behind ``hcvstr reproduce``;
- :mod:`hcvstr.studies.huang2024`, :mod:`hcvstr.studies.bett2012` — one module per paper: its
  protocols, key figures, extra figures and extra tables (a :class:`Paper`);
- :mod:`hcvstr.studies.scoring` — each side of a finding as mean ± SD over rats;
- :mod:`hcvstr.studies.reproduction_tables` — ``summary.md`` and the tables of
  ``docs/reproduction.md``, from a reproduction's files;
- :mod:`hcvstr.studies.seeds` — the shipped protocols rerun at other ``[cohort] seed`` values, a
  verdict per seed (``python -m hcvstr.studies.seeds``; committed tables ``reproduction/seeds/``);
- :mod:`hcvstr.studies.tuning` — the tuning search on its own tasks
  (``hcvstr/studies/tuning_tasks/*.toml``), ``python -m hcvstr.studies.tuning``.

Nothing heavy is imported here: ``hcvstr reproduce`` imports the runner when it runs.
"""

from __future__ import annotations

# basic
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol

__all__ = ["Paper", "PaperTables"]


class PaperTables(Protocol):
    """A paper's tables across its protocols (e.g. Tables 3 and 4 of Huang et al.)."""

    def add(self, stem: str, ds: Any, trials: Any) -> None:
        """Take what the tables need from one protocol's dataset and trial table."""

    def merge(self, other: PaperTables) -> None:
        """Take what another instance collected (one protocol's, made in another process)."""

    def write(self, paper_dir: Path) -> None:
        """Write the tables into the paper's output directory."""


#: An extra figure: ``(label, draw)``; ``draw(trials, report_dir, findings)`` returns the
#: figure's path relative to the report directory or raises ``MissingData``.
ExtraFigure = tuple[str, Callable[[Any, Path, Mapping[str, Any]], str]]


@dataclass(frozen=True)
class Paper:
    """A paper to reproduce.

    Attributes
    ----------
    name, citation : str
        Its short name (``hcvstr reproduce NAME``) and citation.
    protocols : tuple of str
        Its shipped protocols, in run order.
    key_figures : mapping of str to tuple of (str, str)
        Per protocol, the report figures the summary shows: (figure name, what of the paper
        it corresponds to).
    extra_figures : mapping of str to tuple of ExtraFigure
        Per protocol, figures drawn beyond the report's.
    tables : callable, optional
        Makes the paper's :class:`PaperTables` (one per reproduction).
    """

    name: str
    citation: str
    protocols: tuple[str, ...]
    key_figures: Mapping[str, tuple[tuple[str, str], ...]] = field(default_factory=dict)
    extra_figures: Mapping[str, tuple[ExtraFigure, ...]] = field(default_factory=dict)
    tables: Callable[[], PaperTables] | None = None
