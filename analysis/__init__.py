"""Analysis of hcvstr runs: VTE measures, statistics, published findings as checks, figures.

Builds on the dataset that ``hcvstr run`` writes (``docs/datasets.md``); documented in
``docs/analysis.md``.

- :mod:`hcvstr.analysis.measures` — internal deliberation, IdPhi / zIdPhi, trial labels, and
  :func:`trial_table`, one tidy row per trial;
- :mod:`hcvstr.analysis.stats` — mixed models, repeated-measures ANOVA, logistic GEE, Holm, Welch /
  paired / TOST tests, learning-curve comparisons; every result a tidy table;
- :mod:`hcvstr.analysis.findings` — the published findings of ``findings.toml`` and the scorecard;
- :mod:`hcvstr.analysis.figures` — print-style figures, each taking and returning ``(fig, ax)``;
- :mod:`hcvstr.analysis.report` — :func:`write_report`, behind ``hcvstr analyze``;
- :mod:`hcvstr.analysis.synthetic` — small synthetic datasets with planted effects.

Examples
--------
>>> from hcvstr.analysis import open_result, trial_table, scorecard  # doctest: +SKIP
>>> ds = open_result("result.nc")  # doctest: +SKIP
>>> scorecard(ds)[["id", "reproduced"]]  # doctest: +SKIP
"""

from .data import MissingData, open_result
from .findings import load_findings, score_findings, scorecard
from .measures import behavioural_vte, deliberation, idphi, trial_table
from .report import write_report

__all__ = [
    "MissingData",
    "behavioural_vte",
    "deliberation",
    "idphi",
    "load_findings",
    "open_result",
    "score_findings",
    "scorecard",
    "trial_table",
    "write_report",
]
