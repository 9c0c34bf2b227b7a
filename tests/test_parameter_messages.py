"""Parameters that say what they do: a key in the wrong table says where it belongs, a removed
parameter says so, and a parameter that the chosen preset never reads is a one-line warning
(an error, exit 2, with ``--strict``)."""

from __future__ import annotations

import warnings

import pytest
from _shared import MINI

from hcvstr import ConfigError
from hcvstr.cli import main
from hcvstr.params import REMOVED, UnreadParameterWarning
from hcvstr.protocol import (
    _AGENT_KEYS,
    _COHORT_KEYS,
    _GRID_KEYS,
    _GROUP_KEYS,
    _LESION_KEYS,
    _MAZE_KEYS,
    _MOVER_KEYS,
    _PHASE_KEYS,
    _PROTOCOL_KEYS,
    _RECORD_KEYS,
    _SWITCH_KEYS,
    KEY_HOMES,
    parse_protocol,
    shipped_protocols,
)

SARSA = MINI.replace('algorithm = "vte-dyna-q"', 'algorithm = "sarsa"')
READERS = ("dyna-q, dyna-q-plus, vte-dyna-q, vte-dyna-q-printed, vte-no-certainty, no-sweep, "
           "gated-no-sweep, gated-dyna-q")


def _error(text: str) -> str:
    with pytest.raises(ConfigError) as err:
        parse_protocol(text, source="m.toml")
    assert "\n" not in str(err.value)
    return str(err.value)


WRONG_TABLE = [  # (old, new, message)
    ("alpha = 0.1", "alpha = 0.1\nmoves = 4",
     "m.toml:17: agent.moves: moves is a [maze] key, not an [agent] key (e.g. [maze] moves = 4)"),
    ("max_steps = 50", "max_steps = 50\nmax_depth = 4",
     "m.toml:13: maze.max_depth: max_depth is an [agent] key, not a [maze] key "
     "(e.g. [agent] max_depth = 8)"),
    ('name = "sham"', 'name = "sham"\nmax_depth = 4',
     "m.toml:25: groups[0].max_depth: max_depth is an [agent] key, not a [[groups]] key "
     "(e.g. [agent] max_depth = 8, or for this group alone agent = { max_depth = 8 })"),
    ("lesion = { hippocampus = 1.0 }", "hippocampus = 1.0",
     "m.toml:28: groups[1].hippocampus: hippocampus is a key of a group's lesion table, not a "
     "[[groups]] key (e.g. lesion = { hippocampus = 1.0 })"),
    ('goal = "A"', 'goal = "A"\nevery = 5',
     "m.toml:22: phases[0].every: every is a key of a phase's switch table, not a [[phases]] key "
     "(e.g. [[phases]] switch = { every = 20 })"),
    ("seed = 7", "seed = 7\nr_goal = 5.0",
     "m.toml:33: cohort.r_goal: r_goal is a [maze] key or a [[phases]] key, not a [cohort] key "
     "(e.g. [maze] r_goal = 10.0, or [[phases]] r_goal = 10.0)"),
    ("max_steps = 50", "max_steps = 50\nspeed = 0.5",
     "m.toml:13: maze.speed: speed is a [[maze.movers]] key, not a [maze] key "
     "(e.g. [[maze.movers]] speed = 0.5)"),
    ("lesion = { hippocampus = 1.0 }", "lesion = { hippocampus = 1.0, alpha = 0.2 }",
     "m.toml:28: groups[1].lesion.alpha: alpha is an [agent] key, not a key of groups[1].lesion "
     "(e.g. [agent] alpha = 0.1)"),
]


@pytest.mark.parametrize("old, new, expected", WRONG_TABLE)
def test_a_key_in_the_wrong_table_says_where_it_belongs(old, new, expected):
    assert MINI.count(old) == 1
    assert _error(MINI.replace(old, new)) == expected


