"""The named QoS profiles every node uses, in one place.

Control topics are ``KEEP_LAST 1``: a consumer that falls behind must see the newest sample,
never a queue of stale ones (measured here: reliable depth 10 queues 10-20 cycles of latency once
a consumer lags). Publishers offer reliable (so any subscriber, ros2 topic echo or a reliable
ros2_control consumer, matches) and our subscribers ask best effort (they match any publisher, and
a lost joint state is replaced 2 ms later by a fresher one: retransmitting an old one only adds
latency). Slow state topics (contact flag, status,
diagnostics) are reliable with a small depth; ``/clock`` follows rosbag2's player.

ros2_control's joint_state_broadcaster (publisher of ``joint_states``) and forward command
controllers (subscribers of ``~/commands``) use ``rclcpp::SystemDefaultsQoS()``, which leaves
every policy to the DDS. On Fast DDS (the graph of this rmw, read back with
``get_publishers_info_by_topic``) that is a reliable, transient-local, keep-last writer of Fast
DDS's default depth 1 and a best-effort, volatile reader: the same reliability and history as
here, so either side matches the other. Durability differs on purpose: a transient-local
``position_command`` would hand a restarted bridge (or drive) a command computed before it
restarted, so the control topics stay volatile (a transient-local subscriber, the one kind
that would not match, is not what any control consumer uses).

"A message was lost" (``ros2 topic echo`` on a control topic): a reliable keep-last-10 reader
in another process counting rmw's message-lost events saw none in 3 runs of 3 s at 500 Hz
against these keep-last-1 publishers, and 0, 4 and 5 events against keep-last-10 ones
(2026-12-17, a loaded 2-core machine), so deeper publisher history is not the cure; the
``ros2`` CLI is not available here to check the echo itself.
"""

from rclpy.qos import (DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy)

_RELIABLE, _BEST_EFFORT = ReliabilityPolicy.RELIABLE, ReliabilityPolicy.BEST_EFFORT


def _volatile(depth: int, reliability: ReliabilityPolicy) -> QoSProfile:
    """A keep-last ``depth``, volatile profile of that reliability (every profile here)."""
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth, reliability=reliability,
                      durability=DurabilityPolicy.VOLATILE)


#: publishers of joint_states, external_torque, position_command: newest sample only.
CONTROL_PUB = _volatile(1, _RELIABLE)

#: subscriptions to the control topics: newest sample, no retransmission.
CONTROL_SUB = _volatile(1, _BEST_EFFORT)

#: commands from people and tools (desired_force, reference_position): reliable, newest only.
COMMAND = _volatile(1, _RELIABLE)

#: contact flag, ~/status, ~/ground_truth: reliable, a short queue.
STATE = _volatile(10, _RELIABLE)

#: /diagnostics, as diagnostic_updater publishes it.
DIAGNOSTICS = _volatile(10, _RELIABLE)

#: /clock, as rosbag2's player publishes it.
CLOCK = _volatile(1, _BEST_EFFORT)

#: facts a consumer started later must get at once (the bridges' ``torque_resolution``):
#: reliable, transient_local, the last value only (what a latched ROS 1 topic was).
LATCHED = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1, reliability=_RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)
