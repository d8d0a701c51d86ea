"""The observer's resolution check against what the bridge states: ``torque_resolution`` in.

The bridges (``sim_bridge``, ``drive_bridge``) publish the step of their effort reading [Nm], one
value per joint, on ``torque_resolution`` (std_msgs/Float64MultiArray, reliable, transient
local: a subscriber that starts later gets it at once). The observer takes the coarsest joint's
value beside its own ``torque_resolution`` parameter (the larger of the two counts) in its
whole-configuration check, :func:`collab_joint_force.schemas.observer.validate`:
``collision_threshold >= 2 x resolution`` (:func:`collab_joint_force.core.observer.limits.
resolution_reasons`), so that quantization alone never flags a contact. Hence, in a plain
``ros2 run``:

* ``ros2 param set /observer collision_threshold 0.01`` below that is refused, the reason
  naming the threshold and the resolution;
* a threshold already in force when the bridge's value arrives (a start-up override, a bridge
  started later, an encoder changed at run time) is raised to the smallest accepted one,
  through the parameters (so ``ros2 param get`` shows it), with one error line naming both.

``use_bridge_resolution: false`` leaves the bridge's value out (only the ``torque_resolution``
parameter counts): for measuring what quantization does, as the demo's ``observer_16bit``
baseline does.
"""

from __future__ import annotations

import math
from typing import Any, Callable, List

from rclpy.parameter import Parameter
from std_msgs.msg import Float64MultiArray

from collab_joint_force import qos
from collab_joint_force.core.observer.limits import proposed_threshold, resolution_reasons
from collab_joint_force.params import Config, Validator
from collab_joint_force.schemas.observer import BRIDGE_RESOLUTION


class BridgeResolution:
    """The ``torque_resolution`` the bridge states, and the check that uses it."""

    def __init__(self) -> None:
        self.value = 0.0          # [Nm], 0 = none stated yet (or the bridge cannot tell)
        self.received = 0
        self.raised = 0           # thresholds raised to the accepted minimum
        self._node: Any = None

    def validator(self, validate: Callable[..., List[str]]) -> Validator:
        """``validate`` with the bridge's value (read at each check, so it follows it)."""
        return lambda cfg: validate(cfg, self.value if cfg['use_bridge_resolution'] else 0.0)

    def subscribe(self, node: Any) -> None:
        """Subscribe ``torque_resolution`` on ``node`` (which has ``params``)."""
        self._node = node
        node.create_subscription(Float64MultiArray, 'torque_resolution', self._on_message,
                                 qos.LATCHED)

    def _on_message(self, msg: Any) -> None:
        values = [float(v) for v in msg.data]
        if not values or not all(math.isfinite(v) and v >= 0.0 for v in values):
            self._node.get_logger().warning(f'torque_resolution ignored: {values}')
            return
        self.received += 1
        self.value = max(values)
        self._enforce(self._node.params.values)

    def _enforce(self, cfg: Config) -> None:
        own = cfg['torque_resolution']
        if (not cfg['use_bridge_resolution'] or self.value <= own
                or not resolution_reasons(cfg['collision_threshold'], self.value)):
            return
        threshold, fixed = cfg['collision_threshold'], proposed_threshold(self.value)
        result = self._node.set_parameters([Parameter('collision_threshold', value=fixed)])[0]
        log = self._node.get_logger()
        if not result.successful:
            log.error(f'collision_threshold {threshold:g} Nm is below 2 x the torque resolution '
                      f'{self.value:.4g} Nm ({BRIDGE_RESOLUTION}), and raising it to '
                      f'{fixed:.4g} Nm was refused: {result.reason}')
            return
        self.raised += 1
        log.error(f'collision_threshold {threshold:g} Nm refused: below 2 x the torque '
                  f'resolution {self.value:.4g} Nm ({BRIDGE_RESOLUTION}), quantization alone '
                  f'would flag contacts; collision_threshold set to {fixed:.4g} Nm')
