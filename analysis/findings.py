"""Published findings as checks, and the scorecard that tests them on a run's data.

The findings live in a data file, ``analysis/findings.toml``: for each, its citation, the claim,
the protocol whose dataset it needs, the contrast, the expected direction, the test, and the rule
that decides — stated before any data is seen:

* a directional finding (``expected = "greater"`` or ``"less"``) is reproduced when the estimate
  (first group / level minus second) has the expected sign **and** its two-sided p value,
  Holm-adjusted within the finding's ``family``, is below ``alpha`` (0.05);
* a "no difference" finding (``expected = "equivalent"``) is reproduced when the equivalence
  test (TOST) rejects a difference as large as ``±margin`` at ``alpha``.

Everything in the scorecard is computed from the data; a finding whose data are missing is
``"not tested"`` with the reason, never ``"yes"``.

A finding may instead be a **control of another** (its ``role``): ``ablates = "<id>"`` tests the
claim ``<id>`` against a group that keeps one candidate cause, its ``component`` (e.g. the
model against a rat with the ventral-striatal gate but no sweep); ``variant_of = "<id>"``
tests the same claim on a variant of the model (``component``: e.g. the paper's model as
printed). An ablation may say what its contrast isolates, ``isolates`` (what the model has and
the control lacks, e.g. "forward sweep"). A control is tested by the same rule, shown beside
its claim with its verdict in words (:func:`reading`: "carried by the ventral-striatal gate"
when the claim holds but not against the control), and never counted in a paper's "k of n
reproduced" (:func:`counted`).

Examples
--------
>>> card = scorecard(ds)  # doctest: +SKIP
>>> card[["id", "estimate", "p", "reproduced"]]  # doctest: +SKIP
"""

from __future__ import annotations

# basic
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

# framework
import numpy as np
import pandas as pd
import xarray as xr

# hcvstr
from hcvstr import ConfigError
from hcvstr.params import did_you_mean

from . import stats
from .data import MissingData, normalise_name, open_result, protocol_key, tomllib
from .measures import trial_table

__all__ = [
    "FINDINGS_FILE",
    "TESTS",
    "SCORECARD_COLUMNS",
    "Finding",
    "load_findings",
    "select",
    "evaluate",
    "scorecard",
    "score_findings",
    "reading",
    "counted",
    "ROLES",
]

#: The shipped findings.
FINDINGS_FILE = Path(__file__).with_name("findings.toml")
#: Test names a finding may use.
TESTS = ("mixedlm", "gee_logit", "welch", "paired_t", "tost_ind", "tost_paired", "binomial",
         "fisher")
_PER_RAT = ("welch", "paired_t", "tost_ind", "tost_paired")
#: Tests of one binary outcome per rat (its first selected trial).
_BINARY = ("binomial", "fisher")
_EXPECTED = ("greater", "less", "equivalent")
_KEYS = ("id", "citation", "claim", "protocol", "protocol_file", "by", "groups", "levels",
         "where", "measure", "summary", "test", "expected", "margin", "margin_units", "alpha",
         "family", "needs", "success", "chance", "ablates", "variant_of", "component",
         "isolates", "covariate")
#: What a scorecard row is: a counted claim, an ablation of one, or the claim on a variant.
ROLES = ("claim", "ablation", "variant")
_EXAMPLE = {"component": "ventral-striatal gate", "isolates": "forward sweep"}
#: The note of a per-rat test without variance (every rat of each side the same): an exact
#: difference, decided by its sign (``stats.welch``, ``stats.paired``).
EXACT_NOTE = "no variance: every rat"
_SPECIAL = ("first", "last", "first_fraction", "last_fraction", "episode_min", "episode_max")

#: Columns of the scorecard.
SCORECARD_COLUMNS = ("id", "citation", "claim", "dataset", "protocol_file", "contrast", "measure",
                     "expected", "test", "formula", "estimate", "ci_low", "ci_high", "ci_level",
                     "statistic", "df", "p", "p_adjusted", "margin", "effect_size",
                     "effect_size_name", "n_subjects", "n_obs", "rule", "reproduced", "note",
                     "role", "of", "component", "isolates", "reading")


