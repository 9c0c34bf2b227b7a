"""Real rats beside model rats: one scorecard for both, contrasts between them, a simulation check.

``hcvstr compare RATS.nc MODEL.nc -o REPORT_DIR`` and :func:`compare` put a lab cohort (a dataset
from ``hcvstr import``, global attribute ``source = "tracking"``, or any dataset of the contract)
beside a model run of the same protocol, both measured with **one** definition of behavioural
VTE (:func:`~hcvstr.analysis.measures.trial_table`'s ``idphi``, ``zidphi``, ``vte_behav``, with
the same z scope and threshold on both sides, :class:`CompareParams`).

zIdPhi is centred within each subject (or session), so a difference between the sources in its
*level* is zero by construction; what can differ is a **within-subject contrast**
(``docs/real-data.md``; ``../shared/reference/real-rat-data.md`` §4):

* ``discovery``: zIdPhi on trials before the reward's place was found minus after (``trial_type``
  pre − post; Bett et al. 2012);
* ``switch``: zIdPhi in the trials after a goal switch minus the trials before it
  (``around_switch`` after − before; Mugan, Hoffman & Redish 2024).

For each contrast and each group the two sources share:

1. **trial level**, ``zidphi ~ C(source, Treatment('rats')) * C(level, Treatment(second)) +
   (1 | subject)`` (:func:`~hcvstr.analysis.stats.mixed_model`, with its degenerate-fit rules;
   as zIdPhi is centred within subject the random intercept usually sits on its boundary and
   the fit is cluster-robust OLS, which the table says): the interaction is the model's
   contrast minus the rats' contrast;
2. **per subject**, each subject's contrast (mean zIdPhi of the first level minus the second):
   Welch's test of model − rats, and the equivalence test (TOST, Welch) with the margin
   :data:`EQUIVALENCE_MARGIN`. The verdict: **"matches"** when the TOST rejects a difference
   as large as ±margin at ``alpha``; else **"differs"** when Welch's test rejects 0 at
   ``alpha``; else **"inconclusive"**; **"not estimable"** when a side has fewer than two
   subjects with both levels;
3. **simulation-based check** (Wilson & Collins 2019, rule 7 and Box 1): ``n_cohorts`` model
   cohorts of the rats' size drawn from the model run's subjects with a seeded
   :class:`numpy.random.Generator`; the rats' mean contrast as a percentile of the model cohorts'
   mean contrasts, and the central 95 % of that distribution.

The published findings (``analysis/findings.toml``) are scored on each source with the same
trial tables (:func:`~hcvstr.analysis.findings.scorecard`) and shown side by side.

Examples
--------
>>> c = compare("rats.nc", "model.nc", params=CompareParams(margin=0.3, seed=1))  # doctest: +SKIP
>>> c.contrasts[["contrast", "group", "difference", "verdict"]]  # doctest: +SKIP
>>> c.write("report/")  # doctest: +SKIP
"""

from __future__ import annotations

# basic
import dataclasses
import json
import math
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

# framework
import numpy as np
import pandas as pd
import xarray as xr

# hcvstr
from hcvstr import ConfigError
from hcvstr.params import _check_value, _expected

from . import stats
from .data import MissingData, check_dataset, open_result, protocol_key
from .findings import Finding, scorecard
from .measures import VTE_THRESHOLD, trial_table

__all__ = [
    "SOURCES",
    "EQUIVALENCE_MARGIN",
    "CONTRASTS",
    "Contrast",
    "CompareParams",
    "Comparison",
    "compare",
    "per_subject_effects",
    "simulate_cohorts",
    "verdict",
    "parameter_table",
]

#: The two sides of a comparison, in the order of every table (the rats are the reference).
SOURCES = ("rats", "model")

#: Default equivalence margin of "matches", in zIdPhi units (within-subject SDs of IdPhi): a
#: difference of contrasts (model − rats) inside ±0.3 counts as equal. Ours: between Cohen's
#: "small" (0.2) and "medium" (0.5) standardised effect, and about a third of a sham rat's
#: pre − post contrast in the model (0.97, ``bett2012_spatial_reversal``, 300 trials). A model
#: rat's contrast has an SD of 0.10–0.17 across rats there, so 10 rats beside 10 model rats give
#: a 90 % interval about ±0.1 wide: a true difference of 0 is called "matches", one of 0.6
#: "differs" (``docs/real-data.md``).
EQUIVALENCE_MARGIN = 0.3


@dataclass(frozen=True)
class Contrast:
    """A within-subject contrast: zIdPhi on ``first`` trials minus on ``second`` trials."""

    name: str
    column: str
    first: str
    second: str
    label: str
    needs: str


#: The contrasts :func:`compare` knows (``CompareParams.contrasts`` picks among them).
CONTRASTS: dict[str, Contrast] = {
    "discovery": Contrast("discovery", "trial_type", "pre", "post", "pre − post discovery",
                          "trials before and after the reward's place was found "
                          "(`trial_type` pre and post)"),
    "switch": Contrast("switch", "around_switch", "after", "before", "after − before a switch",
                       "trials before and after a goal switch (`around_switch`); a protocol "
                       "with goal switches, e.g. `switch = { after_consecutive_correct = 5 }`"),
}


