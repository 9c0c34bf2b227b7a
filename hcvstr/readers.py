"""Which preset reads which parameter: one table, from the parameters' metadata.

Every field of :class:`~hcvstr.params.AgentParams` names, in its metadata, the brain area that
reads it (``area``) and the mechanism through which presets read it (``read_by``, a key of
:data:`~hcvstr.params.READ_BY`). This module maps a mechanism to the presets that have it, from
the fields of :class:`hcvstr.rat.Preset` (so a new preset gets its row by itself), and turns the
table into

- the warning for a parameter set where the chosen preset never reads it (:func:`unread`,
  :func:`unread_message`; :class:`~hcvstr.params.UnreadParameterWarning` from Python, a line on
  stderr from ``hcvstr run``/``validate``, an error with ``--strict``);
- the parameter section of ``docs/model.md`` (:func:`parameter_docs`; ``tests/test_docs.py``
  checks that the file holds exactly this text);
- ``hcvstr params PRESET`` (:func:`preset_parameters`) and the table of the presets' own
  defaults (:func:`preset_docs`, ``hcvstr params --presets``).

"Reads" means: under some wiring of that preset (intact, or some lesion) a change of the value
changes what the rat does or records. ``tests/test_readers.py`` checks the table against the
model's behaviour for every preset and parameter: changing a value where the table says it is
not read leaves a short run bit-identical under every lesion, and where it says it is read some
change of it changes the run under the stated condition.

This module sits on the floor of the hippocampus (it imports only :mod:`hcvstr.params` and the
rule constants of :mod:`hcvstr.dorsal_striatum`); functions that list every preset take the
presets as an argument (:data:`hcvstr.rat.PRESETS`).
"""

from __future__ import annotations

# basic
import dataclasses
from collections.abc import Mapping
from typing import Any

# hcvstr
from .dorsal_striatum import RULE_EXPECTED
from .params import AREAS, AgentParams, RewardParams, effective_params

__all__ = ["condition", "reads", "allowed", "why_unread", "readers", "readers_text", "unread",
           "unread_message",
           "parameter_docs", "preset_docs", "preset_parameters"]

_FIELDS = {f.name: f for f in dataclasses.fields(AgentParams)}

#: The condition under which a preset reads a parameter only with a lesion.
WITH_DS_LESION = "with a dorsal_striatum lesion"
WITH_VS_LESION = "with a ventral_striatum lesion"


def condition(name: str, preset) -> str | None:
    """Whether ``preset`` reads the parameter ``name``: None (never), ``""`` (always) or when.

    Parameters
    ----------
    name : str
        An :class:`~hcvstr.params.AgentParams` field.
    preset : hcvstr.rat.Preset
        The preset (its ``sweeps``, ``plans``, ``certainty_gates``, ``rule`` and
        ``exploration_bonus``).

    Returns
    -------
    str or None
        ``""`` when the preset reads it intact, a condition such as ``"with a dorsal_striatum
        lesion"`` when only then, None when under no wiring.
    """
    how = _FIELDS[name].metadata["read_by"]
    model_news = preset.sweeps or preset.plans
    answer = {
        "every": True,
        "sweep": preset.sweeps,
        "gate": preset.certainty_gates,
        "replay": preset.plans,
        "replay-no-bonus": preset.plans and not preset.exploration_bonus,
        "bonus": preset.exploration_bonus,
        "model-news": model_news,
        "model": True if model_news or preset.rule == RULE_EXPECTED else WITH_DS_LESION,
        "sweep-vstr-lesion": WITH_VS_LESION if preset.sweeps else False,
    }[how]
    if answer is True:
        return ""
    return answer or None


def reads(name: str, preset, params: AgentParams | None = None) -> bool:
    """Whether ``preset`` reads parameter ``name`` under some wiring (see :func:`condition`).

    With ``params``, also whether the other parameters let it be read (the ``read_when`` of
    its metadata: ``sweep_branch_end`` only counts with ``sweep_value = "q-sum"``).
    """
    return condition(name, preset) is not None and (params is None or allowed(name, params))


def allowed(name: str, params: AgentParams) -> bool:
    """Whether ``params`` meet the ``read_when`` of parameter ``name`` (True without one)."""
    return all(getattr(params, k) == v
               for k, v in _FIELDS[name].metadata.get("read_when", {}).items())


