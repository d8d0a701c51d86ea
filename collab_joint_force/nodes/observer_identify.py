"""The observer node's payload identification: ``~/identify``, continuous mode, diagnostics.

The math is :mod:`collab_joint_force.core.observer.payload` (RLS on the observer's own
regressor), run on every accepted joint state with the contact flag by the node's
:class:`~collab_joint_force.core.observer.cycle.ObserverCycle` (which also keeps the free-motion
noise floor). This module only wires it to the node: ``~/identify`` (std_srvs/Trigger)
identifies from the last ``identify_window`` seconds and applies ``load_mass``,
``friction_coulomb`` and ``friction_viscous`` through the node's own parameters
(``set_parameters_atomically``: the schema's checks, the observer's bumpless swap, a
``/parameter_events`` message a bag records, ``ros2 param get`` shows it);
``identify_continuous`` applies the continuous estimate the cycle proposes (at most every
``cycle.CONTINUOUS_PERIOD`` seconds of stamps) the same way. On an arm (``model: urdf``)
``~/identify`` fits an end-effector payload instead (mass and centre of mass on the last
body's regressor, :class:`~collab_joint_force.arm.payload.PayloadWindow` over the last
``identify_window`` seconds of free motion) and applies ``ee_payload_mass`` and
``ee_payload_com`` the same way.
"""

from __future__ import annotations

from typing import Any, Dict, Optional, Tuple

import numpy as np
from rclpy.parameter import Parameter

from collab_joint_force.core.observer.cycle import ObserverCycle
from collab_joint_force.core.observer.identification import Identification
from collab_joint_force.core.observer.limits import proposed_threshold
from collab_joint_force.core.observer.payload import PayloadIdentifier
from collab_joint_force.params import Config
from collab_joint_force.schemas.observer import (IDENTIFIED as NAMES, IDENTIFIED_ARM,
                                                 identified_values, identify_params,
                                                 identify_unavailable, monitor_params)

#: an identification must leave at most this fraction of the threshold as rms residual
MAX_RMS_OF_THRESHOLD = 0.5
IDENTIFY_KEYS = {'identify_window', 'identify_min_time', 'identify_min_range',
                 'identify_time_constant', 'model_error_hold'}


