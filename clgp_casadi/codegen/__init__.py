"""C code generation: compile/load/cache (:mod:`~clgp_casadi.jit`, a leaf), the
controller's emission (:mod:`~clgp_casadi.codegen.controller`) and the C templates
(:mod:`~clgp_casadi.codegen.templates`)."""
from __future__ import annotations

from clgp_casadi._lazy import lazy_exports

__all__ = ["generate_controller", "CodegenResult", "build_library", "compile_function", "load_external",
           "CompileError"]
__getattr__, __dir__ = lazy_exports(__name__, {
    "generate_controller": ".controller", "CodegenResult": ".controller", "build_library": "clgp_casadi.jit",
    "compile_function": "clgp_casadi.jit", "load_external": "clgp_casadi.jit", "CompileError": "clgp_casadi.jit",
})
