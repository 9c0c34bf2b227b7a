"""The Gymnasium environment is registered by `import hcvstr` without importing gymnasium; the
rgb_array rendering; the one-line note that the first run compiles the model."""

import os
import subprocess
import sys

import numpy as np
from _shared import ROOT

from hcvstr import cohort


def _python(code: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True,
                          text=True, timeout=120, env={**os.environ, "PYTHONPATH": str(ROOT)})


def test_import_hcvstr_registers_the_env_without_importing_gymnasium():
    r = _python("import sys, hcvstr\n"
                "assert 'gymnasium' not in sys.modules, 'gymnasium imported eagerly'\n"
                "import gymnasium\n"
                "env = gymnasium.make('hcvstr/GridMaze-v0', max_steps=5)\n"
                "print(env.reset(seed=0)[0])")
    assert r.returncode == 0 and r.stdout.strip() == "7", r.stderr
    r = _python("import gymnasium, hcvstr\n"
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


def test_a_cold_cache_is_detected_and_announced_once(tmp_path, monkeypatch, mini, capsys):
    from hcvstr.cli import main

    cache = tmp_path / "pycache"
    cache.mkdir()
    monkeypatch.setattr(cohort, "_cache_dirs", lambda: [cache])
    assert cohort.compiled_code_is_cold()
    assert main(["run", str(mini), "-o", str(tmp_path / "a.nc")]) == 0
    assert capsys.readouterr().err.count("compiling the model (about a minute, once") == 1
    assert main(["run", str(mini), "-o", str(tmp_path / "b.nc"), "--quiet"]) == 0
    assert "compiling" not in capsys.readouterr().err
    (cache / "rat.run_block-409.py311.nbi").write_text("")
    assert not cohort.compiled_code_is_cold()
    assert main(["run", str(mini), "-o", str(tmp_path / "c.nc")]) == 0
    assert "compiling" not in capsys.readouterr().err
