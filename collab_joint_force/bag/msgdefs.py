"""Schema text and type hash of a ROS type, built the way rosbag2 Jazzy builds them.

As rosbag2's ``LocalMessageDefinitionSource::get_full_text`` (``docs/bags.md``, "Schema text"):

* the root ``.msg`` verbatim, no header line; dependencies found with rosbag2's field-type
  regex (primitives skipped, ``wstring`` is not one of them, an unqualified ``Foo`` is
  ``<pkg>/Foo``, names kept as written: ``std_msgs/Header``, no ``/msg/``), appended
  depth-first in sorted order as ``"\\n" + "=" * 80 + "\\nMSG: " + dep + "\\n" + text``;
* when a ``.msg`` is missing, the whole definition is rebuilt from ``.idl`` files (encoding
  ``ros2idl``, every definition preceded by ``"=" * 80 + "\\nIDL: pkg/msg/Type\\n"``);
* service events (``pkg/srv/X_Event``) take the ``.srv`` text;
* a type whose files cannot be found gives encoding ``""`` and empty data, an unparsable type
  name ``"unknown"``.

Files are looked up in ``<prefix>/share/<pkg>/`` for each ``AMENT_PREFIX_PATH`` entry and then
``sys.prefix`` (the PyPI wheels install there but leave ``AMENT_PREFIX_PATH`` unset), and last in
this package's ``msg_defs/`` copy. The type hash (``RIHS01_...``) comes from the endpoint info
when the recorder has it, else from the installed ``<Type>.json``.
"""

from __future__ import annotations

import functools
import json
import os
import pathlib
import re
import sys
from typing import Callable, Dict, List, Optional, Set, Tuple

_MSG_FIELD_TYPE = re.compile(r'(?:^|\n)\s*([a-zA-Z0-9_/]+)(?:\[[^\]]*\])?\s+')
_IDL_INCLUDE = re.compile(r'(?:^|\n)#include\s+(?:"|<)([a-zA-Z0-9_/]+)\.idl(?:"|>)')
PRIMITIVES = frozenset(('bool', 'byte', 'char', 'float32', 'float64', 'int8', 'uint8', 'int16',
                        'uint16', 'int32', 'uint32', 'int64', 'uint64', 'string'))
_NAME = r'[a-zA-Z][a-zA-Z0-9_]*'
_TYPE2 = re.compile(f'^({_NAME})/({_NAME})$')
_TYPE3 = re.compile(f'^({_NAME})/({_NAME})/({_NAME})$')
DELIMITER = '=' * 80 + '\n'
MAX_DEPTH = 50
PACKAGE = 'collab_joint_force'


class DefinitionNotFound(LookupError):
    """A ``.msg`` / ``.idl`` / ``.srv`` file could not be found."""


def split_type(type_name: str) -> Tuple[str, str, str]:
    """``pkg/Type`` or ``pkg/ns/Type`` -> (pkg, ns, Type); ValueError when not understood."""
    m = _TYPE2.match(type_name)
    if m:
        return m.group(1), 'msg', m.group(2)
    m = _TYPE3.match(type_name)
    if m:
        return m.group(1), m.group(2), m.group(3)
    raise ValueError(f'type name {type_name!r} not understood')


def prefixes() -> List[pathlib.Path]:
    """Install prefixes searched: ``AMENT_PREFIX_PATH`` entries, then ``sys.prefix``."""
    out: List[pathlib.Path] = []
    for entry in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep) + [sys.prefix]:
        if entry and pathlib.Path(entry) not in out:
            out.append(pathlib.Path(entry))
    return out


def _fallback_roots() -> List[pathlib.Path]:
    """This package's ``msg_defs/``: the source tree's, then each prefix's installed copy."""
    roots = [pathlib.Path(__file__).resolve().parents[2] / 'msg_defs']
    roots += [p / 'share' / PACKAGE / 'msg_defs' for p in prefixes()]
    return [r for r in roots if r.is_dir()]


def share_dir(pkg: str) -> Optional[pathlib.Path]:
    """The package's share directory as the ament index resolves it, or None."""
    for prefix in prefixes():
        marker = prefix / 'share' / 'ament_index' / 'resource_index' / 'packages' / pkg
        if marker.is_file() and (prefix / 'share' / pkg).is_dir():
            return prefix / 'share' / pkg
    return None


def find_file(pkg: str, ns: str, name: str, ext: str) -> pathlib.Path:
    """``<share>/<pkg>/<ns>/<name><ext>``, else the ``msg_defs/`` copy; DefinitionNotFound."""
    share = share_dir(pkg)
    candidates = [share] if share is not None else []
    candidates += [root / pkg for root in _fallback_roots()]
    for base in candidates:
        path = base / ns / f'{name}{ext}'
        if path.is_file():
            return path
    raise DefinitionNotFound(f'{pkg}/{ns}/{name}{ext}')