class NodeIdentifier:
    """Identification side of the observer node (``node``: the ObserverNode, ``cycle`` its
    per-sample cycle: the identifier is ``cycle.identifier``, None when unavailable)."""

    def __init__(self, node: Any, cycle: ObserverCycle, cfg: Config) -> None:
        self.node = node
        self.core: Optional[PayloadIdentifier] = cycle.identifier
        self.floor = cycle.floor
        self.unavailable = identify_unavailable(cfg)
        self.last: Optional[Identification] = None
        self.applied = 0
        self.continuous_applied = 0
        self._from_continuous = False
        self.arm: Any = None            # an arm's payload window (model urdf)
        self.arm_last = ''
        if cfg['model'] == 'urdf':
            from collab_joint_force.arm.payload import PayloadWindow
            self.arm = PayloadWindow(cycle.observer.model, cfg['identify_window'])

    def sample(self, t: float, q: np.ndarray, r: np.ndarray, status: str) -> None:
        """An estimate of the node's, with the observer's status (an arm's window keeps it;
        the single joint's identifier has it from the cycle)."""
        if self.arm is not None:
            if status in ('init', 'reset'):
                self.arm.restart(t)
            self.arm.add(t, q, r)

    # ------------------------------------------------------------------ parameters
    def reconfigure(self, cfg: Config, changed: Dict[str, Any]) -> None:
        """Follow the node's parameters (called from its apply hook)."""
        if self.arm is not None:
            if set(changed) & set(IDENTIFIED_ARM):
                self.arm.clear()      # its estimates were the old model's
            if 'identify_window' in changed:
                self.arm.window = cfg['identify_window']
        c = self.core
        if c is None:
            return
        if set(changed) & set(NAMES):
            c.set_theta(identified_values(cfg), restart=not self._from_continuous)
        if set(changed) & {'Ka', 'Kb'}:
            # every row stays a valid equation y = Phi theta: both sides went through the
            # same filter; only the rows' scale changes with the gains
            c.filter.ka[:] = cfg['Ka']
            c.filter.kb[:] = cfg['Kb']
            c.filter._cache.clear()
        if 'max_gap' in changed:
            c.filter.max_gap = cfg['max_gap']
        if 'friction_v_eps' in changed:
            c.regressor.v_eps = cfg['friction_v_eps']
            c.forget()          # the stored rows used the old friction shape
        if set(changed) & IDENTIFY_KEYS:
            c.params = identify_params(cfg)
            c.monitor = monitor_params(cfg)
        if 'identify_continuous' in changed:
            c.set_continuous(cfg['identify_continuous'])

    # ------------------------------------------------------------------ samples
    def apply_continuous(self, theta: np.ndarray) -> None:
        """The cycle's continuous proposal, through the node's parameters."""
        if self._apply(theta, continuous=True)[0]:
            self.continuous_applied += 1

    def _apply(self, theta: np.ndarray, continuous: bool = False) -> Tuple[bool, str]:
        params = [Parameter(n, value=float(v)) for n, v in zip(NAMES, theta)]
        self._from_continuous = continuous
        try:
            res = self.node.set_parameters_atomically(params)
        finally:
            self._from_continuous = False
        return bool(res.successful), res.reason

    # ------------------------------------------------------------------ service
    def on_identify(self, request: Any, response: Any) -> Any:
        """``~/identify``: identify from the window and apply, or say why not."""
        if self.arm is not None:
            return self._identify_arm(response)
        if self.core is None:
            response.success, response.message = False, self.unavailable
            return response
        cfg = self.node.params.values
        res = self.core.identify(max_rms=MAX_RMS_OF_THRESHOLD * cfg['collision_threshold'])
        self.last = res
        if not res.ok:
            response.success, response.message = False, f'not applied: {res.summary()}'
            return response
        ok, reason = self._apply(res.theta)
        if ok:
            self.applied += 1
        note = '' if cfg['friction_compensation'] else (
            ' (friction_compensation is off: the friction values are stored, not used)')
        response.success = ok
        response.message = (f'applied: {res.summary()}{note}' if ok
                            else f'identified but refused by the parameters: {reason}')
        return response

    def _identify_arm(self, response: Any) -> Any:
        """``~/identify`` on an arm: the end-effector payload (module docstring)."""
        cfg = self.node.params.values
        if self.arm.span < cfg['identify_min_time']:
            response.success = False
            response.message = (f'not applied: {self.arm.span:.1f} s of free motion in the '
                                f"window, identify_min_time is {cfg['identify_min_time']:g} s")
            self.arm_last = response.message
            return response
        found, why = self.arm.fit(cfg['ee_payload_mass'], tuple(cfg['ee_payload_com']))
        max_rms = MAX_RMS_OF_THRESHOLD * cfg['collision_threshold']
        if found is not None and found.rms > max_rms:
            found, why = None, (f'the fit leaves {found.rms:.3f} Nm rms, above {max_rms:.3g} '
                                '(half the collision_threshold): the window was not free '
                                'motion (a contact, a push) or the motion was too fast')
        if found is None:
            response.success, response.message = False, f'not applied: {why}'
            self.arm_last = response.message
            return response
        res = self.node.set_parameters_atomically([
            Parameter('ee_payload_mass', value=float(found.mass)),
            Parameter('ee_payload_com', value=[float(c) for c in found.com])])
        summary = (f'payload {found.mass:.3f} kg at ({", ".join(f"{c:.3f}" for c in found.com)})'
                   f' m, fit rms {found.rms:.3f} Nm over {found.samples} samples')
        if res.successful:
            self.applied += 1
        response.success = bool(res.successful)
        response.message = (f'applied: {summary}' if res.successful
                            else f'identified but refused by the parameters: {res.reason}')
        self.arm_last = response.message
        return response

    # ------------------------------------------------------------------ diagnostics
    def diagnostics(self, cfg: Config) -> Tuple[int, str, Dict[str, Any]]:
        """(level, message or '', key/values) for the observer's /diagnostics."""
        values: Dict[str, Any] = {n: f'{cfg[n]:.6g}' for n in NAMES}
        values['torque_resolution'] = f"{cfg['torque_resolution']:.4g}"
        values['collision_threshold_min'] = f"{proposed_threshold(cfg['torque_resolution']):.4g}"
        floor = self.floor.peak
        values['free_residual_peak'] = f'{floor:.4g}'    # measured, no flag, last 60 s
        level, message = self._verdict(cfg, values)
        if not level and floor > 0.5 * cfg['collision_threshold']:
            level, message = 1, (f'noise floor: the estimate without a contact reached '
                                 f'{floor:.3g} Nm in the last {len(self.floor)} s, above half '
                                 f"the collision_threshold {cfg['collision_threshold']:g} Nm: "
                                 'false contacts are likely (identify, or raise it)')
        return level, message, values

    def _verdict(self, cfg: Config, values: Dict[str, Any]) -> Tuple[int, str]:
        """The identification's values (into ``values``) and the model-error verdict."""
        if self.arm is not None:
            values['identify'] = self.arm_last or 'not run'
            values['identify_applied'] = self.applied
            return 0, ''
        if self.core is None:
            values['identify'] = self.unavailable
            return 0, ''
        res = self.last
        values['identify'] = 'not run' if res is None else res.summary()
        if res is not None:
            values.update({'identify_ok': res.ok,
                           'identify_residual_before': f'{res.rms_before:.4g}',
                           'identify_residual_after': f'{res.rms_after:.4g}',
                           'identify_condition': f'{res.condition:.4g}',
                           'identify_std': [float(f'{x:.3g}') for x in res.std]})
        values['identify_applied'] = self.applied
        values['identify_continuous'] = self.core.continuous
        values['continuous_applied'] = self.continuous_applied
        est = self.core.continuous_estimate
        if est is not None:
            values['continuous_estimate'] = [round(float(x), 6) for x in est]
        fit = self.core.fit_result
        if fit is None:
            return 0, ''
        values['held_flag_fit'] = fit.summary(self.core.names)
        if not fit.model_error:
            return 0, ''
        action = ('identify_continuous is adapting' if self.core.continuous
                  else 'call ~/identify')
        return 1, (f'model error, not a contact: the held contact flag follows q and dq/dt '
                   f'(R2 {fit.r2:.3f}); {action}')
