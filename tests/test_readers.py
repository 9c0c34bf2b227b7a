"""The table of which preset reads which parameter (hcvstr.readers) matches the model.

For every preset and every AgentParams field the table (the fields' ``read_by`` and
``read_when`` metadata) says "never read", "read" or "read only with a lesion". These tests run
a short, varied run (a moving obstacle, a goal that moves, two recorded episodes; intact and
with each striatal lesion) with the parameter changed: where the table says unread, every
change leaves every output bit-identical under every lesion; where it says read, some change
changes the run under the stated condition. So the warnings built on the table neither miss a
dead value nor cry wolf. (About 1500 short runs: marked slow.)
"""

from __future__ import annotations

import dataclasses
import warnings

import numpy as np
import pytest

from hcvstr import GridWorld, Rat
from hcvstr.dorsal_striatum import epsilon_at
from hcvstr.hippocampus import sweep_settings
from hcvstr.params import AgentParams, UnreadParameterWarning
from hcvstr.rat import PRESETS
from hcvstr.readers import WITH_DS_LESION, WITH_VS_LESION, allowed, condition, unread

LAYOUT = """
#########
#A.....B#
#.......#
#.......#
#...S...#
#########
"""
MOVER = {"size": [1, 1], "track": [[2, 2], [6, 2]], "speed": 0.5}
LESIONS = {"": None, WITH_VS_LESION: {"ventral_striatum": True},
           WITH_DS_LESION: {"dorsal_striatum": True}}

#: Values to change each parameter to (several where one may equal a preset's own setting).
PROBES = {
    "alpha": [0.3], "gamma": [0.8], "epsilon_start": [0.2], "epsilon_final": [0.3],
    "beta": [3.0], "max_depth": [2, 0], "sweep_cert_thr": [0.6], "sweep_gamma": [0.3],
    "sweep_successor": ["sample"], "sweep_branch_end": ["stop"],
    "sweep_value": ["q-sum", "lookahead"],
    "n_plan": [3, 0], "plan_cadence": ["per-step", "per-episode", "after-goal"],
    "certainty_form": ["margin", "entropy"], "beta_scale": ["fixed", "td"],
    "td_scale_rate": [0.5], "td_scale_floor": [3.0], "sweep_terminal": ["cached", "model"],
    "volatility_tau": [3.0, 0.0], "model_memory": [1, 2], "replay_backup": ["sample", "full"],
    "replay_alpha": [0.2, None],
    "certain_choice": ["greedy", "greedy-if-paid", "scaled-epsilon", "epsilon-greedy"],
    "vstr_lesion": ["stop-rule", "evaluation"], "vte_measure": ["sweep"],
    "kappa": [0.1, 0.0], "replay_order": ["prioritised", "uniform"],
    "replay_nearness": ["discounted", "none"], "priority_threshold": [5.0, 0.0],
}
FIELDS = [f.name for f in dataclasses.fields(AgentParams)]
_RUNS: dict = {}


def _run(preset: str, params: AgentParams, lesion: str) -> list:
    """Every output of a short run, as a list of arrays (sweep branches: None if never swept)."""
    key = (preset, params, lesion)
    if key in _RUNS:
        return _RUNS[key]
    world = GridWorld(LAYOUT, rewards={"max_steps": 80}, movers=[MOVER])
    rat = Rat(world, preset, params, LESIONS[lesion], rng=np.random.default_rng(3),
              warn_unread=False)
    n = 20
    eps = [epsilon_at(k, n, params.epsilon_start, params.epsilon_final) for k in range(n)]
    # goal A, then goal B in single-choice trials (A ends them unrewarded): terminal outcomes
    # of two values, so the model's beliefs and the cached values part
    h = rat.run(["A"] * 10 + ["B"] * 10, epsilons=eps, terminals=[()] * 10 + [("A",)] * 10,
                record=[0, 15])
    out = [*h.episodes.values(), np.array(h.choices, dtype=object), *h.events.values(),
           rat.Q, rat.V]
    for k in sorted(h.traces):
        for name, v in sorted(h.traces[k].items()):
            out.append(None if name == "branch_states" and np.all(v == -1) else v)
    _RUNS[key] = out
    return out


def _same(a: list, b: list) -> bool:
    return len(a) == len(b) and all(
        (x is None and y is None) or (x is not None and y is not None and x.shape == y.shape
                                      and np.array_equal(x, y, equal_nan=x.dtype != object))
        for x, y in zip(a, b, strict=True))


def test_every_parameter_has_probes():
    assert set(PROBES) == set(FIELDS), "give a new parameter its probe values here"


