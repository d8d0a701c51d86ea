"""No function or method of ``collab_joint_force`` is over :data:`LIMIT` lines (read with
``ast``, nothing imported).

A function's lines run from its first decorator (or its ``def``) to its last line, docstring,
comments and blank lines inside it included; a function nested in another counts on its own
and as part of the outer one.
"""

from __future__ import annotations

import ast
import pathlib
from typing import List

ROOT = pathlib.Path(__file__).resolve().parent.parent / 'collab_joint_force'
LIMIT = 80


def _lengths(source: str, filename: str = '<source>') -> List[tuple]:
    """(line of the ``def``, qualified name, length in lines) of every function in ``source``."""
    found = []

    def visit(node: ast.AST, prefix: str) -> None:
        for child in ast.iter_child_nodes(node):
            if isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef)):
                start = min([child.lineno] + [d.lineno for d in child.decorator_list])
                found.append((child.lineno, prefix + child.name, child.end_lineno - start + 1))
                visit(child, f'{prefix}{child.name}.')
            elif isinstance(child, ast.ClassDef):
                visit(child, f'{prefix}{child.name}.')
            else:
                visit(child, prefix)

    visit(ast.parse(source, filename), '')
    return found


def test_the_count_includes_decorators_docstring_and_body() -> None:
    source = ('class A:\n    @staticmethod\n    def f():\n        """Doc."""\n\n'
              '        def g():\n            return 1\n        return g()\n')
    assert _lengths(source) == [(3, 'A.f', 7), (6, 'A.f.g', 2)]


def test_no_function_is_over_the_limit() -> None:
    long = [f'{path.relative_to(ROOT.parent)}:{line}: {name} has {n} lines'
            for path in sorted(ROOT.rglob('*.py'))
            for line, name, n in _lengths(path.read_text(), str(path))
            if n > LIMIT]
    assert not long, f'functions over {LIMIT} lines (split them into named steps):\n' + \
        '\n'.join(long)