@dataclass(frozen=True)
class Finding:
    """One published finding and the rule that tests it (see ``analysis/findings.toml``)."""

    id: str
    citation: str
    claim: str
    protocol: str
    measure: str
    test: str
    expected: str
    protocol_file: str = ""
    by: str = "group"
    groups: tuple[str, ...] = ()
    levels: tuple[tuple[str, Mapping[str, Any]], ...] = ()
    where: Mapping[str, Any] = field(default_factory=dict)
    summary: str = "mean"
    margin: float = float("nan")
    margin_units: str = "absolute"
    alpha: float = 0.05
    family: str = ""
    needs: str = ""
    success: str = ""
    chance: float = float("nan")
    ablates: str = ""
    variant_of: str = ""
    component: str = ""
    isolates: str = ""
    covariate: str = ""

    @property
    def role(self) -> str:
        """``"claim"`` (counted), ``"ablation"`` (``ablates``) or ``"variant"`` (``variant_of``)."""
        return "ablation" if self.ablates else "variant" if self.variant_of else "claim"

    @property
    def of(self) -> str:
        """The id of the claim this row belongs to (its own id for a claim)."""
        return self.ablates or self.variant_of or self.id

    @property
    def kind(self) -> str:
        """The contrast's form.

        ``"single"``, ``"between"``, ``"within"``, ``"interaction"``, ``"covariate"`` (the
        measure's slope on a grid axis) or ``"covariate_interaction"`` (the slope of the levels'
        difference on it).
        """
        if self.covariate:
            return "covariate_interaction" if self.levels else "covariate"
        if self.test == "binomial":
            return "single"
        if self.levels:
            return "interaction" if len(self.groups) == 2 else "within"
        return "between"

    @property
    def rule(self) -> str:
        """The reproduction rule in words."""
        if self.expected == "equivalent":
            units = "of the first mean" if self.margin_units == "relative" else ""
            return (f"TOST p < {self.alpha:g}: the {1 - 2 * self.alpha:.0%} CI of the difference "
                    f"within ±{self.margin:g}{' ' + units if units else ''}")
        sign = "> 0" if self.expected == "greater" else "< 0"
        holm = " (Holm within family)" if self.family else ""
        if self.test == "binomial":
            return (f"share of rats − chance ({self.chance:.3g}) {sign} and exact binomial "
                    f"p{holm} < {self.alpha:g}")
        if self.test == "fisher":
            return f"difference of shares {sign} and Fisher exact p{holm} < {self.alpha:g}"
        return f"estimate {sign} and p{holm} < {self.alpha:g}"


def _fail(source: str, fid: str, key: str, expected: str, got: Any, example: str) -> ConfigError:
    return ConfigError(f"{source}: finding '{fid}': {key}: expected {expected}, got {got!r} "
                       f"(e.g. {example})")


def _finding(raw: Mapping[str, Any], source: str) -> Finding:
    fid = str(raw.get("id", "?"))
    for key in raw:
        if key not in _KEYS:
            raise ConfigError(f"{source}: finding '{fid}': unknown key '{key}'"
                              f"{did_you_mean(key, _KEYS)}; keys: {', '.join(_KEYS)}")
    for key in ("id", "citation", "claim", "protocol", "measure", "test", "expected"):
        if not isinstance(raw.get(key), str) or not raw[key]:
            raise _fail(source, fid, key, "a non-empty string", raw.get(key),
                        f'{key} = "{ {"test": "mixedlm", "expected": "greater"}.get(key, "...")}"')
    if raw["test"] not in TESTS:
        raise _fail(source, fid, "test", f"one of {', '.join(TESTS)}", raw["test"],
                    'test = "mixedlm"')
    if raw["expected"] not in _EXPECTED:
        raise _fail(source, fid, "expected", f"one of {', '.join(_EXPECTED)}", raw["expected"],
                    'expected = "greater"')
    groups = raw.get("groups", [])
    if not (isinstance(groups, list) and len(groups) <= 2 and all(isinstance(g, str)
                                                                 for g in groups)):
        raise _fail(source, fid, "groups", "a list of at most two names", groups,
                    'groups = ["sham", "lesion"]')
    levels = raw.get("levels", [])
    ok = isinstance(levels, list) and len(levels) in (0, 2) and all(
        isinstance(lv, Mapping) and isinstance(lv.get("where"), Mapping) for lv in levels)
    if not ok:
        raise _fail(source, fid, "levels", "two tables with a `where` selection", levels,
                    'levels = [{ label = "pre", where = { trial_type = "pre" } }, '
                    '{ label = "post", where = { trial_type = "post" } }]')
    for key in ("ablates", "variant_of", "component", "isolates"):
        if key in raw and (not isinstance(raw[key], str) or not raw[key]):
            raise _fail(source, fid, key, "a non-empty string", raw[key],
                        f'{key} = "{_EXAMPLE.get(key, "<id of the claim>")}"')
    if "ablates" in raw and "variant_of" in raw:
        raise _fail(source, fid, "variant_of", "either ablates or variant_of, not both",
                    raw["variant_of"], 'ablates = "<id of the claim>"')
    if ("ablates" in raw or "variant_of" in raw) and "component" not in raw:
        raise ConfigError(f"{source}: finding '{fid}': component: expected what the control "
                          "keeps or varies, with ablates or variant_of, got no component key "
                          '(e.g. component = "ventral-striatal gate")')
    if "isolates" in raw and "ablates" not in raw:
        raise _fail(source, fid, "isolates", "isolates only with ablates (what the model has "
                    "and the ablation's group lacks)", raw["isolates"],
                    'ablates = "<id of the claim>", isolates = "forward sweep"')
    if "component" in raw and not ("ablates" in raw or "variant_of" in raw):
        raise _fail(source, fid, "component", "no component without ablates or variant_of",
                    raw["component"], 'ablates = "<id of the claim>", component = '
                    '"ventral-striatal gate"')
    f = Finding(
        id=fid, citation=raw["citation"], claim=raw["claim"], protocol=raw["protocol"],
        measure=raw["measure"], test=raw["test"], expected=raw["expected"],
        protocol_file=raw.get("protocol_file", ""), by=raw.get("by", "group"),
        groups=tuple(groups),
        levels=tuple((str(lv.get("label", f"level {i + 1}")), dict(lv["where"]))
                     for i, lv in enumerate(levels)),
        where=dict(raw.get("where", {})), summary=raw.get("summary", "mean"),
        margin=float(raw.get("margin", float("nan"))),
        margin_units=raw.get("margin_units", "absolute"), alpha=float(raw.get("alpha", 0.05)),
        family=raw.get("family", ""), needs=raw.get("needs", ""),
        success=str(raw.get("success", "")), chance=float(raw.get("chance", float("nan"))),
        ablates=raw.get("ablates", ""), variant_of=raw.get("variant_of", ""),
        component=raw.get("component", ""), isolates=raw.get("isolates", ""),
        covariate=raw.get("covariate", ""))
    _check_design(f, source)
    return f


