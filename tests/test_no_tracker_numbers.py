"""No tracker number ("issue 9", "issue #11", "pre-issue9") in code, docs or outputs: users have
no tracker. A change says its reason, or the version since which it holds (CHANGELOG.md)."""

import re
import subprocess

import pytest
from _shared import ROOT

#: "issue 9", "Issue #11", "issue-12", "issues 9 and 11", "pre-issue9", "issue\n# 11".
TRACKER = re.compile(r"\bissues?[\s_#-]*\d", re.IGNORECASE)


def _tracked() -> list[str]:
    try:
        r = subprocess.run(["git", "ls-files", "-z"], cwd=ROOT, capture_output=True, timeout=60)
    except OSError:
        r = None
    if r is None or r.returncode != 0:
        pytest.skip("not a git checkout: the tracked files are unknown")
    return [f for f in r.stdout.decode().split("\0") if f]


#: Outputs of ``hcvstr reproduce``, regenerated from the sources (the findings' citations come
#: from analysis/findings.toml), not edited by hand.
GENERATED = "reproduction/"


def _found(names) -> list[str]:
    found = []
    for name in names:
        if re.search(r"issue\s*\d", name, re.IGNORECASE):
            found.append(f"{name}: in the file's name")
        try:
            text = (ROOT / name).read_text(encoding="utf-8")
        except (OSError, UnicodeDecodeError):     # binary (figures, .npz) or removed
            continue
        for m in TRACKER.finditer(text):
            line = text.count("\n", 0, m.start()) + 1
            found.append(f"{name}:{line}: {m.group(0)!r}")
    return found


def test_no_tracker_number_outside_tests():
    found = _found(n for n in _tracked()
                   if not n.startswith("tests/") and not n.startswith(GENERATED))
    assert not found, "tracker numbers (say the reason or the version instead):\n" + \
        "\n".join(found)


def test_no_tracker_number_in_the_committed_reproduction():
    found = _found(n for n in _tracked() if n.startswith(GENERATED))
    assert not found, "rerun hcvstr reproduce:\n" + "\n".join(found)


def test_the_pattern_sees_the_forms_used_before():
    for text in ("issue 9", "Issue #11", "issue-12", "pre-issue9", "issues 9",
                 "(hcvstr issue\n# 11)"):
        assert TRACKER.search(text), text
    for text in ("an issue", "issues of the paper", "tissue 9"):
        assert not TRACKER.search(text), text
