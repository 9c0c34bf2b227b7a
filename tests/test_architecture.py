"""The package's layering (docs/architecture.md): no import cycle, every module on its floor.

Imports are read with :mod:`ast` from the source files, so nothing is imported here; the heavy
import checks run ``python -c`` in a subprocess.
"""

import ast
import json
import subprocess
import sys
from pathlib import Path

import pytest
from _shared import ROOT

#: The source folders and the import names they install as (pyproject.toml, package-dir).
PACKAGES = {"hcvstr": "hcvstr", "analysis": "hcvstr.analysis", "protocols": "hcvstr.protocols"}

#: The floors, lowest first: a module imports only modules on lower floors (``analysis`` and
#: ``studies`` each count as one floor; inside them only the cycle check applies). ``hcvstr``
#: is the package itself (``hcvstr/__init__.py``, which re-exports the agent).
FLOORS = (
    ("params", "protocols", "_numba_cache", "portable_math"),
    ("worlds", "_pipeline"),
    ("dorsal_striatum", "ventral_striatum"),
    ("hippocampus", "readers"),
    ("rat",),
    ("hcvstr", "protocol", "gym"),
    ("task", "provenance", "memory"),
    ("dataset",),
    ("cohort",),
    ("analysis",),
    ("studies", "probe"),
    ("cli",),
    ("__main__",),
)

#: What a floor may not import although it is lower: the analysis reads datasets, it runs
#: nothing.
FORBIDDEN = {"analysis": ("task", "cohort")}


def _modules() -> dict[str, Path]:
    mods = {}
    for folder, package in PACKAGES.items():
        for f in sorted((ROOT / folder).rglob("*.py")):
            parts = [p for p in f.relative_to(ROOT / folder).with_suffix("").parts
                     if p != "__init__"]
            mods[".".join([package, *parts])] = f
    return mods


def _imports(name: str, path: Path, mods: dict[str, Path]) -> set[str]:
    """The hcvstr modules ``name`` imports (a ``from P import m`` of a submodule: ``P.m``)."""
    package = name.split(".") if path.name == "__init__.py" else name.split(".")[:-1]
    deps = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            deps |= {a.name for a in node.names if a.name in mods}
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package[:len(package) - node.level + 1]
                module = ".".join(base + ([node.module] if node.module else []))
            else:
                module = node.module or ""
            subs = {f"{module}.{a.name}" for a in node.names} & set(mods)
            if len(subs) < len(node.names) and module in mods:
                subs.add(module)                    # a name defined in the module itself
            deps |= subs
    deps.discard(name)
    return deps


GRAPH = {name: _imports(name, path, _modules()) for name, path in _modules().items()}


def _floor(module: str) -> tuple[int, str]:
    parts = module.split(".")
    key = "hcvstr" if parts == ["hcvstr"] else parts[1]
    for level, names in enumerate(FLOORS):
        if key in names:
            return level, key
    raise AssertionError(f"{module}: on no floor; add it to FLOORS and docs/architecture.md")


def test_the_graph_sees_the_known_imports():
    assert "hcvstr.rat" in GRAPH["hcvstr.task"]
    assert "hcvstr.analysis.stats" in GRAPH["hcvstr.analysis.findings"]   # from . import stats
    assert "hcvstr.analysis.report" in GRAPH["hcvstr.cli"]                # inside a function
    assert "hcvstr.protocols" in GRAPH and "hcvstr.studies.runner" in GRAPH


def test_no_import_cycle():
    state: dict[str, int] = {}

    def visit(node: str, stack: list[str]) -> None:
        state[node] = 1
        for dep in sorted(GRAPH[node]):
            if state.get(dep) == 1:
                cycle = stack[stack.index(dep):] + [dep] if dep in stack else [node, dep]
                raise AssertionError("import cycle: " + " -> ".join(cycle))
            if dep not in state:
                visit(dep, stack + [dep])
        state[node] = 2

    for node in sorted(GRAPH):
        if node not in state:
            visit(node, [node])


@pytest.mark.parametrize("module", sorted(GRAPH))
def test_each_module_imports_only_lower_floors(module):
    level, key = _floor(module)
    for dep in sorted(GRAPH[module]):
        dep_level, dep_key = _floor(dep)
        if dep_key == key and key in ("analysis", "studies"):
            continue                                # inside one layer package
        assert dep_level < level, (
            f"{module} (floor {level}, {key}) imports {dep} (floor {dep_level}, {dep_key}); "
            "a module imports only lower floors (docs/architecture.md)")
        assert dep_key not in FORBIDDEN.get(key, ()), f"{module} imports {dep}"


HEAVY = ("statsmodels", "seaborn", "matplotlib", "dask", "distributed")

#: Steps of the light commands, each run after the ones before it in one process.
LIGHT = {
    "help": "from hcvstr.cli import _parser; _parser().format_help()",
    "list-validate": "from hcvstr.cli import main\n"
                     "import contextlib, io\n"
                     "with contextlib.redirect_stdout(io.StringIO()):\n"
                     "    main(['list']); main(['validate', 'tmaze_reversal'])",
    "run-start": "import hcvstr.cohort, hcvstr.dataset, hcvstr.protocol, hcvstr.studies",
    "tuning": "import hcvstr.studies.tuning",
    "info's anomalies": "import hcvstr.analysis, hcvstr.analysis.anomalies",
    "analysis (must be heavy)": "import hcvstr.analysis.report",
}


@pytest.fixture(scope="module")
def heavy_after():
    """The heavy packages loaded after each step of :data:`LIGHT` (one subprocess)."""
    probe = ["import json, sys", "out = {}"]
    for name, code in LIGHT.items():
        probe += [code, f"out[{name!r}] = sorted({{m.split('.')[0] for m in sys.modules}}"
                        f" & {set(HEAVY)!r})"]
    probe.append("print(json.dumps(out))")
    r = subprocess.run([sys.executable, "-c", "\n".join(probe)], capture_output=True,
                       text=True, timeout=120, cwd=ROOT)
    assert r.returncode == 0, r.stderr[-2000:]
    return json.loads(r.stdout.strip().splitlines()[-1])


@pytest.mark.parametrize("step", [s for s in LIGHT if "heavy" not in s])
def test_light_commands_do_not_import_the_analysis_stack(heavy_after, step):
    assert not heavy_after[step], (f"{step}: imported {heavy_after[step]}; import them inside "
                                   "the command that needs them")


def test_the_probe_sees_heavy_imports(heavy_after):
    assert {"statsmodels", "matplotlib"} <= set(heavy_after["analysis (must be heavy)"])