def test_every_known_key_of_every_table_has_a_home():
    tables = {"[protocol]": _PROTOCOL_KEYS, "[maze]": _MAZE_KEYS, "[agent]": _AGENT_KEYS,
              "[[phases]]": _PHASE_KEYS, "[[groups]]": _GROUP_KEYS, "[[grids]]": _GRID_KEYS,
              "[cohort]": _COHORT_KEYS,
              "[record]": _RECORD_KEYS, "[[maze.movers]]": _MOVER_KEYS,
              "a phase's switch": _SWITCH_KEYS, "a group's lesion": _LESION_KEYS}
    assert {label: set(keys) for label, keys in tables.items()} == \
        {label: set(keys) for label, keys in KEY_HOMES.items()}


@pytest.mark.parametrize("label, key", [(label, key) for label, keys in KEY_HOMES.items()
                                        for key in keys])
def test_every_key_written_in_another_table_is_sent_home(label, key):
    """Written in [record] (or [cohort], for [record]'s own key): the hint names its table."""
    table = "record" if key not in _RECORD_KEYS else "cohort"
    text = MINI + f"\n[record]\n{key} = 1\n" if table == "record" else \
        MINI.replace("seed = 7\n", f"seed = 7\n{key} = 1\n")
    line = text.splitlines().index(f"{key} = 1") + 1
    message = _error(text)
    assert message.startswith(f"m.toml:{line}: {table}.{key}: {key} is ")
    assert label in message and KEY_HOMES[label][key] in message
    assert message.endswith(")")


def test_a_removed_parameter_says_it_was_removed():
    assert _error(MINI.replace("alpha = 0.1", "place_field_sigma = 2.0")) == (
        f"m.toml:16: agent.place_field_sigma: {REMOVED['place_field_sigma']}")
    with pytest.raises(ConfigError, match="place_field_sigma: removed: "):
        from hcvstr.params import AgentParams, from_mapping
        from_mapping(AgentParams, {"place_field_sigma": 1.0}, source="p")


UNREAD = ("m.toml:16: agent.volatility_tau: not read by preset sarsa, so volatility_tau = 50.0 "
          f"has no effect (read by {READERS})")
STRICT = ("m.toml:16: agent.volatility_tau: expected a parameter that is read, got "
          "volatility_tau = 50.0, which is not read by preset sarsa "
          f"(read by {READERS}); remove the key or choose a preset that reads it (--strict)")


def test_an_unread_parameter_is_a_warning_naming_it_and_the_preset():
    text = SARSA.replace("alpha = 0.1", "volatility_tau = 50.0")
    with pytest.warns(UnreadParameterWarning) as got:
        parse_protocol(text, source="m.toml")
    assert [str(w.message) for w in got] == [UNREAD]
    assert _strict(text) == STRICT


def _strict(text: str) -> str:
    with pytest.raises(ConfigError) as err:
        parse_protocol(text, source="m.toml", strict=True)
    return str(err.value)


def test_unread_in_a_group_and_in_a_shared_agent_table():
    # a group's own key: checked against its preset
    text = MINI.replace('name = "sham"', 'name = "sham"\nagent = { algorithm = "sarsa", '
                                         'kappa = 0.1 }')
    with pytest.warns(UnreadParameterWarning) as got:
        parse_protocol(text, source="m.toml")
    assert [str(w.message) for w in got] == [
        "m.toml:25: groups[0].agent.kappa: not read by preset sarsa, so kappa = 0.1 has no "
        "effect (read by dyna-q-plus)"]
    # [agent] is shared: read by one group's preset is enough, so no warning
    text = MINI.replace("alpha = 0.1", "max_depth = 4").replace(
        'name = "sham"', 'name = "sham"\nagent = { algorithm = "sarsa" }')
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        parse_protocol(text, source="m.toml")
    # ...but read by none of them: one warning naming their presets
    text = text.replace('name = "lesion"', 'name = "lesion"\nagent = { algorithm = "dyna-q" }')
    with pytest.warns(UnreadParameterWarning) as got:
        parse_protocol(text, source="m.toml")
    assert [str(w.message) for w in got] == [
        "m.toml:16: agent.max_depth: not read by presets sarsa and dyna-q, so max_depth = 4 has "
        "no effect (read by vte-dyna-q, vte-dyna-q-printed, vte-no-certainty)"]