def msg_dependencies(text: str, pkg: str) -> Set[str]:
    """Field types of a ``.msg`` text that are not primitives, qualified as rosbag2 does."""
    deps = set()
    for m in _MSG_FIELD_TYPE.finditer(text):
        t = m.group(1)
        if t in PRIMITIVES:
            continue
        deps.add(t if '/' in t else f'{pkg}/{t}')
    return deps


def read_installed(pkg: str, ns: str, name: str, ext: str) -> str:
    """Text of an installed interface file (see :func:`find_file`); DefinitionNotFound."""
    return find_file(pkg, ns, name, ext).read_bytes().decode('utf-8')


Reader = Callable[[str, str, str, str], str]


def _load(type_name: str, fmt: str, read: Reader) -> Tuple[str, Set[str]]:
    try:
        pkg, ns, name = split_type(type_name)
    except ValueError:
        raise DefinitionNotFound(type_name) from None
    if fmt == 'idl':
        text = read(pkg, ns, name, '.idl')
        return text, set(_IDL_INCLUDE.findall(text))
    if ns == 'srv' and name.endswith('_Event'):
        text = read(pkg, ns, name[:-len('_Event')], '.srv')
    else:
        text = read(pkg, ns, name, '.msg')
    return text, msg_dependencies(text, pkg)


def full_text(root: str, fmt: str = 'msg', read: Reader = read_installed) -> str:
    """rosbag2's complete definition of ``root`` in ``fmt`` ('msg' or 'idl').

    ``read(pkg, ns, name, ext)`` supplies file texts (installed files by default) and raises
    :class:`DefinitionNotFound` for a missing one.
    """
    seen: Set[str] = set()
    tag = 'IDL: ' if fmt == 'idl' else 'MSG: '

    def append(type_name: str, depth: int) -> str:
        if depth <= 0:
            raise RecursionError(f'max recursion depth resolving definition of {root}')
        text, deps = _load(type_name, fmt, read)
        for dep in sorted(deps):
            if dep not in seen:
                seen.add(dep)
                text += '\n' + DELIMITER + tag + dep + '\n' + append(dep, depth - 1)
        return text

    if fmt == 'idl':
        return DELIMITER + tag + root + '\n' + append(root, MAX_DEPTH)
    return append(root, MAX_DEPTH)


@functools.lru_cache(maxsize=None)
def definition(type_name: str) -> Tuple[str, bytes]:
    """(schema encoding, schema data) for a topic type, as rosbag2 Jazzy records it."""
    try:
        split_type(type_name)
    except ValueError:
        return 'unknown', b''
    for fmt, encoding in (('msg', 'ros2msg'), ('idl', 'ros2idl')):
        try:
            return encoding, full_text(type_name, fmt).encode('utf-8')
        except (DefinitionNotFound, RecursionError, OSError, UnicodeDecodeError):
            continue
    return '', b''


@functools.lru_cache(maxsize=None)
def type_hash(type_name: str) -> str:
    """``RIHS01_...`` of an installed type from its ``.json``, or ``''``."""
    try:
        pkg, ns, name = split_type(type_name)
    except ValueError:
        return ''
    base = name
    if ns == 'srv':
        for suffix in ('_Event', '_Request', '_Response'):
            if name.endswith(suffix):
                base = name[:-len(suffix)]
    full = f'{pkg}/{ns}/{name}'
    try:
        doc = json.loads(find_file(pkg, ns, base, '.json').read_text(encoding='utf-8'))
    except (DefinitionNotFound, OSError, ValueError):
        return ''
    hashes: Dict[str, str] = {h.get('type_name'): h.get('hash_string')
                              for h in doc.get('type_hashes', [])}
    return hashes.get(full) or ''


def message_class(type_name: str) -> type:
    """The installed Python class of a type string (``pkg/msg/T``, ``pkg/srv/S_Event``...).

    Raises ImportError / AttributeError / ValueError with the reason when it is not installed.
    """
    import importlib
    pkg, ns, name = split_type(type_name)
    module = importlib.import_module(f'{pkg}.{ns}')
    cls = getattr(module, name, None)
    if cls is None:
        for suffix in ('_Event', '_Request', '_Response', '_Goal', '_Result', '_Feedback',
                       '_FeedbackMessage', '_SendGoal', '_GetResult'):
            if name.endswith(suffix) and hasattr(module, name[:-len(suffix)]):
                outer = getattr(module, name[:-len(suffix)])
                inner = suffix[1:]
                cls = getattr(outer, inner, None) or getattr(getattr(outer, 'Impl', None),
                                                             inner, None)
                break
    if cls is None or not hasattr(cls, '_TYPE_SUPPORT'):
        raise AttributeError(f'{pkg}.{ns} has no message type {name}')
    return cls