def _c(default, *, units: str, check: str, example: str, doc: str, source: str = "ours"):
    """A comparison parameter: its default and the metadata for docs, validation, output."""
    return field(default=default, metadata=dict(units=units, check=check, example=example,
                                                doc=doc, source=source))


@dataclass(frozen=True)
class CompareParams:
    """Every choice a comparison makes, with its default (recorded in the output).

    The z scope, the threshold and the zone are passed to
    :func:`~hcvstr.analysis.measures.trial_table` for **both** datasets, so that both sources'
    zIdPhi mean the same thing.
    """

    z_within: str = _c("subject", units="", check="choice:subject|session",
                       example='"session"', source="Redish lab zIdPhi.m (z over a session); "
                       "hcvstr's default scope",
                       doc="z-score IdPhi within each subject or within each session "
                           "(subject × phase), on both sources")
    vte_threshold: float = _c(VTE_THRESHOLD, units="zIdPhi", check="float", example="0.5",
                              source="Mugan, Hoffman & Redish 2024",
                              doc="a trial is a behavioural VTE trial when zIdPhi > threshold")
    zone_radius: int = _c(1, units="cells", check="int>=0", example="0",
                          source="hcvstr (docs/analysis.md)",
                          doc="choice-point zone radius around each choice cell, for grid "
                              "paths (a tracked dataset's zone is its session file's polygon)")
    switch_window: int = _c(10, units="trials", check="int>0", example="20",
                            source="Mugan, Hoffman & Redish 2024 (10 before)",
                            doc="trials on each side of a goal switch (`around_switch`)")
    contrasts: tuple = _c(("discovery", "switch"), units="", check="contrasts",
                          example='("discovery",)',
                          doc="the within-subject contrasts compared (keys of CONTRASTS)")
    margin: float = _c(EQUIVALENCE_MARGIN, units="zIdPhi", check="float>0", example="0.5",
                       doc="equivalence margin of \"matches\": |model − rats contrast| < margin")
    alpha: float = _c(0.05, units="1", check="float(0,1)", example="0.01", source="convention",
                      doc="level of the equivalence test (TOST) and of Welch's test")
    n_cohorts: int = _c(1000, units="cohorts", check="int>0", example="5000",
                        source="Wilson & Collins 2019",
                        doc="model cohorts of the rats' size in the simulation-based check")
    seed: int = _c(0, units="", check="int>=0", example="1",
                   doc="seed of the numpy Generator that draws the model cohorts")
    replace: bool = _c(True, units="", check="bool", example="false",
                       doc="draw each model cohort with replacement (the run's subjects stand "
                           "for the population of seeds); without replacement needs at least "
                           "as many model subjects as rats")
    max_trials_since_switch: int = _c(20, units="trials", check="int>0", example="30",
                                      doc="trials after a switch drawn in the VTE-since-switch "
                                          "figure")

    def __post_init__(self):
        for f in dataclasses.fields(self):
            value, meta = getattr(self, f.name), f.metadata
            if meta["check"] == "bool":
                ok = isinstance(value, bool)
            elif meta["check"] == "contrasts":
                ok = (isinstance(value, (tuple, list)) and len(value) > 0
                      and all(v in CONTRASTS for v in value))
                if ok and isinstance(value, list):
                    object.__setattr__(self, f.name, tuple(value))
            else:
                ok = _check_value(meta["check"], value)
            if not ok:
                expected = ("true or false" if meta["check"] == "bool" else
                            f"a non-empty list of {', '.join(CONTRASTS)}"
                            if meta["check"] == "contrasts" else _expected(meta["check"]))
                raise ConfigError(f"compare: {f.name}: expected {expected}, got {value!r} "
                                  f"(e.g. {f.name} = {meta['example']})")

    def as_dict(self) -> dict[str, Any]:
        """The values, JSON-ready."""
        return {f.name: (list(v) if isinstance(v := getattr(self, f.name), tuple) else v)
                for f in dataclasses.fields(self)}


def parameter_table(params: CompareParams | None = None) -> pd.DataFrame:
    """The parameters with their values, units, defaults, sources and meaning (for docs/output)."""
    params = params or CompareParams()
    rows = []
    for f in dataclasses.fields(CompareParams):
        rows.append(dict(name=f.name, value=getattr(params, f.name), default=f.default,
                         units=f.metadata["units"], source=f.metadata["source"],
                         meaning=f.metadata["doc"]))
    return pd.DataFrame(rows)


# ----------------------------------------------------------------------------------------------
# Reading the two sides
# ----------------------------------------------------------------------------------------------

def _n_episodes(ds: xr.Dataset) -> int:
    return int(ds.sizes.get("episode", 0))


def _hint_record(ds: xr.Dataset) -> str:
    n = _n_episodes(ds)
    listed = "0, 1, 2" + (f", …, {n - 1}" if n > 4 else "".join(f", {k}" for k in range(3, n)))
    return (f"record every trial: list them all in the protocol's [record] table, "
            f"`episodes = [{listed}]` ({n} trials; Python: `list(range({n}))`), and rerun "
            "`hcvstr run` (recorded trajectories are large: shorten the run with "
            "--episodes-scale if need be)")


