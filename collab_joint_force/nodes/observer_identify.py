"""The observer node's payload identification: ``~/identify``, continuous mode, diagnostics.

The math is :mod:`collab_joint_force.core.observer.payload` (RLS on the observer's own regressor).
This
module only wires it to the node: every accepted joint state goes to the identifier with the
contact flag; ``~/identify`` (std_srvs/Trigger) identifies from the last ``identify_window``
seconds and applies ``load_mass``, ``friction_coulomb`` and ``friction_viscous`` through the
node's own parameters (``set_parameters_atomically``: the schema's checks, the observer's
bumpless swap, a ``/parameter_events`` message a bag records, ``ros2 param get`` shows it);
``identify_continuous`` applies the continuous estimate the same way every
:data:`CONTINUOUS_PERIOD` seconds of stamps while it moves.
"""

from __future__ import annotations

from collections import deque
import math
from typing import Any, Deque, Dict, Optional, Tuple

import numpy as np
from rclpy.parameter import Parameter

from collab_joint_force.core.dynamics import RigidBodyModel
from collab_joint_force.core.observer.identification import Identification
from collab_joint_force.core.observer.limits import proposed_threshold
from collab_joint_force.core.observer.payload import PayloadIdentifier
from collab_joint_force.params import Config
from collab_joint_force.schemas.observer import identify_params, monitor_params

#: the identified parameters, in the identifier's order (shared friction)
NAMES = ('load_mass', 'friction_coulomb', 'friction_viscous')
#: the continuous mode applies its estimate at most this often [s of stamps]
CONTINUOUS_PERIOD = 0.5
#: an identification must leave at most this fraction of the threshold as rms residual
MAX_RMS_OF_THRESHOLD = 0.5
#: the free-motion noise floor: peak |estimate| without a flag over this many 1 s buckets
FLOOR_BUCKETS = 60
IDENTIFY_KEYS = {'identify_window', 'identify_min_time', 'identify_min_range',
                 'identify_time_constant', 'model_error_hold'}


def theta_of(cfg: Config) -> np.ndarray:
    """The identified parameters' current values."""
    return np.array([float(cfg[n]) for n in NAMES])


class NodeIdentifier:
    """Identification side of the observer node (``node``: the ObserverNode)."""

    def __init__(self, node: Any, model: RigidBodyModel, cfg: Config) -> None:
        self.node = node
        self.core: Optional[PayloadIdentifier] = None
        self.unavailable = ''
        if cfg['model'] != 'single_joint':
            self.unavailable = ('identification in the node needs model single_joint (the '
                                f"core also fits two_link), got {cfg['model']}")
        else:
            self.core = PayloadIdentifier(model, theta_of(cfg), [cfg['Ka']], [cfg['Kb']],
                                          cfg['friction_v_eps'], cfg['max_gap'],
                                          identify_params(cfg), monitor_params(cfg))
            self.core.set_continuous(cfg['identify_continuous'])
        self.last: Optional[Identification] = None
        self.applied = 0
        self.continuous_applied = 0
        self._from_continuous = False
        self._next_apply = -math.inf
        self._floor: Deque[float] = deque(maxlen=FLOOR_BUCKETS)   # per-second peaks
        self._bucket_end = -math.inf

    # ------------------------------------------------------------------ parameters
    def reconfigure(self, cfg: Config, changed: Dict[str, Any]) -> None:
        """Follow the node's parameters (called from its apply hook)."""
        c = self.core
        if c is None:
            return
        if set(changed) & set(NAMES):
            c.set_theta(theta_of(cfg), restart=not self._from_continuous)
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
    def step(self, stamp: float, q: np.ndarray, qd: np.ndarray, tau: np.ndarray,
             flagged: bool, r: np.ndarray) -> None:
        """One accepted joint state, the observer's flag and estimate after it."""
        if not flagged:
            peak = float(np.max(np.abs(r)))
            if stamp >= self._bucket_end or not self._floor:
                self._floor.append(peak)
                self._bucket_end = stamp + 1.0
            elif peak > self._floor[-1]:
                self._floor[-1] = peak
        c = self.core
        if c is None:
            return
        c.step(stamp, q, qd, tau, flagged)
        if c.continuous and stamp >= self._next_apply:
            self._next_apply = stamp + CONTINUOUS_PERIOD
            new = c.proposal()
            if new is not None and self._apply(new, continuous=True):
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

    # ------------------------------------------------------------------ diagnostics
    def diagnostics(self, cfg: Config) -> Tuple[int, str, Dict[str, Any]]:
        """(level, message or '', key/values) for the observer's /diagnostics."""
        values: Dict[str, Any] = {n: f'{cfg[n]:.6g}' for n in NAMES}
        values['torque_resolution'] = f"{cfg['torque_resolution']:.4g}"
        values['collision_threshold_min'] = f"{proposed_threshold(cfg['torque_resolution']):.4g}"
        floor = max(self._floor) if self._floor else math.nan
        values['free_residual_peak'] = f'{floor:.4g}'    # measured, no flag, last 60 s
        level, message = self._verdict(cfg, values)
        if not level and floor > 0.5 * cfg['collision_threshold']:
            level, message = 1, (f'noise floor: the estimate without a contact reached '
                                 f'{floor:.3g} Nm in the last {len(self._floor)} s, above half '
                                 f"the collision_threshold {cfg['collision_threshold']:g} Nm: "
                                 'false contacts are likely (identify, or raise it)')
        return level, message, values

    def _verdict(self, cfg: Config, values: Dict[str, Any]) -> Tuple[int, str]:
        """The identification's values (into ``values``) and the model-error verdict."""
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
