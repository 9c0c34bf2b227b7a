"""The Gymnasium environment is registered by `import hcvstr.gym` or the `module:id` form, and
`import hcvstr` neither imports gymnasium nor registers anything; the rgb_array rendering; the
one-line note that the first run compiles the model."""

import io
import os
import subprocess
import sys
import time

import numpy as np
import pytest
from _shared import ROOT

from hcvstr import cohort


def _python(code: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True,
                          text=True, timeout=120, env={**os.environ, "PYTHONPATH": str(ROOT)})


def test_the_env_is_registered_by_hcvstr_gym_or_the_module_prefix_not_by_import_hcvstr():
    r = _python("import sys, hcvstr\n"
                "assert 'gymnasium' not in sys.modules, 'gymnasium imported eagerly'\n"
                "import gymnasium\n"
                "assert 'hcvstr/GridMaze-v0' not in gymnasium.registry\n"
                "env = gymnasium.make('hcvstr.gym:hcvstr/GridMaze-v0', max_steps=5)\n"
                "print(env.reset(seed=0)[0])")
    assert r.returncode == 0 and r.stdout.strip() == "7", r.stderr
    r = _python("import gymnasium, hcvstr.gym\n"
                "print(gymnasium.make('hcvstr/GridMaze-v0').reset(seed=0)[0])")
    assert r.returncode == 0 and r.stdout.strip() == "7", r.stderr


def test_rgb_array_render_is_a_uint8_image():
    import gymnasium

    from hcvstr.gym import CELL_PIXELS, COLOURS, ENV_ID

    env = gymnasium.make(ENV_ID, render_mode="rgb_array", goal="B", max_steps=20)
    env.reset(seed=0)
    frame = env.render()
    assert frame.dtype == np.uint8 and frame.shape == (6 * CELL_PIXELS, 7 * CELL_PIXELS, 3)
    k = CELL_PIXELS
    assert tuple(frame[k + k // 2, 5 * k + k // 2]) == COLOURS["goal"]      # B at (5, 1)
    assert tuple(frame[4 * k + k // 2, 3 * k + k // 2]) == COLOURS["robot"]  # S at (3, 4)
    assert tuple(frame[0, 0]) == COLOURS["wall"]
    env.step(0)
    assert not np.array_equal(env.render(), frame)                          # the robot moved


def test_a_cold_cache_is_compiled_first_with_one_line_before_the_bars(tmp_path, monkeypatch,
                                                                      mini, capsys):
    from hcvstr.cli import main

    cache = tmp_path / "pycache"
    cache.mkdir()
    monkeypatch.setattr(cohort, "_cache_dirs", lambda: [cache])
    assert cohort.compiled_code_is_cold()
    assert main(["run", str(mini), "-o", str(tmp_path / "a.nc")]) == 0
    err = capsys.readouterr().err                  # not a terminal: one final line, then bars
    assert err.count("compiled the model in ") == 1 and "compiling" not in err
    assert err.index("compiled the model in ") < err.index("episodes")
    assert main(["run", str(mini), "-o", str(tmp_path / "b.nc"), "--quiet"]) == 0
    assert "compil" not in capsys.readouterr().err
    (cache / "rat.run_block-409.py311.nbi").write_text("")
    assert cohort.compiled_code_is_cold()          # a half-finished compilation: still cold
    (cache / "rat.run_block_habit-234.py311.nbi").write_text("")
    assert not cohort.compiled_code_is_cold()
    assert main(["run", str(mini), "-o", str(tmp_path / "c.nc")]) == 0
    assert "compil" not in capsys.readouterr().err


class _Terminal(io.StringIO):
    def isatty(self):
        return True


def test_on_a_terminal_the_compile_line_updates_with_the_elapsed_seconds():
    out = _Terminal()
    with cohort.compile_status(True, out):
        time.sleep(1.3)
    text = out.getvalue()
    assert f"\r{cohort.COMPILING} … 0 s" in text and f"\r{cohort.COMPILING} … 1 s" in text
    assert text.endswith(" s (once; later runs reuse the compiled code)\n")
    assert "\n" not in text[:-1]                   # one line, rewritten in place
    out = _Terminal()
    with pytest.raises(KeyboardInterrupt), cohort.compile_status(True, out):
        raise KeyboardInterrupt                   # Ctrl-C while compiling: the line is ended
    assert out.getvalue().endswith(" s\n") and "compiled the model" not in out.getvalue()
    out = _Terminal()
    with cohort.compile_status(False, out):
        pass
    assert out.getvalue() == ""


def test_compiling_first_changes_no_result(tmp_path, monkeypatch, mini):
    from hcvstr.protocol import load_protocol

    p = load_protocol(mini)
    warm = cohort.run_protocol(p)
    monkeypatch.setattr(cohort, "compiled_code_is_cold", lambda: True)
    calls = []
    monkeypatch.setattr(cohort, "warm_up", lambda protocol: calls.append(protocol))
    cohort.run_protocol(p)
    assert len(calls) == 1
    monkeypatch.undo()
    cohort.warm_up(p)                              # the real one, then the same run
    assert cohort.run_protocol(p).equals(warm)      # every variable and coordinate
