"""Run one scenario variant in closed loop on simulated time and record it to a bag.

The loop: ``sim_bridge`` (lockstep: publishes ``/clock`` and the joint state, waits for the
position command, advances one 2 ms period), ``observer``, ``impedance_controller`` (unless the
scenario is observer only), the ``recorder`` of the bags issue, and a small *driver* node of
this module that, on every ``/clock``, publishes the scenario's ``desired_force`` and
``reference_position`` (or, observer only, the reference as the ``position_command``) and
applies the scenario's parameter changes once their time has come.

* In-process (default): all nodes in one context and one ``EventsExecutor``, with discovery
  off (``ROS_AUTOMATIC_DISCOVERY_RANGE=OFF`` for that context: nothing leaves the process, so
  runs in parallel or other ROS graphs on the machine never mix in). Callbacks run in
  the order the messages were published (the executor is FIFO and local delivery is
  synchronous), the driver sees ``/clock`` before the observer sees the joint state, so the
  controller has the desired force of a cycle before its estimate, and a run repeats exactly.
  Parameter changes are ``Node.set_parameters`` on the target node: the same validation and
  atomic swap as a ``ros2 param set``.
* ``processes=True``: the bridge, observer and controller run as separate processes
  (``python -m collab_joint_force.nodes.<node> --ros-args --params-file ...``) over DDS; the
  driver and recorder stay here. Parameter changes go through the nodes' parameter services
  (``ros2 param set`` itself). Same results within noise (a lost message costs a cycle).

Startup makes sure nothing is lost: the bridge only starts stepping once the recorder has
subscribed to every topic (the recorder waits for a non-zero ``/clock`` under sim time, so the
driver publishes one pre-roll ``/clock`` of 1 ns; with ``processes=True`` the bridge starts
``paused`` and is unpaused once this process has matched its publishers), and ``/scenario``
(std_msgs/String, latched) carries the scenario and variant into the bag, so :mod:`.score` can
score a bag on its own.
"""

from __future__ import annotations

import contextlib
from dataclasses import dataclass, field
import io
import json
import os
import pathlib
import time
from typing import Any, Callable, Dict, Iterator, List, Optional

from collab_joint_force.scenarios.spec import Scenario

#: what every run records (the bridge's ground truth and the controller's status included)
TOPICS = ['/joint_states', '/external_torque', '/contact', '/position_command',
          '/desired_force', '/reference_position', '/sim_bridge/ground_truth',
          '/impedance_controller/status', '/expected_torque', '/collision', '/scenario',
          '/parameter_events']
SCENARIO_TOPIC = '/scenario'
PERIOD = 0.002
Progress = Callable[[float, float], None]


@dataclass
class RunResult:
    """What happened in one run (the metrics come from the bag, see :mod:`.score`)."""

    scenario: str
    variant: str
    bag: str
    mode: str
    sim_s: float = 0.0
    wall_s: float = 0.0
    steps: int = 0
    changes: List[Dict[str, Any]] = field(default_factory=list)
    holds: int = 0
    lockstep_timeouts: int = 0
    error: str = ''


def scenario_message(sc: Scenario, variant: str) -> str:
    """The JSON carried on ``/scenario``: enough to score the bag without the YAML file."""
    params = sc.node_params(variant)
    return json.dumps({
        'name': sc.name, 'variant': variant, 'role': sc.role(variant), 'title': sc.title,
        'section': sc.section, 'duration': sc.duration, 'side': sc.environment['side'],
        'threshold': params['observer'].get('collision_threshold', 0.3),
        'controller': sc.controller, 'metrics': sc.metrics, 'targets': sc.targets,
        'claims': sc.claims, 'ours': sc.ours, 'baseline': sc.baseline,
        'changes': [{'time': c.time, 'node': c.node, 'set': c.params,
                     **({'call': c.call} if c.call else {})} for c in sc.changes],
        'params': params}, sort_keys=True)