@pytest.mark.slow
@pytest.mark.parametrize("preset", list(PRESETS))
@pytest.mark.parametrize("name", FIELDS)
def test_table_matches_behaviour(preset, name):
    pre = PRESETS[preset]
    cond = condition(name, pre)
    when = dataclasses.fields(AgentParams)[FIELDS.index(name)].metadata.get("read_when", {})
    # two settings of the other parameters, every field given: the preset's own defaults, and
    # AgentParams' (a preset default may leave a parameter idle, e.g. td_scale_rate under the
    # printed model's fixed β; the table says whether *some* setting of the preset reads it)
    bases = list(dict.fromkeys([pre.params(AgentParams(**when)),
                                dataclasses.replace(AgentParams(**when))]))
    for base in bases:
        changed = [dataclasses.replace(base, **{name: v}) for v in PROBES[name]]
        if cond is None:         # never read: identical under every lesion
            for lesion in LESIONS:
                ref = _run(preset, base, lesion)
                for p in changed:
                    assert _same(ref, _run(preset, p, lesion)), \
                        f"{name} = {getattr(p, name)!r} changed a {preset} run " \
                        f"({lesion or 'intact'})"
        elif cond:               # read only under `cond`: identical intact
            ref = _run(preset, base, "")
            for p in changed:
                assert _same(ref, _run(preset, p, "")), f"{preset} reads {name} intact too"
    if cond is None:
        return
    # read under `cond`: some probe changes the run there, from one of the bases
    assert any(not _same(_run(preset, base, cond), _run(preset, p, cond))
               for base in bases for p in [dataclasses.replace(base, **{name: v})
                                           for v in PROBES[name]]), \
        f"the table says {preset} reads {name} ({cond or 'intact'}), but no probe changed a run"


@pytest.mark.slow
@pytest.mark.parametrize("name", [n for n in FIELDS if dataclasses.fields(AgentParams)[
    FIELDS.index(n)].metadata.get("read_when")])
def test_read_when_not_met_leaves_runs_identical(name):
    """sweep_branch_end under sweep_value = "lookahead", td_scale_floor with a fixed β."""
    unmet = {k: next(v for v in PROBES[k] + [AgentParams().__getattribute__(k)] if v != want)
             for k, want in dataclasses.fields(AgentParams)[FIELDS.index(name)]
             .metadata["read_when"].items()}
    for preset in PRESETS:
        for base in {PRESETS[preset].params(AgentParams(**unmet)),
                     dataclasses.replace(AgentParams(**unmet))}:
            assert not allowed(name, base)
            for lesion in LESIONS:
                ref = _run(preset, base, lesion)
                for v in PROBES[name]:
                    assert _same(ref, _run(preset, dataclasses.replace(base, **{name: v}),
                                           lesion))


def test_lone_sweep_reads_the_rats_settings():
    """Hippocampus.sweep has no defaults of its own: its Settings are the sweeping rat's."""
    world = GridWorld(LAYOUT)
    read = ("mode", "absorbing", "lookahead", "max_depth", "depth_gamma", "sweep_cert_thr",
            "gate", "vstr_on", "cert_form", "terminal_model", "vol_tau", "volatile")
    for params in (AgentParams(), AgentParams.paper_literal(),
                   AgentParams(sweep_successor="sample", sweep_gamma=0.5, max_depth=3)):
        for preset in ("vte-dyna-q", "vte-no-certainty"):
            for lesion in (None, {"ventral_striatum": True}):
                rat = Rat(world, preset, params, lesion, rng=np.random.default_rng(0),
                          warn_unread=False)
                st = rat._settings()
                lone = sweep_settings(params, beta=params.beta, gate=rat.gate,
                                      vstr_on=rat.vstr_on)
                assert {k: getattr(lone, k) for k in read} == {k: getattr(st, k) for k in read}


def test_rat_warns_for_a_parameter_its_preset_never_reads():
    world = GridWorld(LAYOUT)
    with pytest.warns(UnreadParameterWarning) as got:
        Rat(world, "sarsa", {"volatility_tau": 50.0}, rng=np.random.default_rng(0))
    assert [str(w.message) for w in got] == [
        "volatility_tau: not read by preset sarsa, so volatility_tau = 50.0 has no effect "
        "(read by dyna-q, dyna-q-plus, vte-dyna-q, vte-dyna-q-printed, vte-no-certainty, "
        "no-sweep, gated-no-sweep, gated-dyna-q)"]
    with pytest.warns(UnreadParameterWarning, match="^kappa: not read by preset dyna-q,"):
        Rat(world, "dyna-q", AgentParams(kappa=0.01), rng=np.random.default_rng(0))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        Rat(world, "dyna-q-plus", AgentParams(kappa=0.01), rng=np.random.default_rng(0))
        Rat(world, "sarsa", AgentParams(kappa=0.01), rng=np.random.default_rng(0),
            warn_unread=False)
    assert unread(PRESETS["vte-dyna-q"], {"sweep_branch_end": "stop"}) == ["sweep_branch_end"]
    assert unread(PRESETS["vte-dyna-q"], {"sweep_branch_end": "stop",
                                          "sweep_value": "q-sum"}) == []
