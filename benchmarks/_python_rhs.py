"""The kernel's right-hand side as efficient pure Python, for SciPy's solvers.

``bench_solver.py`` measures the compiled kernel against SciPy's ``solve_ivp`` on *the
same* right-hand side. Calling the numba functions' ``py_func`` would be the same code
but a slow Python program: every ``p[P.K_SB]`` looks an ``IntEnum`` member up and
indexes a numpy array (a numpy scalar per read), which made one call ~3x slower than
plain Python and flattered the kernel. So the source of ``rhs``, ``switches`` and the
helpers they call is rewritten once, mechanically, into plain Python (:func:`build`):

* ``P.X``, ``S.X``, ``A.X``, ``Switch.X`` and the module's integer constants become
  literals (its float constants are passed as they are);
* ``m[i, j]`` becomes ``m[i][j]`` and ``m.shape[k]`` ``len(...)``, so that the arrays
  can be Python lists (:class:`PythonRHS` passes lists);
* nothing else changes: the same statements, the same floating-point operations in the
  same order, so the derivatives are bit for bit the compiled kernel's (the benchmark
  checks it on every state of its window before it times anything).
"""

from __future__ import annotations

import ast
import inspect
import math
import textwrap

import numpy as np

from hammerstudy.kernel import hammer as kernel

#: The jitted functions rewritten, callees first.
FUNCTIONS = ("orifice_open_fraction", "nozzle_mass_flux", "subsonic_mass_flux",
             "choked_mass_flux", "crank_sincos", "switches", "rhs")
ENUMS = {"P": kernel.P, "S": kernel.S, "A": kernel.A, "Switch": kernel.Switch}
CONSTANTS = {"N_TOOL_STATES": kernel.N_TOOL_STATES, "SEAT_HELD": kernel.SEAT_HELD}


class _Literals(ast.NodeTransformer):
    """Enum members and constants to literals; NumPy indexing to list indexing."""

    def visit_Attribute(self, node: ast.Attribute) -> ast.AST:
        self.generic_visit(node)
        if isinstance(node.value, ast.Name) and node.value.id in ENUMS:
            member = getattr(ENUMS[node.value.id], node.attr)
            return ast.copy_location(ast.Constant(int(member)), node)
        return node

    def visit_Name(self, node: ast.Name) -> ast.AST:
        if node.id in CONSTANTS and isinstance(node.ctx, ast.Load):
            return ast.copy_location(ast.Constant(CONSTANTS[node.id]), node)
        return node

    def visit_Subscript(self, node: ast.Subscript) -> ast.AST:
        self.generic_visit(node)
        if (isinstance(node.value, ast.Attribute) and node.value.attr == "shape"
                and isinstance(node.slice, ast.Constant)):
            target = node.value.value  # m.shape[k] -> len(m[0]...[0]), k zeros
            for _ in range(node.slice.value):
                target = ast.Subscript(target, ast.Constant(0), ast.Load())
            return ast.copy_location(ast.Call(ast.Name("len", ast.Load()), [target], []),
                                     node)
        if isinstance(node.slice, ast.Tuple):  # m[i, j] -> m[i][j]
            inner = node.value
            for index in node.slice.elts[:-1]:
                inner = ast.Subscript(inner, index, ast.Load())
            return ast.copy_location(ast.Subscript(inner, node.slice.elts[-1], node.ctx),
                                     node)
        return node


def build() -> dict:
    """The rewritten functions, ``{name: function}``."""
    namespace: dict = {"math": math}
    # the module's numeric constants (the sincos coefficients and limits), as they are
    namespace.update({name: value for name, value in vars(kernel).items()
                      if isinstance(value, float | tuple) and not name.startswith("__")})
    for name in FUNCTIONS:
        tree = ast.parse(textwrap.dedent(inspect.getsource(getattr(kernel, name).py_func)))
        tree.body[0].decorator_list = []
        tree = ast.fix_missing_locations(_Literals().visit(tree))
        code = compile(tree, f"<python {name}>", "exec")
        exec(code, namespace)  # noqa: S102 - the kernel's own source, rewritten above
    return {name: namespace[name] for name in FUNCTIONS}


class PythonRHS:
    """``f(t, y)`` for solve_ivp: the kernel's right-hand side in plain Python.

    ``mode=None``: every call takes the mode from the signs of the switching functions
    at its own state (as ``integrate_rk4`` does); otherwise ``self.mode`` (a list, set
    by the caller between located switches) is used. Counts its calls; keeps the last
    derivatives, auxiliary outputs and switching functions (``dy``, ``aux``, ``sw``).
    """

    def __init__(self, model: kernel.Model, n_states: int, functions: dict | None = None,
                 mode: list[float] | None = None) -> None:
        functions = functions or build()
        self._rhs, self._switches = functions["rhs"], functions["switches"]
        self.p = model.parameters.tolist()
        self.hand = model.hand_coupling.tolist()
        self.mode = mode
        self.from_signs = mode is None
        self.sw = [0.0] * kernel.N_SWITCHES
        self.dy = [0.0] * n_states
        self.aux = [0.0] * kernel.AUX_SIZE
        self.work = [0.0] * model.hand_coupling.shape[1]
        self.calls = 0

    def switches(self, y) -> list[float]:
        self._switches(y if isinstance(y, list) else y.tolist(), self.p, self.sw)
        return self.sw

    def evaluate(self, t: float, y) -> None:
        y = y if isinstance(y, list) else y.tolist()
        mode = self.mode
        if self.from_signs:
            self._switches(y, self.p, self.sw)
            mode = [1.0 if s > 0.0 else 0.0 for s in self.sw]
        self._rhs(t, y, self.p, self.hand, mode, self.dy, self.aux, self.work)

    def __call__(self, t: float, y: np.ndarray) -> np.ndarray:
        self.calls += 1
        self.evaluate(t, y)
        return np.array(self.dy)
