"""The tree says what is in it: each package's ``__init__`` docstring lists its modules (no
more, no fewer), and the README's layout section names every package and top-level module."""

from __future__ import annotations

import ast
import pathlib
import re

import pytest

REPO = pathlib.Path(__file__).resolve().parents[1]
PKG = REPO / 'collab_joint_force'
PACKAGES = sorted(p.parent for p in PKG.rglob('__init__.py'))
#: a module named in a sub-package's docstring: :mod:`.name`; at the top: ``name/``, ``name.py``
NAMED = re.compile(r':mod:`\.(\w+)`')
NAMED_TOP = re.compile(r'^\* ``(\w+)(?:/|\.py)``', re.MULTILINE)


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


def test_readme_layout_names_every_package_and_top_level_module() -> None:
    text = (REPO / 'README.md').read_text(encoding='utf-8')
    layout = text[text.index('\n## Layout'):]
    missing = [f'{name}/' if (PKG / name).is_dir() else f'{name}.py'
               for name in sorted(_modules(PKG))
               if f'{name}/`' not in layout and f'`{name}.py`' not in layout]
    assert not missing, f'README layout section does not name {missing}'
