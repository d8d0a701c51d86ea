"""Soak: the closed loop for 30 minutes of simulated time (``CJF_SOAK_MINUTES`` shortens it).

Bridge (lockstep, publishes /clock), observer and controller (``use_sim_time``) run in this
process, as in test_impedance_controller_node's closed-loop test. The run is free motion, then
rounds of ROUND seconds, then free motion again. Each round changes the surface (position,
stiffness, a moving surface every other round) while in free motion, approaches it, tracks a
sequence of desired forces (steps and a sine) while gains change on the controller (B, sigma)
and on the observer (Ka, Kb with the controller's obs_wn), then releases and goes back to free
motion. Asserted:

* memory: RSS (``/proc/self/status``) at the end at most ``RSS_GROWTH_MB`` above its value
  after the first round (the test's own buffers are allocated and touched up front);
* latency: the 10th percentile of the per-cycle wall time (and of the process CPU time) over
  the last 10 % of cycles at most ``LATENCY_RATIO`` times that over the first 10 % (plus
  ``LATENCY_SLACK``); the median and p99 are printed (on a shared host they follow the other
  processes' load, 0.4 <-> 1.5 ms, which says nothing about this loop);
* no NaN or infinity in any message the three nodes published (checked every cycle on the
  message objects they publish: joint state, estimate, command, status; the plant's ground
  truth every 5th cycle);
* the contact force never above the largest Fd + ``PEAK_MARGIN`` (the impact of the 0.1 rad/s
  approach on the 20000 N/m surface reaches 5.2 Nm for Fd = 2.9 Nm);
* no give-up hold, no watchdog hold, no rejected input;
* no drift of the observer estimate in free motion: the mean estimate of the free segments at
  the start and at the end each within ``FREE_MEAN_BOUND`` of zero and within
  ``FREE_DRIFT_BOUND`` of each other;
* tracking does not degrade: mean |Fd - F| of the settled windows of the last cycle of rounds
  within ``TRACK_DEGRADE`` of the first.

``CJF_SOAK_DUMP=<file.npz>`` saves the per-cycle wall and CPU times, the estimate, RSS samples,
and the contact force and controller phase every 5th cycle, for a closer look.
"""

from __future__ import annotations

import math
import os
import time
from typing import Any, Dict, List

import numpy as np
import pytest

MINUTES = float(os.environ.get('CJF_SOAK_MINUTES', '30'))
PERIOD = 0.002               # bridge period [s]
FREE = 30.0                  # free-motion segments at the start and end [s]
ROUND = 60.0                 # one round of surface change, contact, release [s]
FREE_REF = -0.10             # free-motion reference centre [rad] (surfaces are >= 0.02)
FREE_AMP = 0.04              # free-motion reference sine amplitude [rad]
FREE_HZ = 0.25
SURFACES = [(0.02, 10000.0, False), (0.05, 5000.0, True), (0.03, 20000.0, False),
            (0.08, 8000.0, True)]          # (position rad, stiffness N/m, moving)
FORCES = [2.9, 1.5, 4.0, 'sine', 2.9]       # desired force of the contact steps [Nm]
FD_MAX = 4.0                                # the largest of them (the sine peaks at 3.5)
PEAK_MARGIN = 1.5                           # the contact force never exceeds FD_MAX + this
STEP = 7.0                                  # length of each contact step [s]
GAINS = [({'B': 45.0, 'sigma': 0.01}, {'Ka': 2000.0, 'Kb': 0.045}, 44.7),
         ({'B': 60.0, 'sigma': 0.02}, {'Ka': 3000.0, 'Kb': 0.0365}, 54.8)]
RSS_GROWTH_MB = 8.0
LATENCY_RATIO = 1.5
LATENCY_SLACK = 0.1e-3
FREE_MEAN_BOUND = 0.1        # [Nm]
FREE_DRIFT_BOUND = 0.02      # [Nm]
TRACK_DEGRADE = 0.05         # [Nm]


def _params(**kw: object) -> list:
    from rclpy.parameter import Parameter
    return [Parameter(k, value=v) for k, v in kw.items()]


def _rss_kb() -> int:
    with open('/proc/self/status', encoding='ascii') as fh:
        for line in fh:
            if line.startswith('VmRSS:'):
                return int(line.split()[1])
    return -1


