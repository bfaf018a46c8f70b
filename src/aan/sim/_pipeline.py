"""The serial trial loop's compiler: numba's nopython pipeline plus one IR simplification.

The loop inlines every component kernel at the IR level (``inline="always"``). That leaves one IR variable per
argument of each inlined call, and lowering gives every array-valued one a reference-count pair in the hot loop
(the row views of the parameter arrays are real, atomically counted records). The parallel build never paid
this: numba's parfor passes copy-propagate and remove dead code (``numba.core.ir_utils.simplify``) before
lowering the ``prange`` body. The serial build ran at ~1/4 of its speed per step (Cao, one robot: 1.5e6
against 6.2e6 steps/s). :class:`SimplifyCompiler` runs the same ``simplify`` right after type inference, so the
serial loop gets the parallel one's step speed (5.6–5.9e6) at the serial one's compile time (~6 s cold).

Copy propagation and dead-code removal rename and drop IR variables only; the arithmetic, and so every number,
is unchanged (tests/sim/test_batch.py holds the serial and parallel builds bit for bit equal, and the papers'
reproductions are unchanged to the printed digits). This uses numba internals (``ir_utils.simplify``, the pass
builder), which is why numba is pinned in pyproject.toml.
"""

from __future__ import annotations

from numba.core import ir_utils
from numba.core.compiler import CompilerBase, DefaultPassBuilder
from numba.core.compiler_machinery import FunctionPass, register_pass
from numba.core.typed_passes import NopythonTypeInference


@register_pass(mutates_CFG=True, analysis_only=False)
class SimplifyIR(FunctionPass):
    """Copy propagation, dead-code removal and CFG simplification of the typed IR (as numba's parfor pass)."""

    _name = "aan_simplify_ir"

    def __init__(self):
        FunctionPass.__init__(self)

    def run_pass(self, state):
        ir_utils.simplify(state.func_ir, state.typemap, state.calltypes, state.metadata)
        return True


class SimplifyCompiler(CompilerBase):
    """numba's default nopython pipeline with :class:`SimplifyIR` after type inference."""

    def define_pipelines(self):
        pm = DefaultPassBuilder.define_nopython_pipeline(self.state)
        pm.add_pass_after(SimplifyIR, NopythonTypeInference)
        pm.finalize()
        return [pm]
