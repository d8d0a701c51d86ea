"""Start-up refusals read as the runtime ones, ``<node>: parameter <name>: <reason>``, one line.

Each node's ``main()`` as its own process (what ``ros2 run`` executes): a bad value on the
command line or in a ``--params-file`` gives one stderr line naming the node and the parameter
first (not rclpy's "Invalid parameter value (-5.0) for parameter. Reason: ...: Ka"), exit code 2,
no traceback; ``stack --help`` documents ``--ros-args`` and the per-node sections.
"""

from __future__ import annotations

import os
import pathlib
import re
import subprocess
import sys

import pytest

from conftest import REPO


def _run(module: str, *args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, '-m', f'collab_joint_force.nodes.{module}', *args],
                          capture_output=True, text=True, timeout=60,
                          env=dict(os.environ, PYTHONPATH=str(REPO)))


def _one_line(res: subprocess.CompletedProcess) -> str:
    lines = [ln for ln in res.stderr.splitlines() if ln.strip()]
    assert res.returncode == 2, (res.returncode, res.stderr)
    assert len(lines) == 1 and 'Traceback' not in res.stderr, res.stderr
    assert 'Invalid parameter value' not in res.stderr, res.stderr
    return lines[0]


@pytest.mark.parametrize('module, args, expected', [
    ('observer', ['-p', 'Ka:=-5.0'],
     r'^error: observer: parameter Ka: -5\.0 is outside its range \[0\.001, 1e\+07\]'),
    ('observer', ['-p', 'collision_threshold:=high'],
     r'^error: observer: parameter collision_threshold: must be a floating point number, '
     r"got 'high'$"),
    ('sim_bridge', ['-p', 'mode:=warp'],
     r"^error: sim_bridge: parameter mode: must be one of wall, lockstep, got 'warp'$"),
    ('observer', ['-r', '__node:=obs2', '-p', 'Ka:=-5.0'], r'^error: obs2: parameter Ka: '),
    ('stack', ['-p', 'M:=-1.0'], r'^error: impedance_controller: parameter M: -1\.0 is '),
    ('observer', ['-p', 'Ka:=9.0e6'], r'^error: observer: parameters rejected: .*accuracy'),
])
def test_command_line_refusal_names_node_and_parameter(module: str, args: list,
                                                       expected: str) -> None:
    line = _one_line(_run(module, '--ros-args', *args))
    assert re.search(expected, line), line


def test_params_file_refusal_reads_the_same(tmp_path: pathlib.Path) -> None:
    f = tmp_path / 'bad.yaml'
    f.write_text('observer:\n  ros__parameters:\n    Ka: -5.0\n', encoding='utf-8')
    line = _one_line(_run('observer', '--ros-args', '--params-file', str(f)))
    assert line.startswith('error: observer: parameter Ka: -5.0 is outside its range'), line


def test_stack_help_documents_ros_args_and_node_sections() -> None:
    res = _run('stack', '--help')
    assert res.returncode == 0, res.stderr
    text = res.stdout
    for needle in ('--ros-args -p NAME:=VALUE', '--params-file FILE', 'a section per node name',
                   'ros__parameters', 'impedance_controller:', '/**', '-r observer:__node:=NAME'):
        assert needle in text, (needle, text)
