"""Bad bags: every error and warning says which file (player and ``bag info``)."""

from __future__ import annotations

import os
import pathlib
import shutil
import subprocess
import sys

import pytest


def _run(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, '-m'] + list(args), capture_output=True, text=True,
                          timeout=60, env=dict(os.environ))


def _bag(uri: pathlib.Path, n: int = 400) -> None:
    from collab_joint_force.bag.storage import BagWriter
    w = BagWriter(str(uri), chunk_size=4096)
    tid = w.create_topic('/bag_errors/chatter', 'std_msgs/msg/String')
    for i in range(n):
        text = str(i).encode() + b'\x00'
        w.write(tid, 1_000_000_000 + i * 1_000_000,
                b'\x00\x01\x00\x00' + len(text).to_bytes(4, 'little') + text)
    w.close()


def test_binary_metadata_names_the_file(tmp_path: pathlib.Path,
                                        capsys: pytest.CaptureFixture) -> None:
    from collab_joint_force.replay.tool import main as bag_main
    from collab_joint_force.nodes.player import main as player_main
    _bag(tmp_path / 'b')
    meta = tmp_path / 'b' / 'metadata.yaml'
    meta.write_bytes(bytes(range(200, 256)) * 20)
    assert player_main(['player', str(tmp_path / 'b')]) == 2
    err = capsys.readouterr().err
    assert err.count('\n') == 1 and str(meta) in err and 'UTF-8' in err, err
    assert bag_main(['info', str(tmp_path / 'b')]) == 2
    err = capsys.readouterr().err
    assert err.count('\n') == 1 and str(meta) in err and 'UTF-8' in err, err


def test_player_warns_about_a_truncated_file_as_bag_info_does(tmp_path: pathlib.Path) -> None:
    _bag(tmp_path / 'b')
    cut = tmp_path / 'cut.mcap'
    shutil.copy(tmp_path / 'b' / 'b_0.mcap', cut)
    with open(cut, 'r+b') as f:
        f.truncate(cut.stat().st_size // 2)
    info = _run('collab_joint_force.replay.tool', 'info', str(cut))
    assert info.returncode == 0 and 'truncated?' in info.stdout, info.stdout + info.stderr
    played = _run('collab_joint_force.nodes.player', str(cut), '--ros-args', '-p',
                  'wait_for_subscribers:=0.0')
    assert played.returncode == 0, played.stderr
    warned = [line for line in played.stderr.splitlines() if 'WARN' in line]
    assert len(warned) == 1 and str(cut) in warned[0] and 'truncated?' in warned[0] \
        and 'bag recover' in warned[0], played.stderr
