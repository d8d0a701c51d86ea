"""The scenario library: where scenario files are, and loading one (parsed by :mod:`.spec`).

Scenarios are looked up by name in the package's ``scenarios/files/``, then in
``share/collab_joint_force/scenarios/`` of every ``AMENT_PREFIX_PATH`` prefix; a path to a
``.yaml`` file is taken as it is. ``_defaults.yaml`` of the file's folder (else the shipped
one) is merged under each scenario before it is validated.
"""

from __future__ import annotations

import os
import pathlib
from typing import Any, List, Mapping

import yaml

from collab_joint_force.scenarios.spec import (DEFAULTS_FILE, FILES, merge_defaults, parse,
                                               Scenario, ScenarioError)


def scenario_dirs() -> List[pathlib.Path]:
    """Where scenario files are looked up: the package's ``files/``, then installed shares."""
    dirs = [FILES]
    for prefix in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep):
        if prefix:
            dirs.append(pathlib.Path(prefix) / 'share' / 'collab_joint_force' / 'scenarios')
    return [d for d in dirs if d.is_dir()]


def find(name_or_path: str) -> pathlib.Path:
    """The file of a scenario name, or the path itself when it is one."""
    p = pathlib.Path(name_or_path)
    if p.suffix in ('.yaml', '.yml') and p.is_file():
        return p
    for d in scenario_dirs():
        f = d / f'{name_or_path}.yaml'
        if f.is_file():
            return f
    raise ScenarioError(f'{name_or_path}: no such scenario; known: {", ".join(available())}')


def available() -> List[str]:
    """Names of the shipped scenarios, sorted (files starting with ``_`` are not scenarios)."""
    names = set()
    for d in scenario_dirs():
        names |= {f.stem for f in d.glob('*.yaml') if not f.name.startswith('_')}
    return sorted(names)


def read_yaml(path: pathlib.Path) -> Any:
    """Parse a YAML file; ScenarioError with the file name and line on syntax errors."""
    try:
        with open(path, encoding='utf-8') as f:
            return yaml.safe_load(f)
    except OSError as exc:
        raise ScenarioError(f'{path}: cannot read: {exc.strerror}') from None
    except yaml.YAMLError as exc:
        raise ScenarioError(f'{path}: not valid YAML: {" ".join(str(exc).split())}') from None


def load(name_or_path: str, with_defaults: bool = True) -> Scenario:
    """Load, merge with ``_defaults.yaml`` (the file's folder's, else the shipped one) and
    validate a scenario (by name or path)."""
    path = find(name_or_path)
    doc = read_yaml(path)
    if not isinstance(doc, Mapping):
        raise ScenarioError(f'{path}: a scenario must be a mapping')
    base = {}
    dflt = path.parent / DEFAULTS_FILE
    if not dflt.is_file():
        dflt = FILES / DEFAULTS_FILE          # a scenario of one's own: the shipped defaults
    if with_defaults and dflt.is_file():
        base = read_yaml(dflt) or {}
    sc = parse(merge_defaults(dict(doc), base), str(path), path.stem)
    sc.path = str(path)
    return sc