def test_a_parameter_read_only_with_another_setting():
    text = MINI.replace("alpha = 0.1", 'sweep_branch_end = "stop"')
    with pytest.warns(UnreadParameterWarning) as got:
        parse_protocol(text, source="m.toml")
    assert [str(w.message) for w in got] == [
        'm.toml:16: agent.sweep_branch_end: not read with sweep_value = "lookahead", so '
        'sweep_branch_end = "stop" has no effect (read by vte-dyna-q, vte-dyna-q-printed, '
        'vte-no-certainty; only with sweep_value = "q-sum")']
    assert _strict(text).endswith('; remove the key or set sweep_value = "q-sum" (--strict)')
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        parse_protocol(text.replace('"stop"', '"stop"\nsweep_value = "q-sum"'), source="m.toml")


def test_cli_warns_in_one_line_and_strict_exits_2_writing_nothing(tmp_path, capsys):
    path = tmp_path / "m.toml"
    path.write_text(SARSA.replace("alpha = 0.1", "volatility_tau = 50.0"))
    assert main(["validate", str(path)]) == 0
    err = capsys.readouterr().err
    assert err == "warning: " + UNREAD.replace("m.toml", str(path)) + "\n"
    for args in (["validate", str(path), "--strict"],
                 ["run", str(path), "--strict", "-o", str(tmp_path / "o.nc"), "--quiet"]):
        assert main(args) == 2
        captured = capsys.readouterr()
        assert captured.out == "" and captured.err == STRICT.replace("m.toml", str(path)) + "\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["m.toml"]


@pytest.mark.parametrize("name", list(shipped_protocols()))
def test_shipped_protocols_set_no_unread_parameter(name, capsys):
    assert main(["validate", name, "--strict"]) == 0
    assert capsys.readouterr().err == ""


def test_params_command_lists_a_presets_values(capsys):
    assert main(["params", "sarsa"]) == 0
    out = capsys.readouterr().out
    assert "  volatility_tau     = 100.0  (not read)\n" in out
    assert "  model_memory       = 0  (read only with a dorsal_striatum lesion)\n" in out
    assert "  alpha              = 0.1\n" in out
    assert main(["params", "sarsaa"]) == 2
    assert capsys.readouterr().err == (
        "hcvstr params: PRESET: expected one of sarsa, q-learning, dyna-q, dyna-q-plus, "
        "vte-dyna-q, vte-dyna-q-printed, vte-no-certainty, no-sweep, gated-no-sweep, "
        "gated-dyna-q, got 'sarsaa' "
        "(did you mean 'sarsa'?) "
        "(e.g. hcvstr params sarsa)\n")


def test_params_command_marks_a_presets_own_defaults(capsys):
    assert main(["params", "dyna-q"]) == 0
    out = capsys.readouterr().out
    assert "  model_memory       = 1  (the preset's default; AgentParams': 0)\n" in out
    assert "  replay_alpha       = unset  (the preset's default; AgentParams': 1.0)\n" in out
    assert "  alpha              = 0.1\n" in out
    assert main(["params", "--presets"]) == 0
    assert "| replay_backup | \"full\" | – | – | **\"sample\"** |" in capsys.readouterr().out


def test_validate_marks_a_groups_preset_defaults(capsys):
    assert main(["validate", "huang2024_static"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert '    dyna-q (dyna-q): volatility_tau = 0.0 (preset), model_memory = 1 (preset), ' \
           'replay_backup = "sample" (preset), replay_alpha = unset (preset)' in lines
    assert "    sarsa (sarsa): none" in lines


def test_validate_shows_each_groups_parameters_away_from_the_defaults(capsys):
    assert main(["validate", "tolman1930_detour"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[1].startswith("  memory: one rat about ")      # the memory estimate
    assert lines[2] == "  design: 2 groups × 10 rats × 34 episodes = 680 rat-episodes"
    assert lines[3:] == [
        "  parameters that differ from the defaults (hcvstr params PRESET lists them all):",
        '    sham (vte-dyna-q): plan_cadence = "per-step", model_memory = 4',
        '    lesion (vte-dyna-q): plan_cadence = "per-step", model_memory = 4']