def _when_text(name: str) -> str:
    """``'sweep_value = "q-sum"'``: the ``read_when`` of a parameter, as TOML."""
    return " and ".join(f"{k} = {_fmt(v)}"
                        for k, v in _FIELDS[name].metadata.get("read_when", {}).items())


def why_unread(name: str, preset, preset_name: str, params: AgentParams) -> str | None:
    """None when ``preset`` with ``params`` reads ``name``; else why not, as a phrase.

    ``"by preset sarsa"``, or ``'with sweep_value = "lookahead"'`` (a ``read_when`` not met).
    """
    if condition(name, preset) is None:
        return f"by preset {preset_name}"
    if not allowed(name, params):
        when = _FIELDS[name].metadata["read_when"]
        return "with " + " and ".join(f"{k} = {_fmt(getattr(params, k))}" for k in when)
    return None


def readers(name: str, presets: Mapping[str, Any]) -> dict[str, str]:
    """The presets (of ``presets``, by name) that read ``name``, each with its condition."""
    out = {}
    for key, preset in presets.items():
        cond = condition(name, preset)
        if cond is not None:
            out[key] = cond
    return out


def readers_text(name: str, presets: Mapping[str, Any]) -> str:
    """``"dyna-q, vte-dyna-q (with a ventral_striatum lesion)"`` or ``"every preset"``."""
    found = readers(name, presets)
    if len(found) == len(presets) and not any(found.values()):
        text = "every preset"
    elif not found:
        text = "no preset"
    else:
        text = ", ".join(f"{k} ({c})" if c else k for k, c in found.items())
    when = _when_text(name)
    return f"{text}; only with {when}" if when else text


def unread(preset, params: AgentParams | Mapping[str, Any]) -> list[str]:
    """The parameters set in ``params`` that ``preset`` never reads.

    Parameters
    ----------
    preset : hcvstr.rat.Preset
    params : AgentParams or mapping
        A mapping's keys count as set (a protocol's table, as written); an
        :class:`~hcvstr.params.AgentParams` counts the fields that differ from their defaults.
    """
    defaults = getattr(preset, "defaults", {})
    if isinstance(params, AgentParams):
        names = [n for n, f in _FIELDS.items() if getattr(params, n) != f.default]
        given: Any = params
    else:
        names = [n for n in params if n in _FIELDS]
        given = {n: params[n] for n in names}
    effective = effective_params(given, defaults)     # a read_when may hold by the preset's
    return [n for n in names if not reads(n, preset, effective)]


