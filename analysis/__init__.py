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
- :mod:`hcvstr.analysis.anomalies` — warnings in words (rats that never reach the goal, chance
  accuracy, a baseline that never learned, learners and non-learners);
- :mod:`hcvstr.analysis.synthetic` — small synthetic datasets with planted effects;
- :mod:`hcvstr.analysis.vte` — IdPhi / zIdPhi on paths, one definition for tracked and model
  rats (adaptive-window velocity, heading, speed gate, first choice-point pass);
- :mod:`hcvstr.analysis.tracking` — :func:`~hcvstr.analysis.tracking.import_sessions`: a lab's
  tracking (CSV, DeepLabCut CSV, SLEAP, NWB) and trial tables into a dataset
  (``hcvstr import``);
- :mod:`hcvstr.analysis.synthetic_lab` — a synthetic lab cohort written as a lab's files.

Examples
--------
>>> from hcvstr.analysis import open_result, trial_table, scorecard  # doctest: +SKIP
>>> ds = open_result("result.nc")  # doctest: +SKIP
>>> scorecard(ds)[["id", "reproduced"]]  # doctest: +SKIP
"""

import importlib as _importlib

#: Where each re-exported name lives; imported on first use (PEP 562), so that a light module
#: such as :mod:`hcvstr.analysis.anomalies` (``hcvstr info``) does not pull in the statistics
#: and plotting stack.
_EXPORTS = {"MissingData": "data", "open_result": "data", "load_findings": "findings",
            "score_findings": "findings", "scorecard": "findings",
            "behavioural_vte": "measures", "deliberation": "measures", "idphi": "measures",
            "trial_table": "measures", "write_report": "report"}


def __getattr__(name: str):
    """Import a re-exported name's module on first use."""
    if name in _EXPORTS:
        return getattr(_importlib.import_module(f".{_EXPORTS[name]}", __name__), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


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
