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

