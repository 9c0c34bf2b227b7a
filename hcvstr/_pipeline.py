"""The numba compiler pipeline of the episode loops: numba's own, plus copy propagation.

A helper inlined into a compiled loop (``@njit(inline="always")``) receives its array arguments
as new variables, ``values = sums``. numba counts references to arrays, so every such binding
costs an atomic increment when the helper is entered and an atomic decrement when it is left;
its reference-count pruning removes the pair only when nothing branches or releases in
between, which is rarely so in a helper. In the episode loop of :mod:`hcvstr.rat`
(both its variants) these pairs (about 20 a step, more with nested helpers) took a third of
a SARSA step's time (measured with ``perf``: ``lock inc`` / ``lock dec`` of ``NRT_incref`` /
``NRT_decref`` at the top of the profile).

:class:`Propagating` runs numba's nopython pipeline with one pass added after typing: copy
propagation (numba's own analysis, from its parallel-loop passes), which replaces every use of
such a copy by the variable it copies and drops the copy. The arithmetic is untouched, so the
results are the same bit for bit; only the reference counting of the copies disappears.

Use it as ``@njit(cache=True, pipeline_class=Propagating)`` on a loop (not on the helpers: it
acts on the function being compiled, into which the helpers are inlined).

**The pass uses numba's internals** (``numba.core.ir``, ``compiler``, ``compiler_machinery``,
``ir_utils``, ``typed_passes``; tested with the numba versions ``pyproject.toml`` allows), so
it is guarded twice, and either guard falls back to numba's standard nopython pipeline — the
same results bit for bit, only slower (a SARSA step about 1.5× slower) — with one
:class:`PipelineFallbackWarning` per process:

- at import, when a name or a signature it uses is missing or changed, :data:`Propagating` is
  numba's standard ``Compiler`` itself;
- at compile time, when the pass fails or leaves a variable used but no longer defined (or
  untyped), or a later step of that pipeline fails, numba's standard nopython pipeline compiles
  the function instead (a second pipeline of :class:`Propagating`, which numba runs when the
  first raises a compiler error). Machine code compiled that way is cached like any other, so
  the warning appears when it is compiled, not when a later run loads it.

Setting the environment variable ``HCVSTR_STANDARD_PIPELINE=1`` before hcvstr is imported
chooses numba's standard pipeline on purpose (no warning): for comparing the two, or to rule the
pass out. The compiled code is cached per source, not per pipeline, so give such a run its own
``NUMBA_CACHE_DIR`` to make it compile.
"""

from __future__ import annotations

import inspect
import os
import re
import warnings

__all__ = ["PipelineFallbackWarning", "Propagating", "STANDARD_PIPELINE_ENV", "propagates"]

#: The environment variable that chooses numba's standard pipeline (any value but "" or "0").
STANDARD_PIPELINE_ENV = "HCVSTR_STANDARD_PIPELINE"


class PipelineFallbackWarning(RuntimeWarning):
    """hcvstr compiles its loops with numba's standard pipeline: identical results, slower."""


_warned = False


def _fall_back(reason: str) -> None:
    """Warn, once per process, that the standard pipeline is used and why."""
    global _warned
    if _warned:
        return
    _warned = True
    warnings.warn(f"hcvstr: the copy-propagation pass cannot be used with numba's internals here "
                  f"({reason}); the episode loops are compiled with numba's standard pipeline: "
                  "the results are identical, only slower", PipelineFallbackWarning,
                  stacklevel=3)


def _expected_api() -> str | None:
    """What is missing or changed in numba's internals the pass uses; None when all is there."""
    from numba.core import compiler, compiler_machinery, errors, ir, ir_utils, typed_passes

    for module, names in ((ir, ("Assign", "Var", "Expr")),
                          (compiler, ("CompilerBase", "DefaultPassBuilder")),
                          (compiler_machinery, ("FunctionPass", "AnalysisPass", "register_pass",
                                                "PassManager")),
                          (ir_utils, ("apply_copy_propagate", "copy_propagate",
                                      "get_name_var_table")),
                          (typed_passes, ("PreLowerStripPhis", "NoPythonBackend")),
                          (errors, ("NumbaError",))):
        for name in names:
            if not hasattr(module, name):
                return f"{module.__name__}.{name} is missing"
    wanted = (
        ("ir_utils.copy_propagate", ir_utils.copy_propagate, ("blocks", "typemap")),
        ("ir_utils.apply_copy_propagate", ir_utils.apply_copy_propagate,
         ("blocks", "in_copies", "name_var_table", "typemap", "calltypes")),
        ("ir_utils.get_name_var_table", ir_utils.get_name_var_table, ("blocks",)),
        ("DefaultPassBuilder.define_nopython_pipeline",
         compiler.DefaultPassBuilder.define_nopython_pipeline, ("state", "name")),
        ("PassManager.add_pass_after", compiler_machinery.PassManager.add_pass_after,
         ("self", "pass_cls", "location")),
        ("PassManager.add_pass", compiler_machinery.PassManager.add_pass, ("self", "pss")),
    )
    for name, fn, params in wanted:
        try:
            got = tuple(inspect.signature(fn).parameters)
        except (TypeError, ValueError):
            return f"the signature of {name} cannot be read"
        if got[:len(params)] != params:
            return f"{name}({', '.join(got)}) is not ({', '.join(params)}, ...)"
    for cls, method in ((compiler.CompilerBase, "define_pipelines"),
                        (compiler_machinery.PassManager, "finalize")):
        if not callable(getattr(cls, method, None)):
            return f"{cls.__qualname__}.{method} is missing"
    return None


