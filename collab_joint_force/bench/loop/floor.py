"""The floor of the loop benchmark: the same loop in plain Python, no ROS.

``python -m collab_joint_force.bench.loop.floor --role bridge|relay1|relay2 --dir D --rate R
--out F.npz``: three processes like the ROS loop (bridge -> observer -> controller -> bridge),
passing an 8-byte stamp over Unix datagram sockets in ``D``. The bridge ticks on absolute
deadlines (``select`` until the next deadline, commands handled while it waits; a tick late by
more than a period skips the missed ones, as an rcl timer does), stamps each tick with
``time.time_ns()`` and sends the stamp; the relays block in ``recv`` and forward it; the
bridge records when each stamp comes back. No computation: what the machine and Python allow
for a three-process loop, so the ROS figures read as ratios to it. SIGINT stops a process
and the bridge writes ``tick``, ``cmd_cb`` and ``cmd_key`` (ns) to ``F.npz``.
"""

from __future__ import annotations

import argparse
import os
import select
import signal
import socket
import struct
import sys
import time
from typing import List, Optional

import numpy as np

_STAMP = struct.Struct('<q')
ROLES = ('bridge', 'relay1', 'relay2')
NEXT = {'bridge': 'relay1', 'relay1': 'relay2', 'relay2': 'bridge'}


def _socket(directory: str, role: str) -> socket.socket:
    path = os.path.join(directory, role + '.sock')
    if os.path.exists(path):
        os.unlink(path)
    s = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    s.bind(path)
    return s


def _send(sock: socket.socket, directory: str, role: str, data: bytes) -> None:
    try:
        sock.sendto(data, socket.MSG_DONTWAIT, os.path.join(directory, NEXT[role] + '.sock'))
    except OSError:
        pass   # the next process is not up (startup), gone or its queue is full: lost


def relay(directory: str, role: str) -> None:
    sock = _socket(directory, role)
    while True:
        data = sock.recv(64)
        _send(sock, directory, role, data)


def bridge(directory: str, rate: float, out: str) -> None:
    sock = _socket(directory, 'bridge')
    period = int(round(1e9 / rate))
    ticks: List[int] = []
    cb: List[int] = []
    keys: List[int] = []
    mono, wall, sel, recv = time.monotonic_ns, time.time_ns, select.select, sock.recv
    pack, unpack = _STAMP.pack, _STAMP.unpack
    deadline = mono() + period
    try:
        while True:
            now = mono()
            if now >= deadline:
                stamp = wall()
                ticks.append(stamp)
                _send(sock, directory, 'bridge', pack(stamp))
                deadline += period
                if deadline <= now:   # late by more than a period: skip the missed ticks
                    deadline += period * ((now - deadline) // period + 1)
                continue
            ready, _, _ = sel([sock], [], [], (deadline - now) * 1e-9)
            if ready:
                data = recv(64)
                cb.append(wall())
                keys.append(unpack(data)[0])
    except KeyboardInterrupt:
        pass
    np.savez(out, **{'bridge.tick': np.asarray(ticks, dtype=np.int64),
                     'bridge.cmd_cb': np.asarray(cb, dtype=np.int64),
                     'bridge.cmd_key': np.asarray(keys, dtype=np.int64)})


def main(argv: Optional[List[str]] = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--role', choices=ROLES, required=True)
    ap.add_argument('--dir', required=True, help='directory of the sockets')
    ap.add_argument('--rate', type=float, default=500.0)
    ap.add_argument('--out', default='floor.npz')
    ap.add_argument('--timer-slack-ns', type=int, default=0,
                    help='prctl(PR_SET_TIMERSLACK), as the nodes take it (0 = leave it)')
    ap.add_argument('--rt-priority', type=int, default=0,
                    help='SCHED_FIFO priority, as the nodes take it (0 = normal)')
    ns, _ = ap.parse_known_args(argv)   # the nodes' other options (--executor ...) are moot
    from collab_joint_force.nodes.runtime import tune_process
    tune_process(ns.timer_slack_ns, ns.rt_priority)
    if ns.role == 'bridge':
        bridge(ns.dir, ns.rate, ns.out)
    else:
        signal.signal(signal.SIGINT, lambda *a: sys.exit(0))
        relay(ns.dir, ns.role)
    return 0


if __name__ == '__main__':
    sys.exit(main())