class Plan:
    """What the driver commands at simulated time t: (Fd, reference) and one-off events;
    ``free`` the free-motion segments at the start and end [s]."""

    def __init__(self, total: float, free: float = FREE) -> None:
        self.total, self.free = total, free
        self.rounds = max(int((total - 2 * free) // ROUND), 0)
        self.t_end_free = free + self.rounds * ROUND     # the final free segment starts here

    def round_of(self, t: float) -> int:
        return int((t - self.free) // ROUND) if self.free <= t < self.t_end_free else -1

    def surface(self, r: int) -> tuple:
        return SURFACES[r % len(SURFACES)]

    def free_ref(self, t: float) -> float:
        return FREE_REF + FREE_AMP * math.sin(2 * math.pi * FREE_HZ * t)

    def command(self, t: float) -> tuple:
        """(Fd [Nm], reference [rad], kind) at ``t``; kind in free/approach/contact/release."""
        r = self.round_of(t)
        if r < 0:
            return 0.0, self.free_ref(t), 'free'
        u = t - self.free - r * ROUND
        pos = self.surface(r)[0]
        if u < 8.0:
            return 0.0, self.free_ref(t), 'free'
        if u < 10.0 + STEP * len(FORCES):
            # approach: the reference moves at 0.1 rad/s to 10 mrad inside the surface
            start = self.free_ref(self.free + r * ROUND + 8.0)
            ref = min(start + 0.1 * (u - 8.0), pos + 0.01)
            if u < 10.0:
                return FORCES[0], ref, 'approach'
            fd = FORCES[int((u - 10.0) // STEP)]
            if fd == 'sine':
                fd = 2.5 + 1.0 * math.sin(2 * math.pi * 0.5 * (u - 10.0))
            return float(fd), ref, 'contact'
        # release: Fd off, then the reference goes back to free space at 0.1 rad/s
        t_rel = 10.0 + STEP * len(FORCES)
        ref = max(pos + 0.01 - 0.1 * max(u - t_rel - 1.0, 0.0),
                  self.free_ref(t))
        return 0.0, ref, 'release'

    def settled(self, t: float) -> bool:
        """A contact-step window where the force has settled (the last 3 s of a step)."""
        r = self.round_of(t)
        if r < 0:
            return False
        u = t - self.free - r * ROUND - 10.0
        k = int(u // STEP) if u >= 0 else -1
        return 0 <= k < len(FORCES) and FORCES[k] != 'sine' and u - k * STEP >= STEP - 3.0


def _gains(g: int) -> tuple:
    return GAINS[g % len(GAINS)]


def replay_offline(plan: Plan, until: float) -> tuple:
    """The plan through the one closed-loop stepper (core/closed_loop.py: the nodes' cores
    and rules without DDS, the soak's surface and gain changes applied as the nodes apply
    them), to ``until`` [s]; returns the stamps at which a collision was flagged and the
    detector's largest input ``z`` (the surprise, against ``collision_threshold``) [Nm]."""
    from collab_joint_force.core.closed_loop import ClosedLoop
    from collab_joint_force.core.sim.plant import FlexibleJointPlant
    from collab_joint_force.params import node_config
    from collab_joint_force.schemas import schema_module
    from collab_joint_force.schemas.impedance_controller import (build_controller, law_config,
                                                                 reaction_config)
    from collab_joint_force.schemas.observer import build_cycle
    from collab_joint_force.schemas.sim_bridge import environment, plant_config

    def cfg(name: str, over: Dict[str, Any]) -> Dict[str, Any]:
        m = schema_module(name)
        return dict(node_config(m.SCHEMA, m.validate, over))
    pos0, k0, _ = SURFACES[0]
    bc = cfg('sim_bridge', dict(mode='lockstep', surface_position=pos0, surface_stiffness=k0))
    oc, cc = cfg('observer', {}), cfg('impedance_controller', dict(Kv=2000.0))
    surface, dist = environment(bc)
    plant = FlexibleJointPlant(plant_config(bc), surface, dist, seed=bc['seed'])
    loop = ClosedLoop(plant, build_cycle(oc), build_controller(cc), cc, reaction_config(cc),
                      lambda t: plan.command(t)[0], lambda t: plan.command(t)[1],
                      q0=bc['q0'], period=PERIOD, q_min=bc['q_min'], q_max=bc['q_max'])
    cur_round, gain_mark, onsets, was, z_max = -2, -1, [], False, 0.0
    for _ in range(int(round(until / PERIOD))):
        t = loop.plant.t
        r = plan.round_of(t)
        if r != cur_round and r >= 0:
            pos, k, moving = plan.surface(r)
            bc.update(surface_position=pos, surface_stiffness=k, surface_motion=(
                f'{{type: sine, amplitude: 0.004, freq_hz: 0.2, start: {t:.3f}}}'
                if moving else ''))
            loop.plant.set_surface(environment(bc)[0])
        cur_round = r
        if r >= 0:
            u = t - plan.free - r * ROUND
            g = 2 * r + (1 if u >= 10.0 + 2.5 * STEP else 0)
            if g != gain_mark:
                gain_mark = g
                c_gains, o_gains, wn = _gains(g)
                cc.update(obs_wn=wn, **c_gains)
                assert loop.controller.set_config(law_config(cc)) == []
                oc.update(o_gains)
                loop.observer.observer.set_gains(Ka=oc['Ka'], Kb=oc['Kb'], K1=oc['K1'],
                                                 order=oc['order'])
        c = loop.step().sample.collision
        now = c is not None and bool(c.active[0])
        if c is not None:
            z_max = max(z_max, float(c.surprise[0]))
        if now and not was:
            onsets.append(loop.plant.t)
        was = now
    return onsets, z_max


# -m slow (25 s; make test was over its 10-minute budget): the soak's plan offline, beside the
# soak itself, which is slow too; CI runs both
@pytest.mark.slow
def test_soak_plan_offline_has_no_false_collision() -> None:
    """One round of the soak's plan (every surface and Fd step of round 0, the gain change,
    the release) offline in ~15 s: no collision. The soak at 5891faa flagged one in the
    release (75.9 s of a 2-minute soak: the expectation fell to 0 with the contact flag while
    1.2 Nm were still on; issue 24 item 3); on main before the release's unloading model the
    offline replay's surprise reached 0.14 Nm there (threshold 0.08), without latching only
    because it fell within min_duration; the free motion's noise peaks at ~0.06 Nm."""
    plan = Plan(2 * 2.0 + ROUND, free=2.0)
    onsets, z_max = replay_offline(plan, plan.total)
    assert onsets == [] and z_max < 0.08, (onsets, z_max)


@pytest.mark.slow
def test_soak(closed_loop: Any) -> None:
    from rclpy.node import Node
    from std_msgs.msg import Float64MultiArray
    from collab_joint_force.core.law.status import PHASE_HOLD

    total = MINUTES * 60.0
    plan = Plan(total)
    n_total = int(round(total / PERIOD))
    pos0, k0, _ = SURFACES[0]
    loop = closed_loop(bridge=dict(surface_position=pos0, surface_stiffness=k0),
                       controller=dict(Kv=2000.0))
    bridge, obs, ctl, executor = loop.bridge, loop.obs, loop.ctl, loop.executor
    fd_pub, ref_pub = loop.fd_pub, loop.ref_pub

    # the test's own buffers: allocated and touched now, so they do not count as growth
    wall = np.ones(n_total + 1, dtype=np.float32)
    cpu = np.ones(n_total + 1, dtype=np.float32)
    est = np.ones(n_total + 1, dtype=np.float32)
    rss: List[tuple] = []
    force5 = np.ones(n_total // 5 + 1, dtype=np.float32)    # contact force every 5th cycle
    phase5 = np.ones(n_total // 5 + 1, dtype=np.int8)       # controller phase every 5th cycle
    err_sum: Dict[int, List[float]] = {}                     # round -> [sum |ef|, count]
    events: List[str] = []
    fd_msg, ref_msg = Float64MultiArray(data=[0.0]), Float64MultiArray(data=[0.0])
    js, et, cmd, status = bridge._js, obs._out, ctl._cmd, ctl._status

    def set_params(node: Node, **kw: object) -> None:
        res = node.set_parameters(_params(**kw))
        assert all(r.successful for r in res), f'{node.get_name()} {kw}: {res}'

    def on_round(r: int, t: float) -> None:
        pos, k, moving = plan.surface(r)
        motion = (f'{{type: sine, amplitude: 0.004, freq_hz: 0.2, start: {t:.3f}}}'
                  if moving else '')
        set_params(bridge, surface_position=pos, surface_stiffness=k, surface_motion=motion)
        events.append(f'round {r} at {t:.0f} s: surface {pos} rad, {k:g} N/m'
                      + (', moving' if moving else ''))

    def on_gains(g: int) -> None:
        c_gains, o_gains, wn = GAINS[g % len(GAINS)]
        set_params(ctl, obs_wn=wn, **c_gains)
        set_params(obs, **o_gains)

    t_wall0 = time.monotonic()
    deadline = t_wall0 + max(120.0, 3.0 * total)     # 0.4-1.5 ms wall per 2 ms cycle seen
    last_step = -1
    prev_wall, prev_cpu = time.monotonic(), time.process_time()
    cur_round, gain_mark = -2, -1
    step_ok = True
    while bridge.steps < n_total:
        executor.spin_once(timeout_sec=0.05)
        k = bridge.steps
        if k == last_step:
            assert time.monotonic() < deadline, f'soak too slow: {bridge.plant.t:.1f} s sim'
            continue
        last_step = k
        now_w, now_c = time.monotonic(), time.process_time()
        wall[k] = now_w - prev_wall
        cpu[k] = now_c - prev_cpu
        prev_wall, prev_cpu = now_w, now_c
        t = bridge.plant.t
        # every message the nodes published last is finite (sum propagates NaN and inf), and
        # every 50th cycle the plant's whole ground truth
        step_ok = math.isfinite(sum(js.position) + sum(js.velocity) + sum(js.effort)
                                + sum(et.effort) + sum(cmd.data) + sum(status.position))
        if k % 5 == 0:
            g = bridge.plant.truth()
            step_ok = step_ok and math.isfinite(g.q + g.qd + g.theta + g.theta_d + g.tau_j
                                                + g.tau_m + g.tau_ext + g.contact_force)
            force5[k // 5] = g.contact_force
            phase5[k // 5] = ctl.core.phase[0]
        if not step_ok:
            break
        est[k] = et.effort[0] if et.effort else 0.0
        r = plan.round_of(t)
        if r != cur_round:
            cur_round = r
            if r >= 0:
                on_round(r, t)
        if r >= 0:
            u = t - FREE - r * ROUND
            g = 2 * r + (1 if u >= 10.0 + 2.5 * STEP else 0)
            if g != gain_mark:
                gain_mark = g
                on_gains(g)
            if plan.settled(t):
                fd, _, _ = plan.command(t)
                acc = err_sum.setdefault(r, [0.0, 0])
                acc[0] += abs(fd - bridge.plant.truth().contact_force)
                acc[1] += 1
        if k % 5000 == 0:
            rss.append((t, _rss_kb()))
            assert ctl.core.phase.max() != PHASE_HOLD, \
                f'controller gave up (ef_max hold) at {t:.1f} s: {events[-1:]}'
        fd, ref, _ = plan.command(t)
        if fd_msg.data[0] != fd or k % 25 == 0:
            fd_msg.data = [fd]
            fd_pub.publish(fd_msg)
        ref_msg.data = [ref]
        ref_pub.publish(ref_msg)
    elapsed = time.monotonic() - t_wall0
    rss.append((bridge.plant.t, _rss_kb()))
    on_gains(0)

    assert step_ok, f'non-finite value published at {bridge.plant.t:.3f} s'
    n = n_total
    lo, hi = slice(max(n // 100, 1), n // 10), slice(n - n // 10, n)
    w0, w1 = float(np.median(wall[lo])), float(np.median(wall[hi]))
    c0, c1 = float(np.median(cpu[lo])), float(np.median(cpu[hi]))
    p0, p1 = float(np.percentile(wall[lo], 99)), float(np.percentile(wall[hi], 99))
    # the asserted figure: the 10th percentile, the cycles nothing else interrupted (on a
    # shared 2-core host the median moves 0.4 <-> 1.5 ms with the other processes' load;
    # work that grows with the run shifts every percentile)
    f0, f1 = float(np.percentile(wall[lo], 10)), float(np.percentile(wall[hi], 10))
    g0, g1 = float(np.percentile(cpu[lo], 10)), float(np.percentile(cpu[hi], 10))
    after_first = next((kb for t, kb in rss if t >= FREE + ROUND), rss[0][1])
    growth = (rss[-1][1] - after_first) / 1024.0
    skip = int(2.0 / PERIOD)
    free0 = est[skip:int(FREE / PERIOD)]
    free1 = est[int(plan.t_end_free / PERIOD) + skip:n]
    m0, m1 = float(np.mean(free0)), float(np.mean(free1))
    per_round = {r: e[0] / e[1] for r, e in err_sum.items() if e[1]}
    k_peak = int(np.argmax(force5[:n // 5]))
    peak = (float(force5[k_peak]), k_peak * 5 * PERIOD)
    peaks = [float(np.max(force5[int((FREE + r * ROUND) / PERIOD) // 5:
                                 int((FREE + (r + 1) * ROUND) / PERIOD) // 5]))
             for r in range(plan.rounds)]
    cycle = len(SURFACES)
    first = [per_round[r] for r in range(min(cycle, plan.rounds)) if r in per_round]
    last_r = range(plan.rounds - cycle, plan.rounds) if plan.rounds >= 2 * cycle else []
    last = [per_round[r] for r in last_r if r in per_round]
    summary = [
        f'soak: {total:.0f} s simulated ({plan.rounds} rounds) in {elapsed:.0f} s wall, '
        f'{n} cycles',
        f'wall per cycle (first -> last 10 %): p10 {f0 * 1e3:.3f} -> {f1 * 1e3:.3f} ms, median '
        f'{w0 * 1e3:.3f} -> {w1 * 1e3:.3f} ms, p99 {p0 * 1e3:.2f} -> {p1 * 1e3:.2f} ms; CPU '
        f'p10 {g0 * 1e3:.3f} -> {g1 * 1e3:.3f} ms, median {c0 * 1e3:.3f} -> {c1 * 1e3:.3f} ms',
        f'RSS {rss[0][1] / 1024:.1f} MB at start, {after_first / 1024:.1f} MB after round 0, '
        f'{rss[-1][1] / 1024:.1f} MB at end (growth {growth:+.2f} MB)',
        f'free-motion estimate mean: start {m0:+.4f} Nm, end {m1:+.4f} Nm '
        f'(drift {m1 - m0:+.4f} Nm)',
        'tracking mean |Fd - F| per round (settled steps): '
        + ', '.join(f'{per_round[r]:.4f}' for r in sorted(per_round)),
        f'peak contact force {peak[0]:.3f} Nm at {peak[1]:.1f} s (largest Fd {FD_MAX} Nm); '
        'per round: ' + ', '.join(f'{p:.2f}' for p in peaks),
        f'force oscillations detected (stiffness raised) {int(ctl.core.osc_events.sum())}; '
        f'controller holds {ctl.holds}, rejected {ctl._bad.count}; observer resets '
        f'{obs._resets}, rejected {obs._bad.count}; bridge rejected {bridge._bad.count}, '
        f'clamped {bridge.clamped}; lockstep waits > 40 ms: {int(np.sum(wall[1:n] > 0.04))}',
    ]
    print('\n' + '\n'.join(summary))
    if os.environ.get('CJF_SOAK_DUMP'):
        np.savez(os.environ['CJF_SOAK_DUMP'], wall=wall, cpu=cpu, est=est, rss=np.array(rss),
                 force5=force5, phase5=phase5)
    text = '\n'.join(summary)
    assert growth <= RSS_GROWTH_MB, text
    assert peak[0] <= FD_MAX + PEAK_MARGIN, text
    assert f1 <= LATENCY_RATIO * f0 + LATENCY_SLACK, text
    assert g1 <= LATENCY_RATIO * g0 + LATENCY_SLACK, text
    assert ctl.holds == 0 and ctl._bad.count == 0 and obs._bad.count == 0, text
    assert bridge._bad.count == 0, text
    assert abs(m0) <= FREE_MEAN_BOUND and abs(m1) <= FREE_MEAN_BOUND, text
    assert abs(m1 - m0) <= FREE_DRIFT_BOUND, text
    if first and last:
        assert sum(last) / len(last) <= sum(first) / len(first) + TRACK_DEGRADE, text