def _source_of(ds: xr.Dataset) -> str:
    """``"tracking"`` for a dataset of ``hcvstr import``, else ``"simulated"``."""
    return "tracking" if str(ds.attrs.get("source", "")).strip() == "tracking" else "simulated"


def _trials(ds: xr.Dataset, name: str, p: CompareParams) -> pd.DataFrame:
    try:
        t = trial_table(ds, zone_radius=p.zone_radius, z_within=p.z_within,
                        vte_threshold=p.vte_threshold, switch_window=p.switch_window)
    except MissingData as err:
        raise ConfigError(f"{name}: {err}") from None
    if "zidphi" not in t or not np.isfinite(t["zidphi"].to_numpy(float)).any():
        hint = ("check the session file's zones.choice_point polygon against the positions "
                "(same units and coordinates) and reimport" if _source_of(ds) == "tracking"
                else _hint_record(ds))
        raise ConfigError(f"{name}: no behavioural VTE (no zIdPhi on any trial: no paths "
                          f"through the choice point); {hint}")
    return t


#: Variables no step of a comparison reads: left out when a dataset is opened (the sweep
#: branches are most of a recorded run's size; without them a 10 + 10 rat run with every trial
#: recorded opens in a tenth of the time, and every ``ds[name]`` of the trial table is cheaper).
NOT_READ = ("sweep_x", "sweep_y", "traj_depth", "traj_certainty", "traj_reward")


def _open(item: xr.Dataset | str | Path, name: str) -> xr.Dataset:
    if isinstance(item, xr.Dataset):
        return check_dataset(item.drop_vars([v for v in NOT_READ if v in item.variables]),
                             source=name)
    path = Path(item)
    try:
        with xr.open_dataset(path, engine="netcdf4", drop_variables=list(NOT_READ)) as opened:
            ds = opened.load()
    except Exception:  # not a file, not netCDF: open_result says so in one line
        return open_result(path)
    return check_dataset(ds, source=str(path))


def _levels(t: pd.DataFrame, c: Contrast, group: str) -> set[str]:
    d = t[(t["group"] == group) & np.isfinite(t["zidphi"].to_numpy(float))]
    return set(d[c.column].astype(str)) & {c.first, c.second} if c.column in d else set()


# ----------------------------------------------------------------------------------------------
# Per-subject effects, the verdict and the simulation-based check
# ----------------------------------------------------------------------------------------------

def per_subject_effects(trials: pd.DataFrame, contrast: Contrast | str) -> pd.DataFrame:
    """Each subject's contrast: mean zIdPhi on its ``first`` trials minus on its ``second``.

    Parameters
    ----------
    trials : pandas.DataFrame
        A trial table (``subject``, ``group``, ``zidphi`` and the contrast's column).
    contrast : Contrast or str
        A :class:`Contrast` or a key of :data:`CONTRASTS`.

    Returns
    -------
    pandas.DataFrame
        One row per subject with ``group``, ``first``, ``second`` (the two means), ``effect``
        (first − second; NaN when the subject lacks one level), ``n_first``, ``n_second``.

    Examples
    --------
    >>> t = pd.DataFrame(dict(subject=[0, 0, 0, 1, 1], group="sham",
    ...                       trial_type=["pre", "post", "post", "pre", "post"],
    ...                       zidphi=[1.0, -0.5, 0.0, 0.5, 0.5]))
    >>> per_subject_effects(t, "discovery")["effect"].tolist()
    [1.25, 0.0]
    """
    c = CONTRASTS[contrast] if isinstance(contrast, str) else contrast
    d = trials[np.isfinite(trials["zidphi"].to_numpy(float))]
    d = d[d[c.column].astype(str).isin([c.first, c.second])]
    subjects = trials.groupby("subject", sort=True)["group"].first()
    g = d.groupby(["subject", d[c.column].astype(str)])["zidphi"]
    mean, count = g.mean().unstack(), g.size().unstack()
    out = pd.DataFrame({"subject": subjects.index, "group": subjects.to_numpy()})
    for level, key in ((c.first, "first"), (c.second, "second")):
        out[key] = out["subject"].map(mean[level] if level in mean else {}).astype(float)
        out[f"n_{key}"] = out["subject"].map(count[level] if level in count else {}
                                             ).fillna(0).astype(int)
    out["effect"] = out["first"] - out["second"]
    return out[["subject", "group", "first", "second", "effect", "n_first", "n_second"]]


