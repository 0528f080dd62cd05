"""Every public function of the package documents its parameters (numpydoc), so the API
reference (mkdocstrings) shows what each argument means; a new function without its
Parameters section fails here, not in review."""
from __future__ import annotations

import ast
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "clgp_casadi"


def _is_overload(decorator: ast.expr) -> bool:
    """``@overload`` / ``@typing.overload`` stubs carry no docstring; the implementation does."""
    return (isinstance(decorator, ast.Name) and decorator.id == "overload") or (
        isinstance(decorator, ast.Attribute) and decorator.attr == "overload")


def _public_functions() -> list[tuple[str, str, ast.FunctionDef]]:
    found = []
    for path in sorted(PACKAGE.rglob("*.py")):
        tree = ast.parse(path.read_text())
        stack: list[tuple[ast.AST, str]] = [(tree, "")]
        while stack:
            node, prefix = stack.pop()
            for child in ast.iter_child_nodes(node):
                if isinstance(child, ast.ClassDef) and not child.name.startswith("_"):
                    stack.append((child, f"{prefix}{child.name}."))
                elif (isinstance(child, ast.FunctionDef) and not child.name.startswith("_")
                      and not any(_is_overload(d) for d in child.decorator_list)):
                    found.append((str(path.relative_to(PACKAGE.parent)), f"{prefix}{child.name}", child))
    return found


FUNCTIONS = _public_functions()


def test_the_scan_finds_the_workflow() -> None:
    names = {name for _, name, _ in FUNCTIONS}
    assert {"simulate", "design", "verify", "generate_controller", "GaussianProcess.fit"} <= names


@pytest.mark.parametrize(("where", "name", "node"), FUNCTIONS, ids=[f"{w}:{n}" for w, n, _ in FUNCTIONS])
def test_public_function_documents_its_parameters(where: str, name: str, node: ast.FunctionDef) -> None:
    args = [a.arg for a in (*node.args.posonlyargs, *node.args.args, *node.args.kwonlyargs)
            if a.arg not in ("self", "cls")]
    doc = ast.get_docstring(node)
    assert doc, f"{where}: {name} has no docstring"
    if args:
        assert "Parameters\n----------" in doc, f"{where}: {name}({', '.join(args)}) has no numpydoc Parameters section"
