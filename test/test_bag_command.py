"""The ``bag`` console script: bag.tool's subcommands plus ``score`` from the scenarios."""

from __future__ import annotations

import pathlib

import pytest

from collab_joint_force.bag_command import main


def test_score_is_a_subcommand_of_bag(capsys: pytest.CaptureFixture) -> None:
    with pytest.raises(SystemExit) as exc:
        main(['--help'])
    assert exc.value.code == 0
    assert 'score' in capsys.readouterr().out


def test_score_of_no_bag_is_one_line_and_exit_2(tmp_path: pathlib.Path,
                                                capsys: pytest.CaptureFixture) -> None:
    missing = tmp_path / 'nothing'
    assert main(['score', str(missing), '--ros-args', '-r', '__node:=x']) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and str(missing) in err[0], err