def verdict(tost_p: float, welch_p: float, difference: float, *, margin: float,
            alpha: float = 0.05) -> str:
    """The comparison's word for one contrast: "matches", "differs" or "inconclusive".

    "matches" when the equivalence test rejects a difference as large as ±``margin`` (TOST p <
    ``alpha``); else "differs" when Welch's test rejects 0 (p < ``alpha``), or, with no variance
    on either side (no p), when the exact difference is at least the margin; else
    "inconclusive". "not estimable" when there is no difference at all.

    Examples
    --------
    >>> verdict(0.01, 0.6, 0.05, margin=0.3), verdict(0.4, 0.001, 0.9, margin=0.3)
    ('matches', 'differs')
    >>> verdict(0.3, 0.2, 0.2, margin=0.3)
    'inconclusive'
    """
    if not np.isfinite(difference):
        return stats.NOT_ESTIMABLE
    if np.isfinite(tost_p) and tost_p < alpha:
        return "matches"
    if np.isfinite(welch_p):
        return "differs" if welch_p < alpha else "inconclusive"
    return "differs" if abs(difference) >= margin else "inconclusive"


def simulate_cohorts(model_effects: np.ndarray, n_rats: int, *, n_cohorts: int,
                     rng: np.random.Generator, replace: bool = True) -> np.ndarray:
    """Mean contrast of ``n_cohorts`` model cohorts of ``n_rats`` subjects each.

    Parameters
    ----------
    model_effects : ndarray
        Per-subject contrasts of the model run (NaN left out).
    n_rats : int
        Cohort size (the rats' number of subjects with the contrast).
    n_cohorts : int
        Cohorts drawn.
    rng : numpy.random.Generator
        The only source of randomness.
    replace : bool, default=True
        Draw subjects with replacement (else each cohort has distinct subjects, which needs
        ``len(model_effects) >= n_rats``).

    Returns
    -------
    ndarray, shape (n_cohorts,)
    """
    v = np.asarray(model_effects, float)
    v = v[np.isfinite(v)]
    if v.size < 2 or n_rats < 1:
        raise MissingData(f"a simulation check needs at least two model subjects and one rat "
                          f"with the contrast, got {v.size} and {n_rats}")
    if not replace and v.size < n_rats:
        raise MissingData(f"cohorts of {n_rats} distinct model subjects need at least {n_rats} "
                          f"in the run, got {v.size}: run more subjects or draw with "
                          "replacement (replace=True)")
    if replace:
        idx = rng.integers(0, v.size, size=(n_cohorts, n_rats))
    else:
        idx = np.argsort(rng.random((n_cohorts, v.size)), axis=1)[:, :n_rats]
    return v[idx].mean(axis=1)


def _percentile(value: float, dist: np.ndarray) -> float:
    """Percentage of ``dist`` below ``value`` (ties count half)."""
    return float(100 * ((dist < value).mean() + 0.5 * (dist == value).mean()))


# ----------------------------------------------------------------------------------------------
# The comparison
# ----------------------------------------------------------------------------------------------

#: Columns of :attr:`Comparison.contrasts`.
CONTRAST_COLUMNS = (
    "contrast", "label", "group", "n_rats", "n_model", "rats_effect", "rats_ci_low",
    "rats_ci_high", "model_effect", "model_ci_low", "model_ci_high", "difference",
    "difference_ci_low", "difference_ci_high", "welch_p", "tost_ci_low", "tost_ci_high",
    "tost_p", "margin", "verdict", "mixed_estimate", "mixed_ci_low", "mixed_ci_high", "mixed_p",
    "mixed_analysis", "mixed_note", "sim_percentile", "sim_low", "sim_high", "sim_cohorts", "note")