def _check_design(f: Finding, source: str) -> None:
    if f.covariate != "":
        if not isinstance(f.covariate, str) or not f.covariate.isidentifier():
            raise _fail(source, f.id, "covariate", "the name of a grid axis coordinate",
                        f.covariate, 'covariate = "hippocampus"')
        if f.test not in ("mixedlm", "gee_logit") or f.groups or f.expected == "equivalent":
            raise _fail(source, f.id, "test", "mixedlm or gee_logit, no groups and a "
                        "direction (greater or less) with a covariate", f.test,
                        'covariate = "hippocampus", test = "gee_logit", expected = "less"')
        if f.levels and f.test != "mixedlm":
            raise _fail(source, f.id, "test", "mixedlm for a covariate × level interaction",
                        f.test, 'test = "mixedlm"')
        return
    if f.by not in ("group", "algorithm"):
        raise _fail(source, f.id, "by", "'group' or 'algorithm'", f.by, 'by = "algorithm"')
    if f.summary not in ("mean", "sd"):
        raise _fail(source, f.id, "summary", "'mean' or 'sd'", f.summary, 'summary = "sd"')
    equivalence = f.expected == "equivalent"
    if equivalence != f.test.startswith("tost"):
        raise _fail(source, f.id, "test", "a tost_* test exactly when expected = 'equivalent'",
                    f.test, 'test = "tost_ind" with expected = "equivalent"')
    if equivalence and not (f.margin > 0 and f.margin_units in ("absolute", "relative")):
        raise _fail(source, f.id, "margin", "a positive margin with margin_units 'absolute' or "
                    "'relative'", f.margin, 'margin = 0.1, margin_units = "absolute"')
    if f.test in ("welch", "tost_ind") and not (len(f.groups) == 2 and not f.levels):
        raise _fail(source, f.id, "groups", f"two groups and no levels for {f.test}", f.groups,
                    'groups = ["sham", "lesion"]')
    if f.test in ("paired_t", "tost_paired") and not (f.levels and len(f.groups) <= 1):
        raise _fail(source, f.id, "levels", f"two levels and at most one group for {f.test}",
                    f.levels, 'levels = [{ where = { trial_type = "pre" } }, '
                    '{ where = { trial_type = "post" } }]')
    if f.test in _BINARY and f.levels:
        raise _fail(source, f.id, "levels", f"no levels for {f.test} (one outcome per rat)",
                    f.levels, 'where = { phase = "test", first = 1 }')
    if f.test == "binomial" and not (len(f.groups) <= 1 and 0 < f.chance < 1):
        raise _fail(source, f.id, "chance", "a proportion in (0, 1) and at most one group for "
                    "binomial", f.chance, 'chance = 0.3333, groups = ["sham"]')
    if f.test == "fisher" and len(f.groups) != 2:
        raise _fail(source, f.id, "groups", "two groups for fisher", f.groups,
                    'groups = ["sham", "lesion"]')
    if f.kind == "interaction" and f.test != "mixedlm":
        raise _fail(source, f.id, "test", "mixedlm for a group × level interaction", f.test,
                    'test = "mixedlm"')
    if f.kind == "between" and len(f.groups) != 2:
        raise _fail(source, f.id, "groups", "two groups (or levels for a within contrast)",
                    f.groups, 'groups = ["sham", "lesion"]')


