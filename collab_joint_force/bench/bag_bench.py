"""Recorder at 1 kHz: ``python -m collab_joint_force.bench.bag_bench [--seconds 60]
[--preset none|fastwrite|zstd_fast|zstd_small] [--json]``.

A separate publisher process publishes ``joint_states``, ``external_torque`` (both
sensor_msgs/JointState) and ``position_command`` (std_msgs/Float64MultiArray) at ``--rate``
(1 kHz) for ``--seconds`` with the package's control QoS (reliable, keep_last 1); a
``recorder`` process (``python -m collab_joint_force.nodes.recorder``, EventsExecutor) records
them with the storage preset ``--preset`` (default ``none``). Prints per topic the messages
published vs recorded (target: no loss), the recorder's CPU while the publisher ran (user +
system, % of one core), the bag size, and the speed of the offline path (``bag reprocess``:
the observer over the recorded joint_states) as a multiple of real time.
"""

from __future__ import annotations

import argparse
import json
import os
import pathlib
import signal
import subprocess
import sys
import tempfile
import time
from typing import Dict, List, Optional

TOPICS = ('/joint_states', '/external_torque', '/position_command')


def _cpu_seconds(pid: int) -> float:
    with open(f'/proc/{pid}/stat') as f:
        fields = f.read().rsplit(')', 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf('SC_CLK_TCK')


def publisher(seconds: float, rate: float, wait: float = 15.0) -> int:
    """The publisher process: waits for the recorder to match, publishes, prints JSON counts."""
    import rclpy
    from rclpy.node import Node
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64MultiArray
    from collab_joint_force import qos
    from collab_joint_force.conversions import fill_joint_state
    rclpy.init()
    node = Node('bag_bench_publisher')
    pubs = {'/joint_states': node.create_publisher(JointState, '/joint_states', qos.CONTROL_PUB),
            '/external_torque': node.create_publisher(JointState, '/external_torque',
                                                      qos.CONTROL_PUB),
            '/position_command': node.create_publisher(Float64MultiArray, '/position_command',
                                                       qos.CONTROL_PUB)}
    deadline = time.monotonic() + wait
    while any(p.get_subscription_count() == 0 for p in pubs.values()):
        if time.monotonic() > deadline:
            print(json.dumps({'error': 'recorder never subscribed'}), flush=True)
            return 1
        time.sleep(0.01)
    time.sleep(0.2)
    print('START', flush=True)
    js, tau, cmd = JointState(), JointState(), Float64MultiArray()
    counts = dict.fromkeys(TOPICS, 0)
    period = 1.0 / rate
    n = int(seconds * rate)
    t0 = time.monotonic()
    late = 0
    for k in range(n):
        target = t0 + k * period
        now = time.monotonic()
        if target > now:
            time.sleep(target - now)
        elif now - target > 0.002:
            late += 1
        t = 1000.0 + k * period
        fill_joint_state(js, t, ['joint1'], [0.3 + 1e-4 * k], [0.01], [3.6])
        fill_joint_state(tau, t, ['joint1'], effort=[0.001 * k])
        cmd.data = [float(k)]
        for topic, msg in (('/joint_states', js), ('/external_torque', tau),
                           ('/position_command', cmd)):
            pubs[topic].publish(msg)
            counts[topic] += 1
    elapsed = time.monotonic() - t0
    print(json.dumps({'published': counts, 'elapsed': elapsed, 'late': late}), flush=True)
    time.sleep(0.5)   # let reliable retransmissions finish before the writers go away
    node.destroy_node()
    rclpy.try_shutdown()
    return 0


def run(seconds: float, rate: float, workdir: Optional[str] = None,
        preset: str = 'none') -> Dict[str, object]:
    """Run the benchmark; returns the figures."""
    from collab_joint_force.replay.reprocess import reprocess
    from collab_joint_force.bag.storage import Bag
    tmp = pathlib.Path(workdir or tempfile.mkdtemp(prefix='bag_bench_'))
    bag_dir = tmp / 'bench_bag'
    env = dict(os.environ)
    env.setdefault('PYTHONPATH', str(pathlib.Path(__file__).resolve().parents[2]))
    env.setdefault('AMENT_PREFIX_PATH', sys.prefix)
    rec = subprocess.Popen([sys.executable, '-m', 'collab_joint_force.nodes.recorder',
                            '-o', str(bag_dir), '--storage-preset-profile', preset,
                            *TOPICS], env=env,
                           stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    pub = subprocess.Popen([sys.executable, '-m', 'collab_joint_force.bench.bag_bench',
                            '--publisher', '--seconds', str(seconds), '--rate', str(rate)],
                           env=env, stdout=subprocess.PIPE, text=True)
    result: Dict[str, object] = {}
    try:
        line = pub.stdout.readline().strip()
        if line != 'START':
            raise RuntimeError(f'publisher failed: {line}')
        cpu0, wall0 = _cpu_seconds(rec.pid), time.monotonic()
        report = json.loads(pub.stdout.readline())
        cpu1, wall1 = _cpu_seconds(rec.pid), time.monotonic()
        pub.wait(timeout=30)
        time.sleep(0.5)
    finally:
        rec.send_signal(signal.SIGINT)
        try:
            rec.wait(timeout=30)
        except subprocess.TimeoutExpired:
            rec.kill()
        if pub.poll() is None:
            pub.kill()
    md = Bag(str(bag_dir)).metadata
    recorded = {t.name: t.message_count for t in md.topics}
    published = report['published']
    result['seconds'] = seconds
    result['preset'] = preset
    result['rate_hz'] = rate
    result['topics'] = {t: {'published': published[t], 'recorded': recorded.get(t, 0),
                            'lost': published[t] - recorded.get(t, 0)} for t in TOPICS}
    result['publisher_late_cycles'] = report['late']
    result['recorder_cpu_percent'] = 100.0 * (cpu1 - cpu0) / (wall1 - wall0)
    result['recorder_exit_code'] = rec.returncode
    result['bag_bytes'] = sum(os.path.getsize(bag_dir / f) for f in md.relative_file_paths)
    rep = reprocess(str(bag_dir), str(tmp / 'reprocessed'))
    result['reprocess'] = {'inputs': rep.inputs, 'wall_time_s': rep.wall_time,
                           'bag_duration_s': rep.bag_duration, 'speed_x_realtime': rep.speed,
                           'us_per_message': 1e6 * rep.wall_time / max(rep.inputs, 1)}
    result['workdir'] = str(tmp)
    return result


def text(res: Dict[str, object]) -> str:
    """The figures of :func:`run` as the table ``main`` prints."""
    r = res['reprocess']
    return '\n'.join(
        [f"{res['rate_hz']:g} Hz x {res['seconds']:g} s, recorder = EventsExecutor, raw "
         f"subscriptions, preset {res['preset']}",
         f'{"topic":<20} {"published":>10} {"recorded":>10} {"lost":>6}']
        + [f'{t:<20} {c["published"]:>10} {c["recorded"]:>10} {c["lost"]:>6}'
           for t, c in res['topics'].items()]
        + [f'recorder CPU: {res["recorder_cpu_percent"]:.1f} % of one core (exit code '
           f'{res["recorder_exit_code"]}), bag {res["bag_bytes"] / 1e6:.1f} MB',
           f'reprocess: {r["inputs"]} joint_states in {r["wall_time_s"]:.2f} s = '
           f'{r["speed_x_realtime"]:.1f}x real time ({r["us_per_message"]:.1f} us/message)'])


def main(argv: Optional[List[str]] = None) -> int:
    """Entry point."""
    p = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    p.add_argument('--seconds', type=float, default=60.0, help='publishing time (default 60)')
    p.add_argument('--rate', type=float, default=1000.0, help='rate per topic [Hz]')
    p.add_argument('--json', action='store_true', help='print JSON')
    p.add_argument('--preset', default='none', help='recorder storage preset (default none)')
    p.add_argument('--workdir', help='where to write the bags (default: a temp dir)')
    p.add_argument('--publisher', action='store_true', help=argparse.SUPPRESS)
    ns = p.parse_args(argv)
    if ns.publisher:
        return publisher(ns.seconds, ns.rate)
    res = run(ns.seconds, ns.rate, ns.workdir, ns.preset)
    print(json.dumps(res) if ns.json else text(res))
    return 0


if __name__ == '__main__':
    sys.exit(main())