def _build():
    """The pass and the pipeline class, or numba's standard Compiler and why."""
    if os.environ.get(STANDARD_PIPELINE_ENV, "") not in ("", "0"):
        from numba.core.compiler import Compiler

        return Compiler, None
    try:
        problem = _expected_api()
    except Exception as err:            # an import of numba's internals failed
        problem = f"{type(err).__name__}: {err}"
    if problem is not None:
        from numba.core.compiler import Compiler

        return Compiler, problem

    from numba.core import ir
    from numba.core.compiler import CompilerBase, DefaultPassBuilder
    from numba.core.compiler_machinery import AnalysisPass, FunctionPass, register_pass
    from numba.core.errors import NumbaError
    from numba.core.ir_utils import apply_copy_propagate, copy_propagate, get_name_var_table
    from numba.core.typed_passes import NoPythonBackend, PreLowerStripPhis

    class PassFailed(NumbaError):
        """The copy propagation failed or left the IR inconsistent (numba then falls back)."""

    @register_pass(mutates_CFG=False, analysis_only=False)
    class PropagateCopies(FunctionPass):
        """Replace uses of variable copies ``a = b`` (same type) by ``b``; drop the dead copies.

        Checks its result: every variable still used is assigned somewhere and typed; else
        (or if numba's helpers fail) it raises a compiler error, so that numba compiles the
        function with :class:`Propagating`'s second, standard pipeline.
        """

        _name = "hcvstr_propagate_copies"

        def __init__(self):
            FunctionPass.__init__(self)

        def run_pass(self, state):
            try:
                blocks = state.func_ir.blocks
                in_copies, _ = copy_propagate(blocks, state.typemap)
                apply_copy_propagate(blocks, in_copies, get_name_var_table(blocks),
                                     state.typemap, state.calltypes)
                used = _used(blocks)
                for block in blocks.values():
                    block.body = [s for s in block.body
                                  if not (isinstance(s, ir.Assign) and isinstance(s.value, ir.Var)
                                          and s.target.name not in used)]
                defined = {s.target.name for b in blocks.values() for s in b.body
                           if isinstance(s, ir.Assign)}
                used = _used(blocks)
            except Exception as err:
                raise PassFailed(f"copy propagation failed: {type(err).__name__}: {err}"
                                 ) from err
            lost = sorted((used - defined) | {v for v in used if v not in state.typemap})
            if lost:
                raise PassFailed(f"copy propagation left {len(lost)} variables used but not "
                                 f"defined or typed (e.g. {lost[0]})")
            return True

    @register_pass(mutates_CFG=False, analysis_only=True)
    class NoteStandardPipeline(AnalysisPass):
        """Before the standard pipeline's backend: warn that the first pipeline failed.

        And clear its failure, which numba's backend would otherwise hand to the dispatcher as
        the compiled function's error (a remnant of the object-mode fallback).
        """

        _name = "hcvstr_note_standard_pipeline"

        def __init__(self):
            AnalysisPass.__init__(self)

        def run_pass(self, state):
            reason = state.status.fail_reason
            if reason is not None:
                text = re.sub(r"\x1b\[[0-9;]*m", "", str(reason))    # numba's highlighting
                lines = [line.strip() for line in text.splitlines() if line.strip()]
                _fall_back(f"compiling {state.func_id.func_qualname}: "
                           f"{' / '.join(lines) or type(reason).__name__}")
                state.status.fail_reason = None
            return False

    def _used(blocks) -> set:
        used = set()
        for block in blocks.values():
            for stmt in block.body:
                if isinstance(stmt, ir.Assign):
                    if isinstance(stmt.value, ir.Var):
                        used.add(stmt.value.name)
                    elif isinstance(stmt.value, ir.Expr):
                        used.update(v.name for v in stmt.value.list_vars())
                else:
                    used.update(v.name for v in stmt.list_vars())
        return used

    class Propagating(CompilerBase):
        """numba's nopython pipeline with :class:`PropagateCopies` after the phi nodes are gone.

        A second pipeline, numba's standard one, compiles the function when the first raises
        a compiler error (numba tries the pipelines in turn).
        """

        def define_pipelines(self):
            try:
                pm = DefaultPassBuilder.define_nopython_pipeline(self.state,
                                                                 name="hcvstr_propagating")
                pm.add_pass_after(PropagateCopies, PreLowerStripPhis)
                pm.finalize()
                standard = DefaultPassBuilder.define_nopython_pipeline(self.state)
                order = [cls for cls, _ in standard.passes]
                standard.add_pass_after(NoteStandardPipeline,
                                        order[order.index(NoPythonBackend) - 1])
                standard.finalize()
            except Exception as err:         # the pipeline's passes are not what they were
                _fall_back(f"building the pipeline: {type(err).__name__}: {err}")
                standard = DefaultPassBuilder.define_nopython_pipeline(self.state)
                standard.finalize()
                return [standard]
            return [pm, standard]

    return Propagating, None


Propagating, _problem = _build()
if _problem is not None:
    _fall_back(_problem)


def propagates() -> bool:
    """Whether the loops compile with the copy-propagation pass (False: numba's standard one)."""
    return Propagating.__module__ == __name__ and not _warned