@dataclass
class Comparison:
    """The result of :func:`compare`; :meth:`write` puts it in a report directory.

    Attributes
    ----------
    params : CompareParams
    names : dict
        ``{"rats": name, "model": name}`` (file names or labels).
    trials : dict of pandas.DataFrame
        Each source's trial table (with ``source`` and ``subject_key`` columns).
    per_subject : pandas.DataFrame
        Per-subject contrasts (:func:`per_subject_effects`) of both sources and every contrast.
    contrasts : pandas.DataFrame
        One row per contrast × group (:data:`CONTRAST_COLUMNS`): each side's mean contrast with
        its 95 % t interval over subjects, the difference model − rats (Welch), the TOST's 90 %
        interval and p, the verdict, the trial-level interaction, the simulation check.
    models : pandas.DataFrame
        The trial-level model fits (tidy rows of :func:`~hcvstr.analysis.stats.mixed_model`
        with ``contrast`` and ``group``).
    simulation : dict
        ``(contrast, group) → ndarray`` of the model cohorts' mean contrasts.
    scorecards : pandas.DataFrame
        The findings scored on each source, side by side.
    datasets : dict of xarray.Dataset
        The two datasets (for the path figures).
    """

    params: CompareParams
    names: dict[str, str]
    trials: dict[str, pd.DataFrame]
    per_subject: pd.DataFrame
    contrasts: pd.DataFrame
    models: pd.DataFrame
    simulation: dict[tuple[str, str], np.ndarray]
    scorecards: pd.DataFrame
    datasets: dict[str, xr.Dataset] = field(repr=False)
    seconds: float = 0.0

    def summary(self) -> list[str]:
        """One line per contrast × group: the verdict with the difference and its intervals."""
        lines = []
        for r in self.contrasts.itertuples():
            text = _difference_text(r)
            lines.append(f"{r.contrast} ({r.group}): "
                         + (text if r.verdict == stats.NOT_ESTIMABLE else f"{r.verdict} — {text}"))
        return lines

    def write(self, out_dir: str | Path, *, progress: Callable[[str], None] | None = None
              ) -> Path:
        """Write ``report.md``, ``comparison.json``, ``tables/*.csv`` and ``figures/*``.

        Returns the path of ``report.md``. A figure whose data are missing (e.g. no path in
        one source) is left out with the reason in ``report.md``.
        """
        from . import compare_figures

        say = progress or (lambda _line: None)
        out = Path(out_dir)
        (out / "tables").mkdir(parents=True, exist_ok=True)
        tables = {"contrasts": self.contrasts, "per_subject": self.per_subject,
                  "models": self.models, "scorecards": self.scorecards,
                  "parameters": parameter_table(self.params),
                  "simulation": _simulation_table(self.simulation)}
        for name, df in tables.items():
            df.to_csv(out / "tables" / f"{name}.csv", index=False)
        say(f"tables: {', '.join(f'tables/{n}.csv' for n in tables)}")
        made, skipped = compare_figures.write_all(self, out / "figures", progress=say)
        text = _markdown(self, made, skipped)
        (out / "report.md").write_text(text, encoding="utf-8")
        meta = dict(rats=self.names["rats"], model=self.names["model"],
                    sources={s: _source_of(self.datasets[s]) for s in SOURCES},
                    parameters=self.params.as_dict(),
                    verdicts=[dict(contrast=r.contrast, group=r.group, verdict=r.verdict,
                                   difference=_json_num(r.difference),
                                   tost_p=_json_num(r.tost_p), welch_p=_json_num(r.welch_p),
                                   sim_percentile=_json_num(r.sim_percentile))
                              for r in self.contrasts.itertuples()],
                    seconds=round(self.seconds, 3))
        (out / "comparison.json").write_text(json.dumps(meta, indent=2, ensure_ascii=False)
                                             + "\n", encoding="utf-8")
        return out / "report.md"


def _json_num(v) -> float | None:
    return float(v) if isinstance(v, (int, float, np.number)) and np.isfinite(v) else None


def _simulation_table(sim: Mapping[tuple[str, str], np.ndarray]) -> pd.DataFrame:
    rows = [dict(contrast=c, group=g, cohort=i, mean_contrast=float(v))
            for (c, g), values in sim.items() for i, v in enumerate(values)]
    return pd.DataFrame(rows, columns=["contrast", "group", "cohort", "mean_contrast"])


def compare(rats: xr.Dataset | str | Path, model: xr.Dataset | str | Path, *,
            params: CompareParams | None = None, names: Mapping[str, str] | None = None,
            findings: Sequence[Finding] | None = None) -> Comparison:
    """Compare a lab cohort with a model run: contrasts, equivalence, simulation, scorecards.

    Parameters
    ----------
    rats, model : xarray.Dataset or path
        The two datasets (the contract of ``docs/datasets.md``; ``rats`` typically from
        ``hcvstr import``), of the same protocol, each with behavioural VTE (zIdPhi) on its
        trials: a model run needs its trajectories recorded on every trial (``[record]``).
    params : CompareParams, optional
        Every choice of the comparison (defaults: :class:`CompareParams`).
    names : mapping, optional
        ``{"rats": ..., "model": ...}`` labels for messages and the report (default: the file
        names, or "rats" / "model").
    findings : sequence of Finding, optional
        The findings scored on each source (default: :func:`~hcvstr.analysis.findings.
        load_findings`, the shipped ``analysis/findings.toml``; ``()`` scores none).

    Returns
    -------
    Comparison

    Raises
    ------
    ConfigError
        Bad input, with one line naming the file: not an hcvstr dataset, no behavioural VTE
        (with how to record every trial), datasets of different protocols, no group in common,
        a dataset lacking the trial types of every requested contrast.
    """
    started = time.perf_counter()
    p = params or CompareParams()
    items = {"rats": rats, "model": model}
    nm = {s: str((names or {}).get(s) or (items[s] if isinstance(items[s], (str, Path)) else s))
          for s in SOURCES}
    ds = {s: _open(items[s], nm[s]) for s in SOURCES}
    keys = {s: protocol_key(ds[s]) for s in SOURCES}
    if not keys["rats"] & keys["model"]:
        shown = {s: ds[s].attrs.get("protocol_name") or "no protocol" for s in SOURCES}
        raise ConfigError(f"{nm['rats']}: protocol {shown['rats']!r} but {nm['model']}: protocol "
                          f"{shown['model']!r}; expected datasets of one protocol (import the "
                          "rats with the protocol the model ran, or run that protocol)")
    trials = {}
    for s in SOURCES:
        t = _trials(ds[s], nm[s], p)
        t = t.assign(source=s, subject_key=s + ":" + t["subject"].astype(str))
        trials[s] = t
    groups = [g for g in pd.unique(trials["rats"]["group"]) if g in set(trials["model"]["group"])]
    if not groups:
        raise ConfigError(f"{nm['rats']}: groups {sorted(set(trials['rats']['group']))} but "
                          f"{nm['model']}: groups {sorted(set(trials['model']['group']))}; "
                          "expected at least one group name in common (e.g. sham)")
    for s in SOURCES:
        usable = [c for c in p.contrasts
                  if any(_levels(trials[s], CONTRASTS[c], g) == {CONTRASTS[c].first,
                                                                 CONTRASTS[c].second}
                         for g in groups)]
        if not usable:
            needs = "; or ".join(CONTRASTS[c].needs for c in p.contrasts)
            raise ConfigError(f"{nm[s]}: no trial types for the contrast "
                              f"({', '.join(p.contrasts)}): expected zIdPhi on {needs}")
    rng = np.random.default_rng(p.seed)
    rows, fits, effects, sim = [], [], [], {}
    for cname in p.contrasts:
        c = CONTRASTS[cname]
        eff = {s: per_subject_effects(trials[s], c).assign(source=s, contrast=cname)
               for s in SOURCES}
        effects += [eff[s] for s in SOURCES]
        for g in groups:
            row, fit, dist = _compare_group(c, g, trials, eff, p, rng, nm)
            rows.append(row)
            if fit is not None:
                fits.append(fit)
            if dist is not None:
                sim[(cname, g)] = dist
    contrasts = pd.DataFrame(rows).reindex(columns=list(CONTRAST_COLUMNS))
    models = (pd.concat(fits, ignore_index=True) if fits
              else pd.DataFrame(columns=["contrast", "group", *stats.TIDY_COLUMNS]))
    per_subj = pd.concat(effects, ignore_index=True)[
        ["source", "contrast", "group", "subject", "first", "second", "effect", "n_first",
         "n_second"]]
    cards = _scorecards(ds, trials, findings)
    return Comparison(params=p, names=nm, trials=trials, per_subject=per_subj,
                      contrasts=contrasts, models=models, simulation=sim, scorecards=cards,
                      datasets=ds, seconds=time.perf_counter() - started)


