"""Documentation stays true: docstring examples run, and docs/model.md lists every parameter."""

import dataclasses
import doctest
import importlib

import pytest
from _shared import DOCS

from hcvstr.params import AREAS, READ_BY, AgentParams, RewardParams
from hcvstr.rat import PRESETS
from hcvstr.readers import parameter_docs, preset_docs


@pytest.mark.parametrize("module", ["hcvstr.params", "hcvstr.worlds", "hcvstr.dorsal_striatum",
                                    "hcvstr.rat"])
def test_docstring_examples(module):
    result = doctest.testmod(importlib.import_module(module), optionflags=doctest.ELLIPSIS)
    assert result.attempted > 0 and result.failed == 0


@pytest.mark.parametrize("cls", [AgentParams, RewardParams])
def test_model_doc_lists_every_parameter(cls):
    text = (DOCS / "model.md").read_text()
    for f in dataclasses.fields(cls):
        assert text.count(f"| `{f.name}` |") == 1, f"docs/model.md: one row for {f.name}"


def test_model_doc_parameters_are_generated_from_the_metadata():
    """The parameter tables are the metadata's, so doc and code cannot drift apart."""
    text = (DOCS / "model.md").read_text()
    begin, end = "<!-- parameters:begin -->\n", "<!-- parameters:end -->"
    assert text.count(begin) == 1 and text.count(end) == 1
    written = text[text.index(begin) + len(begin):text.index(end)]
    assert written == parameter_docs(PRESETS), \
        "docs/model.md: regenerate the parameter tables with `hcvstr params --markdown`"
    for f in dataclasses.fields(AgentParams):      # every field grouped by its reading area
        assert f.metadata["area"] in AREAS and f.metadata["read_by"] in READ_BY


def test_model_doc_preset_defaults_are_generated_from_the_presets():
    """The table of each preset's own defaults is the presets' data (hcvstr params --presets)."""
    text = (DOCS / "model.md").read_text()
    begin, end = "<!-- presets:begin -->\n", "<!-- presets:end -->"
    assert text.count(begin) == 1 and text.count(end) == 1
    written = text[text.index(begin) + len(begin):text.index(end)]
    assert written == preset_docs(PRESETS), \
        "docs/model.md: regenerate the presets' defaults with `hcvstr params --presets`"
    assert "| model_memory | 0 | · | · | **1** | **1** |" in written


def test_model_doc_lists_every_preset():
    text = (DOCS / "model.md").read_text()
    for name in PRESETS:
        assert f"| `{name}` |" in text


def test_ci_runs_exactly_the_readmes_test_command(root):
    """CI calls the README's command; both record the slowest tests (--durations)."""
    import re

    readme = (root / "README.md").read_text()
    m = re.search(r'pip install -e "\.\[(test[a-z,]*)\]" && (python -m pytest[^#\n]*?)\s*(#|\n)',
                  readme)
    assert m, "README.md: no `pip install -e \".[test,...]\" && python -m pytest ...` line"
    extras, command = m.group(1), m.group(2).strip()
    ci = [line.strip() for line in (root / ".ci" / "run").read_text().splitlines()
          if line.strip().startswith("python -m pytest")]
    assert ci == [command], (ci, command)
    assert "--durations=15" in command
    ci_text = (root / ".ci" / "run").read_text()
    assert "-m venv" in ci_text and "ruff check ." in ci_text
    assert f'-e ".[{extras}]"' in ci_text, "CI installs the README's extras"


@pytest.mark.parametrize("cls", [AgentParams, RewardParams])
def test_parameter_docstrings_are_the_metadata(cls):
    """help(AgentParams) documents each field once, from the same metadata as docs/model.md."""
    doc = cls.__doc__
    assert doc.count("    Parameters\n    ----------\n") == 1
    for f in dataclasses.fields(cls):
        assert doc.count(f"\n    {f.name} : ") == 1, f.name
