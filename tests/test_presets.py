"""A preset's own defaults: the one rule (given < preset < AgentParams), and the printed model.

``hcvstr.params.effective_params``: the value the user gave wins (a mapping's key, a protocol's
``[agent]`` or group key, a keyword of ``AgentParams(...)``, also when it equals a default),
then the preset's own default, then the ``AgentParams`` default.
"""

from __future__ import annotations

import dataclasses
import warnings

import numpy as np
import pytest

from hcvstr import GridWorld, Rat
from hcvstr.cohort import run_protocol
from hcvstr.params import AgentParams, ConfigError, effective_params
from hcvstr.protocol import load_protocol, parse_protocol
from hcvstr.rat import PRESETS, Preset
from hcvstr.readers import condition

FIELDS = [f.name for f in dataclasses.fields(AgentParams)]
OLD_DYNA = {"model_memory": 0, "replay_backup": "full", "replay_alpha": 1.0,
            "volatility_tau": 100.0}


@pytest.mark.parametrize("preset", list(PRESETS))
def test_a_preset_has_defaults_only_for_parameters_it_reads(preset):
    for name in PRESETS[preset].defaults:
        assert condition(name, PRESETS[preset]) is not None, (preset, name)


def test_textbook_presets_defaults():
    for name in ("dyna-q", "dyna-q-plus"):
        p = PRESETS[name].params()
        assert (p.model_memory, p.replay_backup, p.replay_alpha, p.volatility_tau) == \
            (1, "sample", None, 0.0)
        assert p.alpha == AgentParams().alpha and p.n_plan == AgentParams().n_plan
    for name in ("sarsa", "q-learning", "vte-dyna-q", "vte-no-certainty", "no-sweep"):
        assert dict(PRESETS[name].defaults) == {}
        assert PRESETS[name].params() == AgentParams()      # today's values, unchanged


def test_the_given_value_wins_then_the_preset_then_agentparams():
    dyna = PRESETS["dyna-q"]
    assert AgentParams().given == frozenset()
    assert AgentParams(alpha=0.1).given == {"alpha"}
    # a keyword wins, also at the AgentParams default
    p = dyna.params(AgentParams(replay_backup="full", alpha=0.2))
    assert (p.replay_backup, p.alpha, p.model_memory) == ("full", 0.2, 1)
    # a mapping's keys win the same way
    p = dyna.params({"replay_alpha": 1.0})
    assert (p.replay_alpha, p.replay_backup) == (1.0, "sample")
    assert dyna.params(OLD_DYNA) == AgentParams()          # the old dyna-q, by its keys
    # dataclasses.replace passes every field: its copy stands for itself
    assert dyna.params(dataclasses.replace(AgentParams(), n_plan=5)) == AgentParams(n_plan=5)
    # resolving again changes nothing; another preset's defaults do not leak in
    once = dyna.params({"alpha": 0.3})
    assert dyna.params(once) == once
    assert effective_params({"alpha": 0.3}, {}) == AgentParams(alpha=0.3)
    with pytest.raises(ConfigError, match="replay_alpha: expected"):
        dyna.params({"replay_alpha": 2.0}, source="m.toml")
    with pytest.raises(ConfigError, match="preset broken: defaults.model_memory: expected"):
        Preset("broken", 0, False, False, True, "per-step", "", defaults={"model_memory": -1})


def test_a_rat_and_a_protocol_resolve_alike():
    world = GridWorld("#######\n#A...B#\n###C###\n###.###\n###S###\n#######")
    for given in (None, {}, {"alpha": 0.2}, AgentParams(alpha=0.2), OLD_DYNA):
        rat = Rat(world, "dyna-q", given, rng=np.random.default_rng(0))
        assert rat.params == PRESETS["dyna-q"].params(given)
    text = load_protocol("huang2024_static").text
    protocol = parse_protocol(text.replace('agent = { algorithm = "dyna-q" }',
                                           'agent = { algorithm = "dyna-q", model_memory = 0 }'),
                              source="static.toml")
    groups = {g.name: g.params for g in protocol.groups}
    assert groups["dyna-q"].model_memory == 0 and groups["dyna-q"].replay_backup == "sample"
    assert groups["sarsa"] == AgentParams()


def test_the_old_dyna_q_is_its_explicit_keys():
    """The earlier dyna-q (count model, full backups at α_r = 1) is the keys written out:
    bit-identical to a rat given every AgentParams default."""
    world = GridWorld("#######\n#A...B#\n###C###\n###.###\n###S###\n#######",
                      rewards={"max_steps": 100})
    runs = []
    for given in (OLD_DYNA, dataclasses.replace(AgentParams())):
        rat = Rat(world, "dyna-q", given, rng=np.random.default_rng(4))
        runs.append(rat.train(15, goal="A").episodes["steps"].tolist())
    textbook = Rat(world, "dyna-q", rng=np.random.default_rng(4)).train(15, goal="A")
    assert runs[0] == runs[1]
    assert runs[0] != textbook.episodes["steps"].tolist()


def test_the_printed_preset_is_every_literal_reading():
    printed = PRESETS["vte-dyna-q-printed"]
    got, literal = printed.params(), AgentParams.paper_literal()
    for name in FIELDS:
        if condition(name, printed) is not None:
            assert getattr(got, name) == getattr(literal, name), name
    assert got == literal                      # kappa (unread) is the same default in both
    mech = ("rule", "sweeps", "certainty_gates", "plans", "cadence", "exploration_bonus")
    assert [getattr(printed, k) for k in mech] == \
        [getattr(PRESETS["vte-dyna-q"], k) for k in mech]
    # its literal values are read, so a rat given them warns of nothing
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        Rat(GridWorld("#####\n#S.A#\n#####"), "vte-dyna-q-printed", literal,
            rng=np.random.default_rng(0))


def test_the_printed_preset_runs_on_a_shipped_protocol():
    protocol = parse_protocol(load_protocol("tmaze_sweep_vs_nosweep").text,
                              source="tmaze_sweep_vs_nosweep.toml",
                              overrides={"agent": {"algorithm": "vte-dyna-q-printed"}})
    protocol = protocol.shortened(subjects=2, episodes_scale=0.2)
    printed = [g for g in protocol.groups if g.algorithm == "vte-dyna-q-printed"]
    assert printed and all(g.params == AgentParams.paper_literal() for g in printed)
    ds = run_protocol(protocol)
    rows = ds["algorithm"].values == "vte-dyna-q-printed"
    assert rows.sum() == 4              # the model's group given the preset, and its own group
    assert ds["reached_goal"].values[rows].mean() > 0.5
    assert ds["sweep_depth_mean"].values[rows].max() > 1      # it sweeps
