"""The named QoS profiles every node uses, in one place.

Control topics are ``KEEP_LAST 1``: a consumer that falls behind must see the newest sample,
never a queue of stale ones (measured here: reliable depth 10 queues 10-20 cycles of latency once
a consumer lags). Publishers offer reliable (so any subscriber, ros2 topic echo or a reliable
ros2_control consumer, matches) and our subscribers ask best effort (they match any publisher, and
a lost joint state is replaced 2 ms later by a fresher one: retransmitting an old one only adds
latency). Slow state topics (contact flag, status,
diagnostics) are reliable with a small depth; ``/clock`` follows rosbag2's player.
"""

from rclpy.qos import (DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy)

#: publishers of joint_states, external_torque, position_command: newest sample only.
CONTROL_PUB = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                         reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.VOLATILE)

#: subscriptions to the control topics: newest sample, no retransmission.
CONTROL_SUB = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                         reliability=ReliabilityPolicy.BEST_EFFORT,
                         durability=DurabilityPolicy.VOLATILE)

#: commands from people and tools (desired_force, reference_position): reliable, newest only.
COMMAND = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                     reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.VOLATILE)

#: contact flag, ~/status, ~/ground_truth: reliable, a short queue.
STATE = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                   reliability=ReliabilityPolicy.RELIABLE,
                   durability=DurabilityPolicy.VOLATILE)

#: /diagnostics, as diagnostic_updater publishes it.
DIAGNOSTICS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                         reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.VOLATILE)

#: /clock, as rosbag2's player publishes it.
CLOCK = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                   reliability=ReliabilityPolicy.BEST_EFFORT,
                   durability=DurabilityPolicy.VOLATILE)
