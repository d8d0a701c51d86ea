"""msg_defs/ must match the interface files the ROS runtime installs, byte for byte."""

import os
import pathlib

import pytest

REPO = pathlib.Path(__file__).resolve().parents[1]
MSG_DEFS = REPO / 'msg_defs'
DEFS = sorted(MSG_DEFS.glob('*/msg/*.msg'))


def _installed(pkg: str, name: str) -> pathlib.Path:
    from ament_index_python.packages import get_package_share_directory
    return pathlib.Path(get_package_share_directory(pkg)) / 'msg' / name


def test_msg_defs_present() -> None:
    names = {f'{p.parents[1].name}/{p.stem}' for p in DEFS}
    for needed in ('sensor_msgs/JointState', 'std_msgs/Float64MultiArray', 'std_msgs/Bool',
                   'std_msgs/Header', 'builtin_interfaces/Time', 'rosgraph_msgs/Clock',
                   'diagnostic_msgs/DiagnosticArray', 'diagnostic_msgs/DiagnosticStatus',
                   'diagnostic_msgs/KeyValue', 'std_msgs/MultiArrayLayout',
                   'std_msgs/MultiArrayDimension'):
        assert needed in names, f'msg_defs lacks {needed}'


@pytest.mark.parametrize('path', DEFS, ids=lambda p: f'{p.parents[1].name}/{p.stem}')
def test_msg_def_matches_installed(path: pathlib.Path) -> None:
    assert os.environ.get('AMENT_PREFIX_PATH'), 'AMENT_PREFIX_PATH must name the venv prefix'
    installed = _installed(path.parents[1].name, path.name)
    assert installed.read_bytes() == path.read_bytes(), f'{path} differs from {installed}'