def _mean_ci(v: np.ndarray) -> tuple[float, float, float]:
    v = v[np.isfinite(v)]
    if v.size == 0:
        return (np.nan,) * 3
    if v.size < 2 or np.std(v) == 0:
        return float(v.mean()), np.nan, np.nan
    r = stats.paired(v, np.zeros_like(v))
    return float(r["estimate"].iloc[0]), float(r["ci_low"].iloc[0]), float(r["ci_high"].iloc[0])


def _compare_group(c: Contrast, g: str, trials, eff, p: CompareParams, rng, nm):
    v = {s: eff[s].loc[eff[s]["group"] == g, "effect"].to_numpy(float) for s in SOURCES}
    v = {s: x[np.isfinite(x)] for s, x in v.items()}
    row: dict[str, Any] = dict(contrast=c.name, label=c.label, group=g, n_rats=len(v["rats"]),
                               n_model=len(v["model"]), margin=p.margin)
    for s in SOURCES:
        row[f"{s}_effect"], row[f"{s}_ci_low"], row[f"{s}_ci_high"] = _mean_ci(v[s])
    notes = []
    short = [s for s in SOURCES if len(v[s]) < 2]
    if short:
        why = "; ".join(f"{nm[s]}: {len(v[s])} subject(s) of group {g} with zIdPhi on both "
                        f"{c.first} and {c.second} trials" for s in short)
        row.update(verdict=stats.NOT_ESTIMABLE, note=f"{stats.NOT_ESTIMABLE}: {why} "
                   "(at least two needed)")
    else:
        w = stats.welch(v["model"], v["rats"], term="model - rats")
        t = stats.tost(v["model"], v["rats"], p.margin, term="model - rats", alpha=p.alpha)
        row.update(difference=float(w["estimate"].iloc[0]),
                   difference_ci_low=float(w["ci_low"].iloc[0]),
                   difference_ci_high=float(w["ci_high"].iloc[0]), welch_p=float(w["p"].iloc[0]),
                   tost_ci_low=float(t["ci_low"].iloc[0]), tost_ci_high=float(t["ci_high"].iloc[0]),
                   tost_p=float(t["p"].iloc[0]))
        row["verdict"] = verdict(row["tost_p"], row["welch_p"], row["difference"],
                                 margin=p.margin, alpha=p.alpha)
        for note in (w["note"].iloc[0], t["note"].iloc[0]):
            if stats.caveats(note):
                notes.append(stats.caveats(note))
    fit = _trial_model(c, g, trials)
    if fit is not None:
        term = fit[fit["term"].str.contains(":", regex=False)]
        if len(term):
            r = term.iloc[0]
            row.update(mixed_estimate=r["estimate"], mixed_ci_low=r["ci_low"],
                       mixed_ci_high=r["ci_high"], mixed_p=r["p"], mixed_analysis=r["analysis"])
            row["mixed_note"] = stats.caveats(r["note"])
    dist = None
    try:
        dist = simulate_cohorts(v["model"], len(v["rats"]), n_cohorts=p.n_cohorts, rng=rng,
                                replace=p.replace)
    except MissingData as err:
        notes.append(f"simulation check not estimable: {err}")
    if dist is not None:
        row.update(sim_percentile=_percentile(float(v["rats"].mean()), dist),
                   sim_low=float(np.percentile(dist, 2.5)),
                   sim_high=float(np.percentile(dist, 97.5)), sim_cohorts=len(dist))
    if notes:
        row["note"] = "; ".join(filter(None, [row.get("note", ""), *notes]))
    return row, fit, dist


