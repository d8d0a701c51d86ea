"""The README's ROS, drive and DDS sections and the launch file's docstring say what runs.

Read as text: the drive section's commands make contact (the link starts short of the surface
and the reference lies beyond it, with a desired force above 0), ``bench.loop.can`` is said to
start its own nodes, ``~/reset`` is said to leave the joint where it is until a new reference,
the DDS paragraph no longer says the ros2 CLI is unavailable, and the launch file's docstring
sends the desired force before the reference, as the README does.
"""

from __future__ import annotations

import re
import shlex

from conftest import REPO

README = (REPO / 'README.md').read_text(encoding='utf-8')


def _section(title: str) -> str:
    return README.split(f'## {title}', 1)[1].split('\n## ', 1)[0]


def _order(text: str) -> list:
    return [m.group(1) for m in re.finditer(r'ros2 topic pub (?:--once )?/(\w+)', text)]


def test_drive_section_commands_make_contact() -> None:
    drive = _section('On a real joint')
    block = drive.split('**Tried against**', 1)[1].split('```bash', 1)[1].split('```', 1)[0]
    sim = shlex.split(block.split('drive_sim', 1)[1].split('&', 1)[0].replace('\\\n', ' '))
    opts = dict(zip(sim[::2], sim[1::2]))
    q0 = float(opts['--q0'])
    surface = float(opts.get('--surface-position', 0.3))    # drive_sim's default
    assert float(opts['--surface-stiffness']) > 0
    fd = float(re.search(r'/desired_force .*"\{data: \[([-0-9.]+)\]\}"', block).group(1))
    ref = float(re.search(r'/reference_position .*"\{data: \[([-0-9.]+)\]\}"', block).group(1))
    assert q0 < surface < ref and fd > 0, (q0, surface, ref, fd)
    assert _order(block) == ['desired_force', 'reference_position']
    assert 'bench.loop.can' not in block       # it runs alone (it starts its own nodes)
    assert re.search(r'loop\.can.*starts its\s+\*own\*', drive, re.S)


def test_reset_and_dds_sentences() -> None:
    assert re.search(r'`~/reset`[^.]*stays where it is until a new `reference_position`',
                     README, re.S)
    assert 'CLI itself is not available' not in README


def test_launch_docstring_follows_the_readme_order() -> None:
    doc = (REPO / 'launch' / 'sim_loop.launch.py').read_text(encoding='utf-8').split('"""')[1]
    ros = _section('With ROS 2 Jazzy installed')
    assert _order(ros)[:2] == ['desired_force', 'reference_position']
    assert _order(doc) == ['desired_force', 'reference_position'], doc
    assert 'pub --once /desired_force' not in doc      # it must keep repeating
