"""launch/*.launch.py checked statically: launch is not installable from the PyPI wheels.

Each launch file is run against stand-ins of launch, launch_ros and ament_index_python that
accept exactly the keyword arguments of their Jazzy signatures (launch 3.4 / launch_ros 0.26:
``Node`` = its own keywords + ``ExecuteProcess`` / ``ExecuteLocal`` / ``Action`` ones) and record
what is built. The test then checks that every executable is a console script of setup.py,
every parameters file is one setup.py installs and is written for that node, every parameter
set inline is declared by the node, every launch configuration used is declared, and that
setup.py installs the launch files themselves.
"""

from __future__ import annotations

import importlib
import pathlib
import runpy
import sys
import types
from typing import Any, Dict, List

import pytest
import yaml

REPO = pathlib.Path(__file__).resolve().parents[1]
PKG = 'collab_joint_force'
SHARE = '/opt/fake_prefix/share/' + PKG
LAUNCH_FILES = sorted((REPO / 'launch').glob('*.launch.py'))

#: keyword arguments of the Jazzy constructors (launch_ros.actions.Node and its bases)
NODE_KW = {'executable', 'package', 'name', 'namespace', 'exec_name', 'parameters',
           'remappings', 'ros_arguments', 'arguments',                      # Node
           'prefix', 'cwd', 'env', 'additional_env',                        # ExecuteProcess
           'shell', 'sigterm_timeout', 'sigkill_timeout', 'emulate_tty', 'output',
           'output_format', 'cached_output', 'log_cmd', 'on_exit', 'respawn',
           'respawn_delay', 'respawn_max_retries',                          # ExecuteLocal
           'condition'}                                                     # Action
ARG_KW = {'default_value', 'description', 'choices', 'condition'}


class _Recorded:
    def __init__(self, *args: Any, **kwargs: Any) -> None:
        self.args, self.kwargs = args, kwargs


def _stubs(built: Dict[str, List[Any]]) -> Dict[str, types.ModuleType]:
    def kind(name: str, allowed: set, positional: int) -> type:
        def init(self: Any, *args: Any, **kwargs: Any) -> None:
            if len(args) > positional:
                raise TypeError(f'{name}() takes {positional} positional argument(s)')
            bad = set(kwargs) - allowed
            if bad:
                raise TypeError(f'{name}() got unexpected keyword argument(s) {sorted(bad)}')
            _Recorded.__init__(self, *args, **kwargs)
            built.setdefault(name, []).append(self)
        return type(name, (_Recorded,), {'__init__': init})
    mods = {n: types.ModuleType(n) for n in (
        'launch', 'launch.actions', 'launch.conditions', 'launch.substitutions', 'launch_ros',
        'launch_ros.actions', 'ament_index_python', 'ament_index_python.packages')}
    mods['launch'].LaunchDescription = kind('LaunchDescription', {'deprecated_reason'}, 1)
    mods['launch.actions'].DeclareLaunchArgument = kind('DeclareLaunchArgument', ARG_KW, 1)
    mods['launch.conditions'].IfCondition = kind('IfCondition', set(), 1)
    mods['launch.conditions'].UnlessCondition = kind('UnlessCondition', set(), 1)
    mods['launch.substitutions'].LaunchConfiguration = kind('LaunchConfiguration',
                                                            {'default'}, 1)
    mods['launch_ros.actions'].Node = kind('Node', NODE_KW, 0)

    def share(package: str) -> str:
        assert package == PKG, f'share directory of another package: {package}'
        return SHARE
    mods['ament_index_python.packages'].get_package_share_directory = share
    return mods


def _setup(monkeypatch: pytest.MonkeyPatch) -> Any:
    from distutils.core import run_setup
    monkeypatch.chdir(REPO)
    return run_setup('setup.py', stop_after='init')


@pytest.fixture
def dist(monkeypatch: pytest.MonkeyPatch) -> Any:
    return _setup(monkeypatch)


def _installed(dist: Any) -> Dict[str, pathlib.Path]:
    """Installed path -> source file, from setup.py's data_files."""
    return {f'{target}/{pathlib.Path(src).name}': REPO / src
            for target, files in dist.data_files for src in files}


def test_there_is_a_launch_file_and_setup_installs_every_one(dist: Any) -> None:
    assert LAUNCH_FILES, 'no launch/*.launch.py'
    installed = _installed(dist)
    for f in LAUNCH_FILES:
        assert installed.get(f'share/{PKG}/launch/{f.name}') == f, f'{f.name} not installed'


@pytest.mark.parametrize('launch_file', LAUNCH_FILES, ids=lambda p: p.name)
def test_launch_file_names_what_exists(dist: Any, launch_file: pathlib.Path,
                                       monkeypatch: pytest.MonkeyPatch) -> None:
    from collab_joint_force.nodes import NODE_MODULES
    built: Dict[str, List[Any]] = {}
    for name, mod in _stubs(built).items():
        monkeypatch.setitem(sys.modules, name, mod)
    desc = runpy.run_path(str(launch_file))['generate_launch_description']()
    assert type(desc).__name__ == 'LaunchDescription'
    entities = list(desc.args[0])
    nodes = built.get('Node', [])
    assert nodes and all(n in entities for n in nodes), 'a Node left out of the description'
    scripts = {e.split('=')[0].strip() for e in dist.entry_points['console_scripts']}
    installed = _installed(dist)
    declared = {a.args[0] for a in built.get('DeclareLaunchArgument', [])}
    used = {c.args[0] for c in built.get('LaunchConfiguration', [])}
    assert used <= declared, f'launch configurations not declared: {sorted(used - declared)}'
    for node in nodes:
        kw = node.kwargs
        assert kw.get('package') == PKG and kw['executable'] in scripts, kw
        schema = {p.name for p in importlib.import_module(
            NODE_MODULES[kw['executable']]).SCHEMA} | {'use_sim_time'}
        name = kw.get('name', kw['executable'])
        for entry in kw.get('parameters', []):
            if isinstance(entry, str):
                assert entry.startswith(SHARE + '/'), f'{entry}: not from the package share'
                src = installed.get('share/' + PKG + entry[len(SHARE):])
                assert src is not None and src.is_file(), f'{entry}: not installed by setup.py'
                doc = yaml.safe_load(src.read_text())
                assert set(doc) <= {name, '/**'}, f'{src.name} is written for {set(doc)}'
                params = set(doc.get(name, {}).get('ros__parameters', {}))
            else:
                params = set(entry)
            assert params <= schema, f'{name}: undeclared parameters {sorted(params - schema)}'