def _trial_model(c: Contrast, g: str, trials) -> pd.DataFrame | None:
    """``zidphi ~ source * level + (1 | subject)`` on the group's trials of both sources."""
    parts = []
    for s in SOURCES:
        t = trials[s]
        d = t[(t["group"] == g) & np.isfinite(t["zidphi"].to_numpy(float))
              & t[c.column].astype(str).isin([c.first, c.second])]
        parts.append(d[["zidphi", "source", "subject_key"]].assign(level=d[c.column].astype(str)))
    data = pd.concat(parts, ignore_index=True)
    if data["source"].nunique() < 2 or data["level"].nunique() < 2:
        return None
    formula = f"zidphi ~ C(source, Treatment('rats')) * C(level, Treatment('{c.second}'))"
    try:
        fit = stats.mixed_model(data, formula, groups="subject_key")
    except MissingData:
        return None
    fit.insert(0, "group", g)
    fit.insert(0, "contrast", c.name)
    return fit


def _scorecards(ds, trials, findings) -> pd.DataFrame:
    """The findings on each source, one row per finding, each side's columns prefixed."""
    keep = ["estimate", "ci_low", "ci_high", "p_adjusted", "reproduced", "note"]
    cards = {}
    for s in SOURCES:
        try:
            cards[s] = scorecard(ds[s], trials=trials[s], findings=findings)
        except MissingData:
            cards[s] = pd.DataFrame(columns=["id", "claim", "contrast", *keep])
    base = pd.concat([cards[s][["id", "claim", "contrast"]] for s in SOURCES]).drop_duplicates("id")
    for s in SOURCES:
        side = cards[s][["id", *keep]].rename(columns={k: f"{s}_{k}" for k in keep})
        base = base.merge(side, on="id", how="left")
    for s in SOURCES:
        base[f"{s}_reproduced"] = base[f"{s}_reproduced"].fillna("not tested")
    return base.reset_index(drop=True)


# ----------------------------------------------------------------------------------------------
# report.md
# ----------------------------------------------------------------------------------------------

def _num(v, digits: int = 3) -> str:
    try:
        v = float(v)
    except (TypeError, ValueError):
        return "–"
    return f"{v:.{digits}g}" if math.isfinite(v) else "–"


def _interval(est, lo, hi) -> str:
    if not np.isfinite(float(est)):
        return stats.NOT_ESTIMABLE
    inner = f" [{_num(lo)}, {_num(hi)}]" if np.isfinite(float(lo)) and np.isfinite(float(hi)) \
        else " (no interval)"
    return _num(est) + inner


def _p(v) -> str:
    v = float(v)
    if not np.isfinite(v):
        return "–"
    return "< 0.001" if v < 0.001 else f"{v:.3f}"


def _difference_text(r) -> str:
    if not np.isfinite(float(r.difference)):
        return str(r.note) if isinstance(r.note, str) and r.note else stats.NOT_ESTIMABLE
    return (f"model − rats {_num(r.difference)} [95 % CI {_num(r.difference_ci_low)}, "
            f"{_num(r.difference_ci_high)}], Welch p {_p(r.welch_p)}; TOST ±{r.margin:g}: 90 % CI "
            f"[{_num(r.tost_ci_low)}, {_num(r.tost_ci_high)}], p {_p(r.tost_p)}")


def _cell(text: object) -> str:
    return str(text).replace("|", "\\|").replace("\n", " ")


def _group_lines(t: Mapping[str, pd.DataFrame]) -> list[str]:
    """The groups compared, and those of one source only (left out)."""
    names = {s: list(pd.unique(t[s]["group"])) for s in SOURCES}
    common = [g for g in names["rats"] if g in names["model"]]
    out = [f"Groups compared (by name): {', '.join(common)}."]
    for s in SOURCES:
        alone = [g for g in names[s] if g not in common]
        if alone:
            out[0] += f" Only in the {s}, left out: {', '.join(alone)}."
    return out