def make_driver(sc: Scenario, variant: str, context: Any, setter: Callable,
                result: RunResult, progress: Optional[Progress]) -> Any:
    """The node feeding the scenario's inputs on every ``/clock`` (module docstring)."""
    from rclpy.clock import Clock, ClockType
    from rclpy.node import Node
    from rclpy.parameter import Parameter
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    from rclpy.task import Future
    from rosgraph_msgs.msg import Clock as ClockMsg
    from std_msgs.msg import Float64MultiArray, String

    from collab_joint_force import qos

    class Driver(Node):
        def __init__(self) -> None:
            super().__init__('scenario_driver', context=context,
                             parameter_overrides=[Parameter('use_sim_time', value=True)])
            self.t = 0.0
            self.done = Future()
            self.pending = list(sc.changes)
            self._fd = Float64MultiArray()
            self._ref = Float64MultiArray()
            self.fd_pub = self.create_publisher(Float64MultiArray, 'desired_force', qos.COMMAND)
            self.ref_pub = self.create_publisher(Float64MultiArray, 'reference_position',
                                                 qos.COMMAND)
            self.cmd_pub = (None if sc.controller else
                            self.create_publisher(Float64MultiArray, 'position_command',
                                                  qos.CONTROL_PUB))
            latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                                 durability=DurabilityPolicy.TRANSIENT_LOCAL)
            self.sc_pub = self.create_publisher(String, SCENARIO_TOPIC, latched)
            self.clock_pub = self.create_publisher(ClockMsg, '/clock', qos.CLOCK)
            self.clock_sub = self.create_subscription(ClockMsg, '/clock', self._on_clock,
                                                      qos.CLOCK)
            self.create_timer(0.25, self._progress, clock=Clock(clock_type=ClockType.STEADY_TIME))
            self.sc_pub.publish(String(data=scenario_message(sc, variant)))

        def preroll(self) -> None:
            """One /clock of 1 ns, so a recorder on sim time starts subscribing."""
            msg = ClockMsg()
            msg.clock.nanosec = 1
            self.clock_pub.publish(msg)

        def _on_clock(self, msg: Any) -> None:
            t = msg.clock.sec + msg.clock.nanosec * 1e-9
            if t < PERIOD / 2:
                return                         # the pre-roll
            self.t = t
            while self.pending and self.pending[0].time <= t + 1e-9:
                ch = self.pending.pop(0)
                if ch.call:
                    self._call(ch.node, ch.call, t)
                else:
                    setter(ch.node, ch.params, t)
            if self.cmd_pub is not None:
                self._ref.data = [sc.reference(t)]
                self.cmd_pub.publish(self._ref)
            else:
                self._fd.data = [sc.desired_force(t)]
                self.fd_pub.publish(self._fd)
            self._ref.data = [sc.reference(t)]
            self.ref_pub.publish(self._ref)
            if t >= sc.duration + 1.5 * PERIOD and not self.done.done():
                self.done.set_result(True)

        def _call(self, node: str, service: str, t: float) -> None:
            """A scenario's service call (std_srvs/Trigger), recorded like a change."""
            from std_srvs.srv import Trigger
            cli = self.create_client(Trigger, f'/{node}/{service}')
            fut = cli.call_async(Trigger.Request())

            def done(f: Any) -> None:
                try:
                    r = f.result()
                    record_change(result, node, {'call': service}, t, r.success, r.message)
                except Exception as exc:  # noqa: BLE001 - report, do not crash the run
                    record_change(result, node, {'call': service}, t, False, str(exc))
            fut.add_done_callback(done)

        def _progress(self) -> None:
            if progress is not None:
                progress(self.t, sc.duration)

    return Driver()


#: the demo's bags: zstd chunks (rosbag2's zstd_fast preset), a third of the size for 0.4 ms of
#: compression a chunk; the recorder's own default stays rosbag2's (uncompressed)
BAG_PRESET = 'zstd_fast'


def make_recorder(context: Any, bag_dir: pathlib.Path) -> Any:
    import rclpy.logging
    from rclpy.parameter import Parameter
    # its per-topic INFO lines would drown the progress line; warnings still show
    rclpy.logging.set_logger_level('recorder', rclpy.logging.LoggingSeverity.WARN)

    from collab_joint_force.nodes.recorder import RecorderNode
    return RecorderNode(context=context, parameter_overrides=[
        Parameter('uri', value=str(bag_dir)), Parameter('topics', value=TOPICS),
        Parameter('use_sim_time', value=True), Parameter('discovery_period', value=0.02),
        Parameter('storage_preset_profile', value=BAG_PRESET)])


def _params(node: str, params: Dict[str, Any], sim_time: bool) -> List[Any]:
    from rclpy.parameter import Parameter
    out = [Parameter(k, value=v) for k, v in params.items()]
    if sim_time:
        out.append(Parameter('use_sim_time', value=True))
    return out


def spin_until(executor: Any, predicate: Callable[[], bool], timeout: float) -> bool:
    deadline = time.monotonic() + timeout
    while not predicate():
        if time.monotonic() > deadline:
            return False
        executor.spin_once(timeout_sec=0.02)
    return True


def close_recorder(rec: Any) -> None:
    with contextlib.redirect_stderr(io.StringIO()):
        rec.close()


@contextlib.contextmanager
def discovery_off() -> Iterator[None]:
    """``ROS_AUTOMATIC_DISCOVERY_RANGE=OFF`` while a context initializes: its nodes talk to
    each other in this process only, never to another run or a robot on the same domain."""
    key = 'ROS_AUTOMATIC_DISCOVERY_RANGE'
    old = os.environ.get(key)
    os.environ[key] = 'OFF'
    try:
        yield
    finally:
        if old is None:
            del os.environ[key]
        else:
            os.environ[key] = old


