"""Bad startup parameters, given as `ros2 run` gives them: the node process refuses to start.

Each node's ``main()`` is run as its own process (``python -m collab_joint_force.nodes.<x>
--ros-args ...``, which is what ``ros2 run`` executes), with the value either on the command
line (``-p name:=value``) or in a ``--params-file``. It must exit with code 2 within seconds,
its stderr naming the parameter or the limit, and never come up on the graph.
"""

from __future__ import annotations

import os
import pathlib
import subprocess
import sys

import pytest

CASES = [   # node, parameter, value as YAML / -p text, a word the reason must contain
    ('sim_bridge', 'surface_stiffness', '-1.0', 'surface_stiffness'),
    ('sim_bridge', 'mode', 'warp', 'mode'),
    ('observer', 'Ka', '.nan', 'Ka'),
    ('observer', 'Ka', '1.0e9', 'outside its range'),
    ('observer', 'Ka', '9.0e6', 'accuracy limit'),    # in range, outside the stable region
    ('observer', 'collision_threshold', '"high"', 'collision_threshold'),
    ('impedance_controller', 'sigma', '0.2', 'sigma'),   # beyond T*B/M: Routh limit
    ('impedance_controller', 'M', '-1.2', 'M'),
]


def _run(node: str, *ros_args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, '-m', f'collab_joint_force.nodes.{node}',
                           '--ros-args', *ros_args], capture_output=True, text=True,
                          timeout=60, env=dict(os.environ))


@pytest.mark.parametrize('node,name,value,word', CASES)
def test_params_file_value_refuses_to_start(tmp_path: pathlib.Path, node: str, name: str,
                                            value: str, word: str) -> None:
    f = tmp_path / 'bad.yaml'
    f.write_text(f'/**:\n  ros__parameters:\n    {name}: {value}\n', encoding='utf-8')
    res = _run(node, '--params-file', str(f))
    assert res.returncode == 2, (res.returncode, res.stderr[-2000:])
    assert 'Traceback' not in res.stderr, res.stderr[-2000:]
    assert word in res.stderr, res.stderr[-2000:]


@pytest.mark.parametrize('node,name,value,word', CASES[::2])
def test_command_line_value_refuses_to_start(node: str, name: str, value: str,
                                             word: str) -> None:
    res = _run(node, '-p', f'{name}:={value}')
    assert res.returncode == 2, (res.returncode, res.stderr[-2000:])
    assert 'Traceback' not in res.stderr, res.stderr[-2000:]
    assert word in res.stderr, res.stderr[-2000:]


def test_a_good_params_file_starts(tmp_path: pathlib.Path) -> None:
    """The check above could pass for a node that never starts: the installed defaults do."""
    share = pathlib.Path(__file__).resolve().parents[1] / 'collab_joint_force' / 'config'
    proc = subprocess.Popen([sys.executable, '-m', 'collab_joint_force.nodes.observer',
                             '--ros-args', '--params-file', str(share / 'observer.yaml')],
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
                            env=dict(os.environ))
    try:
        with pytest.raises(subprocess.TimeoutExpired):
            proc.wait(timeout=4.0)                  # still running: it started
    finally:
        proc.terminate()
        _, err = proc.communicate(timeout=10)
    assert proc.returncode == 0, err[-2000:]        # and SIGTERM ends it cleanly