def _markdown(c: Comparison, made: Sequence[tuple[str, str, str]],
              skipped: Sequence[tuple[str, str]]) -> str:
    p = c.params
    t = c.trials
    counts = {s: t[s].groupby("group", sort=False)["subject"].nunique() for s in SOURCES}
    recorded = {s: int(np.isfinite(t[s]["zidphi"].to_numpy(float)).sum()) for s in SOURCES}
    lines = ["# Rats beside the model", "",
             f"Rats: `{Path(c.names['rats']).name}` ({_source_of(c.datasets['rats'])}; "
             + ", ".join(f"{g} × {n}" for g, n in counts["rats"].items())
             + f"; {recorded['rats']} of {len(t['rats'])} trials with zIdPhi)  ",
             f"Model: `{Path(c.names['model']).name}` ({_source_of(c.datasets['model'])}; "
             + ", ".join(f"{g} × {n}" for g, n in counts["model"].items())
             + f"; {recorded['model']} of {len(t['model'])} trials with zIdPhi)  ",
             f"Same definitions on both sides: zIdPhi z-scored within {p.z_within}, VTE trial "
             f"when zIdPhi > {p.vte_threshold:g}, choice-point zone radius {p.zone_radius} "
             f"(grid paths), {p.switch_window} trials on each side of a switch. All parameters: "
             "[tables/parameters.csv](tables/parameters.csv).", "",
             *_group_lines(t), "",
             "## Does the model match the rats?", "",
             f"Each subject's contrast of zIdPhi (zIdPhi is centred within {p.z_within}, so only "
             "within-subject contrasts can differ between the sources). **matches**: the TOST "
             f"rejects a difference (model − rats) as large as ±{p.margin:g} at α = {p.alpha:g} "
             "(90 % CI inside the margin); **differs**: Welch's test rejects 0; otherwise "
             "**inconclusive**. Simulation check: the rats' mean contrast as a percentile of "
             f"{p.n_cohorts} model cohorts of the rats' size (seed {p.seed}).", "",
             "| contrast | group | rats [95 % CI] | model [95 % CI] | model − rats [90 % CI] | "
             "TOST p | Welch p | verdict | rats' percentile in model cohorts [model 95 %] |",
             "|---|---|---|---|---|---|---|---|---|"]
    notes: dict[str, int] = {}
    for r in c.contrasts.itertuples():
        diff = _interval(r.difference, r.tost_ci_low, r.tost_ci_high)
        if isinstance(r.note, str) and r.note:
            diff += f" (note {notes.setdefault(r.note, len(notes) + 1)})"
        sim = (f"{r.sim_percentile:.1f} [{_num(r.sim_low)}, {_num(r.sim_high)}]"
               if np.isfinite(float(r.sim_percentile)) else stats.NOT_ESTIMABLE)
        cells = (r.label, r.group, _interval(r.rats_effect, r.rats_ci_low, r.rats_ci_high)
                 + f", n = {r.n_rats}",
                 _interval(r.model_effect, r.model_ci_low, r.model_ci_high) + f", n = {r.n_model}",
                 diff, _p(r.tost_p), _p(r.welch_p), f"**{r.verdict}**", sim)
        lines.append("| " + " | ".join(_cell(x) for x in cells) + " |")
    if notes:
        lines += ["", "Notes:", ""] + [f"{n}. {_cell(w)}" for w, n in notes.items()]
    lines += ["", "Trial level, `zidphi ~ source * level + (1 | subject)` on every trial with "
              "zIdPhi; the interaction is the model's contrast minus the rats'. As zIdPhi is "
              "centred within subject, the random intercept is usually at 0 and the model is "
              "refitted as cluster-robust OLS ([tables/models.csv](tables/models.csv)):", ""]
    for r in c.contrasts.itertuples():
        if isinstance(r.mixed_analysis, str):
            caveat = f" — {r.mixed_note}" if isinstance(r.mixed_note, str) and r.mixed_note \
                else ""
            lines.append(f"- {r.label}, {r.group}: {r.mixed_analysis}, interaction "
                         f"{_interval(r.mixed_estimate, r.mixed_ci_low, r.mixed_ci_high)}, "
                         f"p {_p(r.mixed_p)}{caveat}")
        else:
            lines.append(f"- {r.label}, {r.group}: {stats.NOT_ESTIMABLE} (a level without trials "
                         "in one source)")
    lines += ["", "## Published findings on each source", "",
              "The scorecard of `analysis/findings.toml` on each dataset, with the same trial "
              "tables ([tables/scorecards.csv](tables/scorecards.csv)).", "",
              "| finding | rats: estimate [CI] | rats | model: estimate [CI] | model |",
              "|---|---|---|---|---|"]
    card = c.scorecards
    if card.empty:
        lines.append("| (no finding names this protocol) | | | | |")
    for r in card.itertuples():
        cells = [r.id]
        for s in SOURCES:
            est = getattr(r, f"{s}_estimate")
            cells += [_interval(est, getattr(r, f"{s}_ci_low"), getattr(r, f"{s}_ci_high"))
                      if getattr(r, f"{s}_reproduced") != "not tested" else "–",
                      f"**{getattr(r, f'{s}_reproduced')}**"]
        lines.append("| " + " | ".join(_cell(x) for x in cells) + " |")
    lines += ["", "## Figures", ""]
    for title, png, caption in made:
        lines += [f"**{title}.** {caption} ([PDF]({png[:-4]}.pdf))", "", f"![{title}]({png})", ""]
    if skipped:
        lines += ["## Not in this report", ""] + [f"- **{n}** — {m}" for n, m in skipped] + [""]
    lines += ["Tables: [contrasts](tables/contrasts.csv), [per subject](tables/per_subject.csv), "
              "[simulation](tables/simulation.csv). Definitions: `docs/real-data.md`.", ""]
    return "\n".join(lines)