def load_findings(path: str | Path | None = None) -> list[Finding]:
    """Read and check a findings file (default: the shipped ``analysis/findings.toml``).

    Raises
    ------
    ConfigError
        For a missing file, bad TOML, or a finding with a wrong key or value; the message names
        the file, the finding and the key, with a correct example.
    """
    p = Path(path) if path is not None else FINDINGS_FILE
    try:
        raw = tomllib.loads(p.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ConfigError(f"{p}: no such findings file (expected a TOML file of [[finding]] "
                          f"tables like {FINDINGS_FILE})") from None
    except tomllib.TOMLDecodeError as err:
        raise ConfigError(f"{p}: not valid TOML ({err})") from None
    items = raw.get("finding", [])
    if not isinstance(items, list) or not items:
        raise ConfigError(f"{p}: no [[finding]] tables (e.g. see {FINDINGS_FILE})")
    found = [_finding(item, str(p)) for item in items]
    ids = [f.id for f in found]
    dup = next((i for i in ids if ids.count(i) > 1), None)
    if dup:
        raise ConfigError(f"{p}: finding id '{dup}' appears twice; ids must be unique")
    _check_controls(found, str(p))
    return found


def _check_controls(found: Sequence[Finding], source: str) -> None:
    """An ablation or variant names a claim of the same file and protocol, and no claim's family.

    A control sharing a claim's Holm family would change the claim's adjusted p value.
    """
    by_id = {f.id: f for f in found}
    claim_families = {f.family for f in found if f.role == "claim" and f.family}
    for f in found:
        if f.role == "claim":
            continue
        key = "ablates" if f.ablates else "variant_of"
        target = by_id.get(f.of)
        if target is None:
            claims = [g.id for g in found if g.role == "claim"]
            raise ConfigError(f"{source}: finding '{f.id}': {key}: expected the id of a claim "
                              f"in this file, got {f.of!r}{did_you_mean(f.of, claims)}")
        if target.role != "claim":
            raise _fail(source, f.id, key, "the id of a claim (not of another ablation or "
                        "variant)", f.of, f'{key} = "{target.of}"')
        if normalise_name(target.protocol) != normalise_name(f.protocol):
            raise _fail(source, f.id, "protocol", f"the protocol of the claim it tests "
                        f"('{target.protocol}')", f.protocol, f'protocol = "{target.protocol}"')
        if f.family in claim_families:
            raise _fail(source, f.id, "family", "a family of no counted finding (a control "
                        "would change the claims' Holm adjustment)", f.family,
                        f'family = "{f.family}-controls"')


def counted(card: pd.DataFrame) -> pd.DataFrame:
    """The rows of a scorecard that count in "k of n reproduced": the claims.

    A scorecard without a ``role`` column (written before controls existed) is all claims.
    """
    if "role" not in card:
        return card
    role = card["role"].fillna("").astype(str)
    return card[(role == "claim") | (role == "")]


def reading(role: str, component: str, control: str, verdict: str, claim_verdict: str,
            isolates: str = "") -> str:
    """A control's verdict in words, given its own and its claim's verdict.

    Parameters
    ----------
    role : str
        ``"ablation"`` or ``"variant"`` (a claim has no reading: ``""``).
    component : str
        What the control group keeps (ablation), or the variant's name.
    control : str
        The control's side of the contrast (e.g. its second group), named in the words.
    verdict, claim_verdict : str
        ``"yes"``, ``"no"`` or ``"not tested"`` of the control and of its claim.
    isolates : str, optional
        What the model has and the ablation's group lacks (named in the words when given).

    Examples
    --------
    >>> reading("ablation", "ventral-striatal gate", "gated-no-sweep", "no", "yes")
    'carried by the ventral-striatal gate: not reproduced against gated-no-sweep, which has it'
    >>> words = reading("ablation", "ventral-striatal gate", "gated-no-sweep", "no", "yes",
    ...                 isolates="forward sweep")
    >>> for part in words.split(": "):
    ...     print(part)
    carried by the ventral-striatal gate, not the forward sweep
    not reproduced against gated-no-sweep, which has it
    >>> reading("variant", "the paper's model as printed", "no-sweep", "yes", "no")
    "holds for the paper's model as printed"
    """
    if role == "claim" or not role:
        return ""
    if verdict not in ("yes", "no"):
        return "not tested"
    if role == "variant":
        return f"{'holds' if verdict == 'yes' else 'does not hold'} for {component}"
    if verdict == "yes":
        adds = f", the {isolates} adds to it" if isolates else ""
        return (f"not carried by the {component} alone{adds}: reproduced against {control} too"
                + ("" if claim_verdict == "yes" else " (the claim itself is not reproduced)"))
    if claim_verdict == "yes" and isolates:
        return (f"carried by the {component}, not the {isolates}: not reproduced against "
                f"{control}, which has it")
    if claim_verdict == "yes":
        return f"carried by the {component}: not reproduced against {control}, which has it"
    return f"not reproduced against {control}" + (" either" if claim_verdict == "no" else "")



# ----------------------------------------------------------------------------------------------
# Selecting trials
# ----------------------------------------------------------------------------------------------

def select(trials: pd.DataFrame, where: Mapping[str, Any], *, needs: str = "") -> pd.DataFrame:
    """The trials matching a selection.

    Parameters
    ----------
    trials : pandas.DataFrame
        From :func:`hcvstr.analysis.measures.trial_table`.
    where : mapping
        ``column = value`` or ``column = [values]`` for any trial-table column, then, per subject
        in episode order: ``episode_min``/``episode_max`` (inclusive; negative counts from the
        end), ``first``/``last`` (n trials), ``first_fraction``/``last_fraction``.
    needs : str
        Named in the message when nothing matches.

    Raises
    ------
    MissingData
        When a column is absent or nothing matches.
    """
    df = trials
    for key, value in where.items():
        if key in _SPECIAL:
            continue
        if key not in df:
            raise MissingData(f"the trial table has no column '{key}'"
                              f"{did_you_mean(key, df.columns)}")
        values = value if isinstance(value, list) else [value]
        df = df[df[key].isin(values)]
    n_ep = int(trials["episode"].max()) + 1 if len(trials) else 0
    if "episode_min" in where:
        lo = where["episode_min"]
        df = df[df["episode"] >= (lo if lo >= 0 else n_ep + lo)]
    if "episode_max" in where:
        hi = where["episode_max"]
        df = df[df["episode"] <= (hi if hi >= 0 else n_ep + hi)]
    df = df.sort_values(["subject", "episode"])
    pos = df.groupby("subject").cumcount()
    size = df.groupby("subject")["episode"].transform("size")
    keep = np.ones(len(df), dtype=bool)
    if "first" in where:
        keep &= (pos < where["first"]).to_numpy()
    if "last" in where:
        keep &= (pos >= size - where["last"]).to_numpy()
    if "first_fraction" in where:
        keep &= (pos < np.maximum(1, np.round(size * where["first_fraction"]))).to_numpy()
    if "last_fraction" in where:
        keep &= (pos >= size - np.maximum(1, np.round(size * where["last_fraction"]))).to_numpy()
    df = df[keep]
    if df.empty:
        shown = ", ".join(f"{k} = {v!r}" for k, v in where.items())
        raise MissingData(f"no trials with {shown}" + (f": the protocol needs {needs}" if needs
                                                       else ""))
    return df


def _in_groups(trials: pd.DataFrame, f: Finding) -> pd.DataFrame:
    df = select(trials, f.where, needs=f.needs) if f.where else trials
    present = pd.unique(trials[f.by]).tolist()
    for g in f.groups:
        if g not in present:
            raise MissingData(f"no {f.by} named '{g}' in the dataset ({f.by}s: "
                              f"{', '.join(map(str, present))}): the protocol needs {f.needs}")
    return df[df[f.by].isin(f.groups)] if f.groups else df


# ----------------------------------------------------------------------------------------------
# Evaluating one finding
# ----------------------------------------------------------------------------------------------

def _margin(f: Finding, first: Sequence[float]) -> float:
    if f.margin_units == "absolute":
        return f.margin
    return f.margin * abs(float(np.nanmean(np.asarray(first, float))))


def _per_rat_pair(f: Finding, a: pd.DataFrame, b: pd.DataFrame) -> tuple[pd.Series, pd.Series]:
    ra = stats.per_rat(a, f.measure, by=f.by, summary=f.summary).set_index("subject")[f.measure]
    rb = stats.per_rat(b, f.measure, by=f.by, summary=f.summary).set_index("subject")[f.measure]
    if f.kind == "within":
        both = ra.index.intersection(rb.index)
        return ra.loc[both], rb.loc[both]
    return ra, rb


def _trial_level(f: Finding, d: pd.DataFrame) -> pd.DataFrame:
    fit = stats.mixed_model if f.test == "mixedlm" else stats.logistic_gee
    term, rhs = {"interaction": ("g:c", "g * c"), "covariate": ("x", "x"),
                 "covariate_interaction": ("x:c", "x * c")}.get(f.kind,
                                                                ("contrast", "contrast"))
    table = fit(d, f"{f.measure} ~ {rhs}")
    row = table[table["term"] == term].copy()
    return row


def _parts(f: Finding, trials: pd.DataFrame) -> tuple[pd.DataFrame, pd.DataFrame]:
    """The two sides of the contrast: (first, second)."""
    d = _in_groups(trials, f)
    if f.kind.startswith("covariate"):
        column = axis_column(d, f.covariate)
        if column not in d:
            raise MissingData(f"the dataset has no grid axis '{f.covariate}' (a subject "
                              "coordinate of a [[grids]] axis): the protocol needs "
                              f"{f.needs or 'a grid with that axis'}")
        d = d[d[column].notna()]
        if d.empty:
            raise MissingData(f"no trials with a value of {f.covariate} after the selection "
                              f"{f.where}")
        if f.kind == "covariate":
            return d, d.iloc[:0]
    if f.kind == "single":
        if d.empty:
            raise MissingData(f"no trials after the selection {f.where}")
        return d, d.iloc[:0]
    if f.kind == "between":
        a, b = d[d[f.by] == f.groups[0]], d[d[f.by] == f.groups[1]]
        for g, part in zip(f.groups, (a, b), strict=True):
            if part.empty:
                raise MissingData(f"no trials of {f.by} '{g}' after the selection {f.where}")
        return a, b
    return (select(d, f.levels[0][1], needs=f.needs), select(d, f.levels[1][1], needs=f.needs))


def outcomes(f: Finding, d: pd.DataFrame) -> pd.Series:
    """One binary outcome per rat (binomial and fisher findings): its first selected trial's.

    1 when the trial's ``measure`` equals the finding's ``success`` (compared as text), or,
    without ``success``, when it is true / positive; indexed by subject.
    """
    if f.measure not in d:
        raise MissingData(f"the trial table has no column '{f.measure}'"
                          f"{did_you_mean(f.measure, d.columns)}" +
                          (f": the protocol needs {f.needs}" if f.needs else ""))
    first = d.sort_values(["subject", "episode"]).groupby("subject").head(1)
    v = first[f.measure]
    if f.success:
        ok = v.astype(str) == f.success
    else:
        ok = pd.to_numeric(v, errors="coerce").fillna(0) > 0
    return pd.Series(ok.to_numpy(float), index=first["subject"].to_numpy())


def _contrast_text(f: Finding) -> str:
    if f.kind == "covariate":
        text = f"slope on {f.covariate} (per unit)"
    elif f.kind == "covariate_interaction":
        text = (f"slope of ({f.levels[0][0]} − {f.levels[1][0]}) on {f.covariate} (per unit)")
    elif f.kind == "single":
        what = f"{f.measure} = {f.success}" if f.success else f.measure
        text = (f"share of rats{' in ' + f.groups[0] if f.groups else ''} with {what} − chance "
                f"{f.chance:.3g}")
    elif f.test == "fisher":
        what = f"{f.measure} = {f.success}" if f.success else f.measure
        text = f"share with {what}: {f.groups[0]} − {f.groups[1]}"
    elif f.kind == "between":
        text = f"{f.groups[0]} − {f.groups[1]}"
    elif f.kind == "within":
        text = f"{f.levels[0][0]} − {f.levels[1][0]}" + (f" ({f.groups[0]})" if f.groups else "")
    else:
        l0, l1 = f.levels[0][0], f.levels[1][0]
        text = f"({l0} − {l1}) in {f.groups[0]} − ({l0} − {l1}) in {f.groups[1]}"
    if f.where:
        text += "; trials " + ", ".join(f"{k} = {v}" for k, v in f.where.items())
    return text


def evaluate(f: Finding, trials: pd.DataFrame) -> dict[str, Any]:
    """Test one finding on a trial table; one scorecard row (before the Holm step).

    A finding whose data are missing gives ``reproduced = "not tested"`` and the reason in
    ``note``.
    """
    row: dict[str, Any] = dict(id=f.id, citation=f.citation, claim=f.claim,
                               protocol_file=f.protocol_file, contrast=_contrast_text(f),
                               measure=(f"per-rat {f.summary} of {f.measure}"
                                        if f.test in _PER_RAT else
                                        f"per-rat first selected trial: {f.measure}"
                                        if f.test in _BINARY else f.measure),
                               test=f.test, rule=f.rule, note="", margin=np.nan,
                               role=f.role, of=f.of, component=f.component,
                               isolates=f.isolates, reading="")
    try:
        a, b = _parts(f, trials)
        if f.test == "binomial":
            table = stats.binomial(outcomes(f, a), f.chance, term=_contrast_text(f))
        elif f.test == "fisher":
            table = stats.fisher(outcomes(f, a), outcomes(f, b), term=_contrast_text(f))
        elif f.test in _PER_RAT:
            x, y = _per_rat_pair(f, a, b)
            term = f"{f.measure}: first − second"
            if f.test == "welch":
                table = stats.welch(x, y, term=term)
            elif f.test == "paired_t":
                table = stats.paired(x, y, term=term)
            else:
                m = _margin(f, x)
                row["margin"] = m
                if not m > 0:
                    raise MissingData(f"the relative margin is 0 (the first mean of "
                                      f"{f.measure} is 0)")
                table = stats.tost(x, y, m, paired_samples=f.test == "tost_paired", term=term,
                                   alpha=f.alpha)
        else:
            d = pd.concat([a.assign(c=1), b.assign(c=0)], ignore_index=True)
            if f.kind.startswith("covariate"):
                d["x"] = d[axis_column(d, f.covariate)].astype(float)
            elif f.kind == "between":
                d["contrast"] = (d[f.by] == f.groups[0]).astype(int)
            elif f.kind == "within":
                d["contrast"] = d["c"]
            else:
                d["g"] = (d[f.by] == f.groups[0]).astype(int)
            if a.index.intersection(b.index).size and f.kind not in ("between", "covariate"):
                row["note"] = "the two selections overlap; "
            table = _trial_level(f, d)
        r = table.iloc[0]
        for key in ("estimate", "ci_low", "ci_high", "ci_level", "statistic", "df", "p",
                    "effect_size", "effect_size_name", "n_subjects", "n_obs", "formula"):
            row[key] = r[key]
        row["note"] += str(r["note"])
    except MissingData as err:
        row.update(reproduced="not tested", note=str(err))
        return row
    except (ValueError, np.linalg.LinAlgError) as err:    # degenerate data: no fit, no verdict
        row.update(reproduced="not tested", note=f"the {f.test} model could not be fitted: {err}")
        return row
    row["reproduced"] = ""  # decided in _decide after the Holm step
    return row


def _decide(card: pd.DataFrame, findings: Mapping[str, Finding]) -> pd.DataFrame:
    # every column, also when no finding could be tested (then no row has a p value)
    card = card.reindex(columns=list(dict.fromkeys([*card.columns, *SCORECARD_COLUMNS])))
    card["p_adjusted"] = card["p"]
    card["expected"] = ""
    # an exact difference (a per-rat test where every rat of each side has the same value:
    # no t interval or p exists) is certain: decided by the sign of the estimate alone
    exact = ((card["reproduced"] != "not tested") & ~np.isfinite(card["p"].astype(float))
             & card["test"].isin(["welch", "paired_t"])
             & np.isfinite(card["estimate"].astype(float))
             & card["note"].fillna("").astype(str).str.contains(EXACT_NOTE, regex=False))
    # a test that ran but estimated nothing (e.g. quasi-complete separation) has no verdict
    no_p = ((card["reproduced"] != "not tested") & ~np.isfinite(card["p"].astype(float))
            & ~exact)
    card.loc[no_p, "reproduced"] = "not tested"
    card.loc[no_p, "note"] = [f"{n}; no p value: the model estimated nothing".lstrip("; ")
                              for n in card.loc[no_p, "note"].fillna("").astype(str)]
    tested = card["reproduced"] != "not tested"
    for (_, fam), idx in card[tested].groupby(["dataset", "family"]).groups.items():
        if fam:
            adj = stats.holm(card.loc[idx, ["p"]])
            card.loc[idx, "p_adjusted"] = adj["p_holm"].to_numpy()
    for i, r in card[tested].iterrows():
        f = findings[r["id"]]
        p = r["p_adjusted"]
        if f.expected == "equivalent":
            ok = bool(p < f.alpha)
            card.at[i, "expected"] = f"within ±{r['margin']:.3g}"
        else:
            sign = 1 if f.expected == "greater" else -1
            ok = bool(np.sign(r["estimate"]) == sign and (p < f.alpha or exact[i]))
            card.at[i, "expected"] = "> 0" if sign > 0 else "< 0"
        card.at[i, "reproduced"] = "yes" if ok else "no"
    for i, r in card[~tested].iterrows():
        f = findings[r["id"]]
        card.at[i, "expected"] = ("equivalent" if f.expected == "equivalent"
                                  else "> 0" if f.expected == "greater" else "< 0")
    verdict = dict(zip(card["id"], card["reproduced"], strict=True))
    for i, r in card.iterrows():
        f = findings[r["id"]]
        card.at[i, "reading"] = reading(f.role, f.component, _control(f), r["reproduced"],
                                        verdict.get(f.of, "not tested"), f.isolates)
    return card


def _control(f: Finding) -> str:
    """The control's side of a contrast, for the words of :func:`reading`."""
    if f.kind == "between" or f.test == "fisher":
        return f.groups[1]
    return _contrast_text(f)


# ----------------------------------------------------------------------------------------------
# Scorecards
# ----------------------------------------------------------------------------------------------

def grid_axes(ds: xr.Dataset) -> list[str]:
    """The dataset's grid axis coordinates (on ``subject``, with a ``grid_axis`` attribute)."""
    return [str(n) for n, c in ds.coords.items()
            if "grid_axis" in c.attrs and c.dims == ("subject",)]


def axis_column(trials: pd.DataFrame, axis: str) -> str:
    """The trial-table column of a grid axis.

    ``grid.<axis>`` if :func:`with_axes` had to avoid a column of that name (``r_goal``, the
    trial's own reward), else ``axis``.
    """
    return f"grid.{axis}" if f"grid.{axis}" in trials else axis


def with_axes(trials: pd.DataFrame, ds: xr.Dataset) -> pd.DataFrame:
    """The trial table with a column per grid axis of the dataset (by subject).

    Named as the axis, or ``grid.<axis>`` where the trial table has a column of that name
    already (:func:`axis_column`); unchanged when the columns are there.
    """
    done = set(trials.attrs.get("grid_axes", ()))
    missing = [a for a in grid_axes(ds) if a not in done]
    if not missing:
        return trials
    out = trials.copy()
    for axis in missing:
        values = pd.Series(ds[axis].values, index=ds["subject"].values)
        out[f"grid.{axis}" if axis in out else axis] = out["subject"].map(values).to_numpy()
    out.attrs["grid_axes"] = [*done, *missing]
    return out


def _matches(f: Finding, ds: xr.Dataset) -> bool:
    return normalise_name(f.protocol) in protocol_key(ds)


def scorecard(ds: xr.Dataset, *, trials: pd.DataFrame | None = None,
              findings: Sequence[Finding] | None = None) -> pd.DataFrame:
    """Test every finding that needs this dataset's protocol.

    Parameters
    ----------
    ds : xarray.Dataset
        A run's dataset.
    trials : pandas.DataFrame, optional
        Its :func:`~hcvstr.analysis.measures.trial_table` (computed when not given).
    findings : sequence of Finding, optional
        Default: :func:`load_findings`.

    Returns
    -------
    pandas.DataFrame
        :data:`SCORECARD_COLUMNS`, one row per finding that names this protocol (empty when
        none does).
    """
    findings = list(load_findings() if findings is None else findings)
    mine = [f for f in findings if _matches(f, ds)]
    if not mine:
        return pd.DataFrame(columns=list(SCORECARD_COLUMNS))
    trials = with_axes(trial_table(ds) if trials is None else trials, ds)
    name = str(ds.attrs.get("protocol_name", ""))
    rows = [dict(evaluate(f, trials), dataset=name, family=f.family) for f in mine]
    card = _decide(pd.DataFrame(rows), {f.id: f for f in mine})
    return card[list(SCORECARD_COLUMNS)]


def score_findings(datasets: xr.Dataset | str | Path | Iterable[xr.Dataset | str | Path], *,
                   findings: Sequence[Finding] | None = None,
                   include_unmatched: bool = False) -> pd.DataFrame:
    """One scorecard over several datasets (e.g. the six shipped protocols' runs).

    Parameters
    ----------
    datasets : dataset, path, or iterable of them
        Runs to score.
    findings : sequence of Finding, optional
        Default: :func:`load_findings`.
    include_unmatched : bool, default=False
        Also list findings for which no dataset was given, as ``"not tested"``.

    Returns
    -------
    pandas.DataFrame
        :data:`SCORECARD_COLUMNS`.
    """
    if isinstance(datasets, (xr.Dataset, str, Path)):
        datasets = [datasets]
    findings = list(load_findings() if findings is None else findings)
    cards, seen = [], set()
    for item in datasets:
        ds = open_result(item)
        card = scorecard(ds, findings=findings)
        seen.update(card["id"])
        cards.append(card)
    if include_unmatched:
        rows = [dict(id=f.id, citation=f.citation, claim=f.claim, dataset="",
                     protocol_file=f.protocol_file, contrast=_contrast_text(f),
                     measure=f.measure, expected=f.expected, test=f.test, rule=f.rule,
                     reproduced="not tested", role=f.role, of=f.of, component=f.component,
                     isolates=f.isolates,
                     reading=reading(f.role, f.component, _control(f), "not tested", ""),
                     note=f"needs a dataset of protocol '{f.protocol}' "
                          f"(`hcvstr run {f.protocol_file or f.protocol}`)")
                for f in findings if f.id not in seen]
        cards.append(pd.DataFrame(rows, columns=list(SCORECARD_COLUMNS)))
    cards = [c for c in cards if len(c)]
    if not cards:
        return pd.DataFrame(columns=list(SCORECARD_COLUMNS))
    return pd.concat(cards, ignore_index=True)[list(SCORECARD_COLUMNS)]

