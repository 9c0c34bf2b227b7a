"""Documentation stays true: docstring examples run, and docs/model.md lists every parameter."""

import dataclasses
import doctest
import importlib

import pytest
from _shared import DOCS

from hcvstr.params import AgentParams, RewardParams
from hcvstr.rat import PRESETS


@pytest.mark.parametrize("module", ["hcvstr.params", "hcvstr.worlds", "hcvstr.dorsal_striatum",
                                    "hcvstr.rat"])
def test_docstring_examples(module):
    result = doctest.testmod(importlib.import_module(module), optionflags=doctest.ELLIPSIS)
    assert result.attempted > 0 and result.failed == 0


@pytest.mark.parametrize("cls", [AgentParams, RewardParams])
def test_model_doc_lists_every_parameter(cls):
    text = (DOCS / "model.md").read_text()
    for f in dataclasses.fields(cls):
        assert f"| `{f.name}` |" in text, f"docs/model.md has no row for {f.name}"


def test_model_doc_lists_every_preset():
    text = (DOCS / "model.md").read_text()
    for name in PRESETS:
        assert f"| `{name}` |" in text


def test_ci_runs_exactly_the_readmes_test_command(root):
    """CI calls the README's command; both record the slowest tests (--durations)."""
    import re

    readme = (root / "README.md").read_text()
    m = re.search(r'pip install -e "\.\[test\]" && (python -m pytest[^#\n]*?)\s*(#|\n)', readme)
    assert m, "README.md: no `pip install -e \".[test]\" && python -m pytest ...` line"
    command = m.group(1).strip()
    ci = [line.strip() for line in (root / ".ci" / "run").read_text().splitlines()
          if line.strip().startswith("python -m pytest")]
    assert ci == [command], (ci, command)
    assert "--durations=15" in command
    ci_text = (root / ".ci" / "run").read_text()
    assert "-m venv" in ci_text and "ruff check ." in ci_text