def _fmt(value: Any) -> str:
    """A value as TOML writes it."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return f'"{value}"'
    return repr(value)


def unread_message(name: str, value: Any, preset_name: str, presets: Mapping[str, Any],
                   params: AgentParams | None = None) -> str:
    """The warning for ``Rat(world, preset, params)``: one line, the parameter and the preset.

    ``"volatility_tau: not read by preset sarsa, so volatility_tau = 50.0 has no effect (read
    by dyna-q, ...)"``, the same words as a protocol's warning; ``params`` (the rat's) tell a
    ``read_when`` that is not met (``'not read with sweep_value = "lookahead"'``).
    """
    why = why_unread(name, presets[preset_name], preset_name, params or AgentParams())
    return (f"{name}: not read {why or f'by preset {preset_name}'}, so {name} = "
            f"{_fmt(value)} has no effect (read by {readers_text(name, presets)})")


def preset_parameters(preset, params: AgentParams | None = None) -> list[dict[str, str]]:
    """One row per parameter for ``hcvstr params PRESET``: name, value, area, read or not.

    ``value`` is what the preset runs with: ``params`` (default: no user values, so the
    preset's own defaults over :class:`~hcvstr.params.AgentParams`'); ``preset_default`` is
    ``"yes"`` when that value is the preset's own default (:attr:`hcvstr.rat.Preset.defaults`).
    ``read`` is ``"yes"``, ``"no"``, ``'no with sweep_value = "lookahead"'`` (another setting
    keeps it unread) or the condition under which it is read (e.g. ``"with a dorsal_striatum
    lesion"``).
    """
    defaults = getattr(preset, "defaults", {})
    params = effective_params(None, defaults) if params is None else params
    rows = []
    for area in AREAS:
        for cls in (AgentParams, RewardParams):
            for f in dataclasses.fields(cls):
                if f.metadata["area"] != area:
                    continue
                if cls is AgentParams:
                    cond = condition(f.name, preset)
                    read = "no" if cond is None else (cond or "yes")
                    if cond is not None and not allowed(f.name, params):
                        read = "no " + why_unread(f.name, preset, "", params)
                    value = getattr(params, f.name)
                    own = f.name in defaults and defaults[f.name] == value
                else:
                    read, value, own = "yes", f.default, False
                rows.append(dict(name=f.name, value=_fmt(value) if value is not None
                                 else "unset", area=area, read=read,
                                 preset_default="yes" if own else "no"))
    return rows


def _cell(value: Any) -> str:
    """A value in a markdown cell: TOML form, ``unset`` for None."""
    return "unset" if value is None else _fmt(value)


def preset_docs(presets: Mapping[str, Any]) -> str:
    """The table of ``docs/model.md`` of each preset's own defaults, from the presets' data.

    One row per parameter that some preset sets by default (:attr:`hcvstr.rat.Preset.defaults`)
    to a value other than the :class:`~hcvstr.params.AgentParams` default, one column per
    preset: the value the preset runs with when the user gives none (bold), ``·`` where that is
    the :class:`~hcvstr.params.AgentParams` default, ``–`` where the preset never reads the
    parameter. ``hcvstr params --presets`` prints it; ``tests/test_docs.py`` checks that
    ``docs/model.md`` holds exactly this text between its ``presets:begin`` and ``presets:end``
    markers.
    """
    names = [n for n in _FIELDS if any(n in getattr(p, "defaults", {}) for p in presets.values())]
    out = ["| parameter | `AgentParams` default | " + " | ".join(f"`{k}`" for k in presets) + " |",
           "|---|---|" + "---|" * len(presets)]
    for name in names:
        cells = [name, _cell(_FIELDS[name].default)]     # (`name` is the parameter tables' row)
        for preset in presets.values():
            own = getattr(preset, "defaults", {})
            if condition(name, preset) is None:
                cells.append("–")
            elif name in own and own[name] != _FIELDS[name].default:
                cells.append(f"**{_cell(own[name])}**")
            else:
                cells.append("·")
        if not any(c.startswith("**") for c in cells):
            continue                     # a preset default equal to AgentParams': no news
        out.append("| " + " | ".join(c.replace("|", "\\|") for c in cells) + " |")
    return "\n".join(out) + "\n"


def _default_text(f: dataclasses.Field) -> str:
    """The default as the docs show it: TOML form, "unset", and the literal reading if any."""
    text = "unset" if f.default is None else _fmt(f.default)
    if "literal" in f.metadata and f.metadata["literal"] != f.default:
        lit = f.metadata["literal"]
        text += f" (literal: {'unset' if lit is None else _fmt(lit)})"
    return text


def parameter_docs(presets: Mapping[str, Any]) -> str:
    """The parameter tables of ``docs/model.md``, grouped by the brain area that reads them.

    Generated from the metadata of :class:`~hcvstr.params.AgentParams` and
    :class:`~hcvstr.params.RewardParams`; ``tests/test_docs.py`` checks that ``docs/model.md``
    holds exactly this text between its ``parameters:begin`` and ``parameters:end`` markers
    (``python -m hcvstr params --markdown`` prints it).
    """
    out = []
    for area, what in AREAS.items():
        rows = [(cls, f) for cls in (AgentParams, RewardParams)
                for f in dataclasses.fields(cls) if f.metadata["area"] == area]
        if not rows:
            continue
        out.append(f"### {area[0].upper()}{area[1:]} — {what}")
        out.append("")
        out.append("| name | symbol | default | units | read by | meaning |")
        out.append("|---|---|---|---|---|---|")
        for cls, f in rows:
            m = f.metadata
            who = readers_text(f.name, presets) if cls is AgentParams else "every preset"
            doc = m["doc"] + (f" [{m['note']}]" if m["note"] else "")
            cells = [f"`{f.name}`", m["symbol"], _default_text(f), m["units"], who, doc]
            out.append("| " + " | ".join(c.replace("|", "\\|") for c in cells) + " |")
        out.append("")
    return "\n".join(out)
