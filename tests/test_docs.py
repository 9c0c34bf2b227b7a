"""Documentation stays true: docstring examples run, and docs/model.md lists every parameter."""

import dataclasses
import doctest
import importlib
from pathlib import Path

import pytest
from _shared import DOCS

from hcvstr.params import AREAS, READ_BY, AgentParams, RewardParams
from hcvstr.rat import PRESETS
from hcvstr.readers import parameter_docs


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


def test_model_doc_lists_every_preset():
    text = (DOCS / "model.md").read_text()
    for name in PRESETS:
        assert f"| `{name}` |" in text


def test_compiled_code_cache_is_purged_when_a_brain_area_changes(tmp_path, monkeypatch):
    """numba keys a cache on one file; the loop inlines helpers of every area module."""
    import shutil

    import hcvstr

    pkg = tmp_path / "hcvstr"
    shutil.copytree(Path(hcvstr.__file__).parent, pkg,
                    ignore=shutil.ignore_patterns("*.nbi", "*.nbc", "*.sha256"))
    cache = pkg / "__pycache__"
    cache.mkdir(exist_ok=True)
    monkeypatch.setattr(hcvstr, "__file__", str(pkg / "__init__.py"))
    hcvstr._purge_stale_compiled_code()                    # writes the stamp
    (cache / "rat.run_block-1.py311.nbi").write_text("x")
    hcvstr._purge_stale_compiled_code()                    # unchanged sources: kept
    assert (cache / "rat.run_block-1.py311.nbi").exists()
    src = pkg / "ventral_striatum.py"
    src.write_text(src.read_text() + "\n# edited\n")
    hcvstr._purge_stale_compiled_code()                    # an inlined helper changed: purged
    assert not (cache / "rat.run_block-1.py311.nbi").exists()


@pytest.mark.parametrize("cls", [AgentParams, RewardParams])
def test_parameter_docstrings_are_the_metadata(cls):
    """help(AgentParams) documents each field once, from the same metadata as docs/model.md."""
    doc = cls.__doc__
    assert doc.count("    Parameters\n    ----------\n") == 1
    for f in dataclasses.fields(cls):
        assert doc.count(f"\n    {f.name} : ") == 1, f.name
