"""Documentation stays true: docstring examples run, and docs/model.md lists every parameter."""

import dataclasses
import doctest
import importlib
from pathlib import Path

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