def wall_limit(sc: Scenario) -> float:
    return 60.0 + 20.0 * sc.duration


def record_change(result: RunResult, node: str, params: Dict[str, Any], t: float,
                  ok: bool, reason: str) -> None:
    result.changes.append({'time': round(t, 6), 'node': node, 'set': dict(params), 'ok': ok,
                           'reason': reason})


def run_inprocess(sc: Scenario, variant: str, bag_dir: pathlib.Path,
                  progress: Optional[Progress] = None,
                  domain_id: Optional[int] = None) -> RunResult:
    """One variant, all nodes in this process (module docstring)."""
    import rclpy

    from collab_joint_force.nodes.impedance_controller import ImpedanceControllerNode
    from collab_joint_force.nodes.observer import ObserverNode
    from collab_joint_force.nodes.runtime import make_executor
    from collab_joint_force.nodes.sim_bridge import SimBridge
    from collab_joint_force.params import ConfigError
    from rclpy.parameter import Parameter

    result = RunResult(sc.name, variant, str(bag_dir), 'in-process')
    params = sc.node_params(variant)
    ctx = rclpy.Context()
    kw = {} if domain_id is None else {'domain_id': domain_id}
    with discovery_off():
        rclpy.init(context=ctx, args=[], **kw)
    nodes: Dict[str, Any] = {}
    ex = make_executor('events', context=ctx)
    rec = None
    t_wall = time.monotonic()
    try:
        def setter(node: str, values: Dict[str, Any], t: float) -> None:
            res = nodes[node].set_parameters([Parameter(k, value=v) for k, v in values.items()])
            bad = [r.reason for r in res if not r.successful]
            record_change(result, node, values, t, not bad, '; '.join(bad))

        rec = make_recorder(ctx, bag_dir)
        driver = make_driver(sc, variant, ctx, setter, result, progress)
        try:
            nodes['observer'] = ObserverNode(context=ctx, parameter_overrides=_params(
                'observer', params['observer'], True))
            if sc.controller:
                nodes['impedance_controller'] = ImpedanceControllerNode(
                    context=ctx, parameter_overrides=_params(
                        'impedance_controller', params['impedance_controller'], True))
            nodes['sim_bridge'] = SimBridge(context=ctx, parameter_overrides=_params(
                'sim_bridge', params['sim_bridge'], False))
        except ConfigError as exc:
            result.error = f'parameters rejected: {exc}'
            return result
        for n in [rec, driver] + [nodes[k] for k in nodes if k != 'sim_bridge']:
            ex.add_node(n)
        driver.preroll()
        wanted = {t for t in TOPICS if t != '/parameter_events'}
        if not sc.controller:
            wanted -= {'/desired_force', '/impedance_controller/status', '/expected_torque'}
        if not spin_until(ex, lambda: wanted <= set(rec.subscriptions_by_topic), 10.0):
            missing = sorted(wanted - set(rec.subscriptions_by_topic))
            result.error = f'recorder did not subscribe to {missing} within 10 s'
            return result
        ex.add_node(nodes['sim_bridge'])
        ok = spin_until(ex, driver.done.done, wall_limit(sc))
        bridge = nodes['sim_bridge']
        result.sim_s = driver.t
        result.steps = bridge.steps
        result.lockstep_timeouts = max(0, bridge.steps - bridge.commands - 1)
        if 'impedance_controller' in nodes:
            result.holds = nodes['impedance_controller'].holds
        if not ok:
            result.error = (f'stalled at t = {driver.t:.3f} s of {sc.duration:g} s '
                            f'(wall limit {wall_limit(sc):.0f} s)')
    finally:
        result.wall_s = time.monotonic() - t_wall
        ex.shutdown()
        if rec is not None:
            close_recorder(rec)
        for n in list(nodes.values()):
            n.destroy_node()
        ctx.try_shutdown()
    return result


def run_variant(sc: Scenario, variant: str, bag_dir: pathlib.Path, processes: bool = False,
                work: Optional[pathlib.Path] = None, progress: Optional[Progress] = None,
                domain_id: Optional[int] = None) -> RunResult:
    """Run one variant of a scenario into ``bag_dir`` (which must not exist)."""
    from collab_joint_force.scenarios.spec import refusals
    reasons = refusals(sc, variant)
    if reasons:
        return RunResult(sc.name, variant, str(bag_dir), 'processes' if processes
                         else 'in-process', error='parameters rejected: ' + '; '.join(reasons))
    if processes:
        from collab_joint_force.scenarios.processes import run_processes
        return run_processes(sc, variant, bag_dir, work or bag_dir.parent, progress)
    return run_inprocess(sc, variant, bag_dir, progress, domain_id)
