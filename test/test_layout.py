"""The tree says what is in it: each package's ``__init__`` docstring lists its modules (no
more, no fewer) and says what the package may import, the README's layout section names every
package and top-level module, and its table of layers is ``test_imports.LAYERS``."""

from __future__ import annotations

import ast
import importlib.util
import pathlib
import re

import pytest

REPO = pathlib.Path(__file__).resolve().parents[1]
PKG = REPO / 'collab_joint_force'
PACKAGES = sorted(p.parent for p in PKG.rglob('__init__.py'))
#: a module named in a sub-package's docstring: :mod:`.name`; at the top: ``name/``, ``name.py``
NAMED = re.compile(r':mod:`\.(\w+)`')
NAMED_TOP = re.compile(r'^\* ``(\w+)(?:/|\.py)``', re.MULTILINE)
#: what a package may import, as a sentence of its own: "May import: ..." (or "Imports ...")
MAY_IMPORT = re.compile(r'(?:^|\.\s)\s*(?:May import|Imports)\b', re.MULTILINE)
#: a row of the README's table of layers: | 3 | `params.py`, `cdr.py` | what they own |
LAYER_ROW = re.compile(r'^\| (\d+) \| ([^|]+) \|', re.MULTILINE)


def _modules(package: pathlib.Path) -> set:
    return ({p.stem for p in package.glob('*.py') if p.name != '__init__.py'}
            | {p.parent.name for p in package.glob('*/__init__.py')})


@pytest.mark.parametrize('package', PACKAGES, ids=lambda p: str(p.relative_to(REPO)))
def test_package_docstring_lists_its_modules(package: pathlib.Path) -> None:
    doc = ast.get_docstring(ast.parse((package / '__init__.py').read_text())) or ''
    named = set((NAMED_TOP if package == PKG else NAMED).findall(doc))
    have = _modules(package)
    assert not have - named, f'{package.name}/__init__.py does not list {sorted(have - named)}'
    assert not named - have, f'{package.name}/__init__.py lists {sorted(named - have)}: gone'


@pytest.mark.parametrize('package', PACKAGES, ids=lambda p: str(p.relative_to(REPO)))
def test_package_docstring_says_what_it_may_import(package: pathlib.Path) -> None:
    doc = ast.get_docstring(ast.parse((package / '__init__.py').read_text())) or ''
    assert MAY_IMPORT.search(doc), f'{package.relative_to(REPO)}/__init__.py does not say what ' \
        'it may import (a sentence "May import: ...")'


def _layout() -> str:
    text = (REPO / 'README.md').read_text(encoding='utf-8')
    start = text.index('\n## Layout')
    end = text.find('\n## ', start + 1)
    return text[start:end if end > 0 else len(text)]


def test_readme_layers_are_the_layers_of_test_imports() -> None:
    """The README's table, row by row, names the units of ``test_imports.LAYERS`` (paths for
    dotted names; the package ``__init__`` files, '' and 'core', are left out of the table)."""
    spec = importlib.util.spec_from_file_location('_layers', REPO / 'test' / 'test_imports.py')
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    want = [sorted(u for u in units if u not in ('', 'core')) for units, _ in module.LAYERS]
    rows = LAYER_ROW.findall(_layout())
    assert [int(n) for n, _ in rows] == list(range(len(rows))), rows
    got = [sorted(re.sub(r'(/|\.py)$', '', name).replace('/', '.')
                  for name in re.findall(r'`([^`]+)`', units)) for _, units in rows]
    assert got == want, f'README layers {got}\n!= test_imports.LAYERS {want}'


def test_readme_layout_names_every_package_and_top_level_module() -> None:
    layout = _layout()
    missing = [f'{name}/' if (PKG / name).is_dir() else f'{name}.py'
               for name in sorted(_modules(PKG))
               if f'{name}/`' not in layout and f'`{name}.py`' not in layout]
    assert not missing, f'README layout section does not name {missing}'
