"""The install layout `ros2 run` needs, proved with a real colcon build of this package.

colcon (from PyPI) builds the package in a temp workspace exactly as on a ROS 2 Jazzy machine;
the test then checks the ament index marker, share/ files and every executable in
lib/collab_joint_force/, starts each installed executable with that tree's Python, sees its node
on the graph, and stops it with SIGINT (exit 0 within 2 s).
"""

from __future__ import annotations

import os
import pathlib
import shutil
import signal
import subprocess
import sys
import time

import pytest

REPO = pathlib.Path(__file__).resolve().parents[1]
PKG = 'collab_joint_force'
NODES = ['sim_bridge', 'observer', 'impedance_controller', 'recorder']
TOOLS = ['player', 'bag', 'demo', 'drive_sim']   # need an argument or run a job: --help only
COMPOSED = ['stack']   # several nodes: run for real by test_stack.py; installed + --help here
EXECUTABLES = NODES + TOOLS + COMPOSED + ['drive_bridge']   # drive_bridge needs a CAN bus
COPY_IGNORE = shutil.ignore_patterns('.venv', 'build', 'install', 'log', 'out', '.git',
                                     '__pycache__', '*.egg-info', '.pytest_cache')


@pytest.fixture(scope='module')
def install_tree(tmp_path_factory: pytest.TempPathFactory) -> pathlib.Path:
    ws = tmp_path_factory.mktemp('colcon_ws')
    shutil.copytree(REPO, ws / 'src' / PKG, ignore=COPY_IGNORE)
    env = dict(os.environ)
    env.pop('PYTHONPATH', None)
    proc = subprocess.run(
        [sys.executable, '-m', 'colcon', 'build', '--base-paths', 'src',
         '--event-handlers', 'console_cohesion+'],
        cwd=ws, env=env, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, f'colcon build failed:\n{proc.stdout}\n{proc.stderr}'
    assert 'tests_require' not in proc.stdout + proc.stderr, 'setuptools warns about setup.py'
    return ws / 'install' / PKG


def _site_packages(prefix: pathlib.Path) -> pathlib.Path:
    found = sorted(prefix.glob('lib/python3*/site-packages'))
    assert found, f'no site-packages under {prefix}'
    return found[0]


def test_layout(install_tree: pathlib.Path) -> None:
    marker = install_tree / 'share/ament_index/resource_index/packages' / PKG
    assert marker.is_file(), f'ament index marker missing: {marker}'
    share = install_tree / 'share' / PKG
    assert (share / 'package.xml').read_text() == (REPO / 'package.xml').read_text()
    for node in ('sim_bridge', 'observer', 'impedance_controller', 'recorder', 'player'):
        assert (share / 'config' / f'{node}.yaml').is_file(), f'config/{node}.yaml missing'
    assert (share / 'scenarios' / 'paper_4_1.yaml').is_file(), 'scenario files missing'
    assert (share / 'config' / 'fastdds_low_latency.xml').is_file(), 'DDS profile missing'
    assert (share / 'launch' / 'sim_loop.launch.py').is_file(), 'launch files missing'
    assert (share / 'msg_defs/sensor_msgs/msg/JointState.msg').is_file()
    assert (share / 'eds' / 'cia402_joint.eds').is_file(), 'the simulated drive EDS missing'
    assert (_site_packages(install_tree) / PKG / 'drive' / 'eds' / 'cia402_joint.eds').is_file()
    assert (_site_packages(install_tree) / PKG / 'core' / 'observer' / 'momentum.py').is_file()
    for exe in EXECUTABLES:
        path = install_tree / 'lib' / PKG / exe
        assert path.is_file(), f'{path} missing: ros2 run would not find {exe}'
        assert os.access(path, os.X_OK), f'{path} is not executable'
        first = path.read_text().splitlines()[0]
        assert first.startswith('#!') and 'python' in first, f'{exe} shebang {first!r}'


def _env(install_tree: pathlib.Path) -> dict:
    env = dict(os.environ)
    env['PYTHONPATH'] = str(_site_packages(install_tree))
    env['AMENT_PREFIX_PATH'] = os.pathsep.join([str(install_tree), sys.prefix])
    return env


@pytest.mark.parametrize('exe', TOOLS + COMPOSED)
def test_installed_tool_answers_help(install_tree: pathlib.Path, exe: str) -> None:
    proc = subprocess.run([str(install_tree / 'lib' / PKG / exe), '--help'],
                          env=_env(install_tree), capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0, f'{exe} --help: {proc.returncode}\n{proc.stdout}{proc.stderr}'
    assert 'usage' in proc.stdout.lower()


@pytest.mark.parametrize('exe', NODES)
def test_installed_executable_runs(install_tree: pathlib.Path, exe: str, context: object,
                                   executor: object, tmp_path: pathlib.Path) -> None:
    from rclpy.node import Node
    from conftest import spin_until

    name = f'{exe}_{os.getpid()}'
    extra = [str(tmp_path / 'bag')] if exe == 'recorder' else []
    proc = subprocess.Popen([str(install_tree / 'lib' / PKG / exe), *extra, '--ros-args',
                             '-r', f'__node:={name}'], cwd=tmp_path, env=_env(install_tree),
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    probe = Node('layout_probe', context=context)
    executor.add_node(probe)
    try:
        seen = spin_until(executor, lambda: name in probe.get_node_names() or
                          proc.poll() is not None, timeout=20.0)
        assert proc.poll() is None, f'{exe} exited early:\n{proc.communicate()[0]}'
        assert seen and name in probe.get_node_names(), f'{exe} node {name} not on the graph'
        proc.send_signal(signal.SIGINT)
        t0 = time.monotonic()
        try:
            out, _ = proc.communicate(timeout=2.0)
        except subprocess.TimeoutExpired:
            proc.kill()
            out, _ = proc.communicate()
            pytest.fail(f'{exe} did not exit within 2 s of SIGINT:\n{out}')
        assert proc.returncode == 0, f'{exe} exit code {proc.returncode}:\n{out}'
        assert time.monotonic() - t0 < 2.0
        assert 'Traceback' not in out, out
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        executor.remove_node(probe)
        probe.destroy_node()
