"""The transport-independent CiA 402 layer: statusword, controlword, units, envelope, Axis."""

from __future__ import annotations

import math

import pytest

from collab_joint_force.drive import cia402
from collab_joint_force.drive.cia402 import Axis, Envelope, Sample, Scaling

STATES = (cia402.NOT_READY, cia402.SWITCH_ON_DISABLED, cia402.READY_TO_SWITCH_ON,
          cia402.SWITCHED_ON, cia402.OPERATION_ENABLED, cia402.QUICK_STOP_ACTIVE,
          cia402.FAULT_REACTION_ACTIVE, cia402.FAULT)


@pytest.mark.parametrize('state', STATES)
def test_statusword_round_trip(state: str) -> None:
    for follows in (False, True):
        for warning in (False, True):
            assert cia402.decode_state(cia402.statusword(state, follows, warning)) == state


def test_statusword_examples_from_drives() -> None:
    # words read from CiA 402 drives: 0x0250 switch on disabled, 0x0237 / 0x1637 enabled,
    # 0x0218 / 0x0208 fault, 0x0221 ready, 0x0233 switched on, 0x0217 quick stop
    assert cia402.decode_state(0x0250) == cia402.SWITCH_ON_DISABLED
    assert cia402.decode_state(0x0237) == cia402.OPERATION_ENABLED
    assert cia402.decode_state(0x1637) == cia402.OPERATION_ENABLED
    assert cia402.decode_state(0x0218) == cia402.FAULT
    assert cia402.decode_state(0x0221) == cia402.READY_TO_SWITCH_ON
    assert cia402.decode_state(0x0233) == cia402.SWITCHED_ON
    assert cia402.decode_state(0x0217) == cia402.QUICK_STOP_ACTIVE


def _drive_to(target_enabled: bool, state: str, cycles: int = 6) -> list:
    """Master commands applied to the drive-side transition: the path of states."""
    path, cw_prev = [state], 0
    for _ in range(cycles):
        cw = cia402.command_toward(state, target_enabled)
        state = cia402.drive_transition(state, cw, cw_prev)
        cw_prev = cw
        path.append(state)
    return path


def test_enable_path_reaches_operation_enabled_in_three_steps() -> None:
    path = _drive_to(True, cia402.SWITCH_ON_DISABLED)
    assert path[:4] == [cia402.SWITCH_ON_DISABLED, cia402.READY_TO_SWITCH_ON,
                        cia402.SWITCHED_ON, cia402.OPERATION_ENABLED]
    assert path[-1] == cia402.OPERATION_ENABLED


def test_disable_goes_through_quick_stop_to_switch_on_disabled() -> None:
    path = _drive_to(False, cia402.OPERATION_ENABLED)
    assert path[1] == cia402.QUICK_STOP_ACTIVE
    assert path[-1] == cia402.SWITCH_ON_DISABLED


def test_fault_reset_needs_a_rising_edge() -> None:
    assert cia402.drive_transition(cia402.FAULT, 0x80, 0x80) == cia402.FAULT
    assert cia402.drive_transition(cia402.FAULT, 0x0F, 0x00) == cia402.FAULT
    assert cia402.drive_transition(cia402.FAULT, 0x80, 0x00) == cia402.SWITCH_ON_DISABLED
    assert cia402.fault_reset_word(0x00) == 0x80
    assert cia402.fault_reset_word(0x80) == 0x00


def test_error_meanings() -> None:
    assert cia402.describe_error(0x8611).startswith('0x8611 following error')
    assert cia402.error_meaning(0x2310) == 'continuous over-current'
    assert cia402.error_meaning(0x2399) == 'current error'        # class of an unlisted code
    assert cia402.error_meaning(0x4321) == 'temperature error'
    assert cia402.error_meaning(0x0001) == 'unknown error'


@pytest.mark.parametrize('polarity', [1, -1])
def test_scaling_round_trips(polarity: int) -> None:
    sc = Scaling(polarity=polarity, motor_offset=123, link_offset=-77)
    for q in (-1.0, 0.0, 0.3, 2.5):
        assert abs(sc.target_angle(sc.target_counts(q)) - q) < 2 * math.pi / (2 ** 17 * 100)
        assert abs(sc.link_angle(sc.link_counts(q)) - q) < 2 * math.pi / 2 ** 21
    assert abs(sc.torque(sc.torque_permille(3.6)) - 3.6) <= 0.5e-3 * 0.4 * 100
    assert abs(sc.velocity(sc.velocity_counts(0.7)) - 0.7) < 1e-4
    # a link turn is N motor turns of motor_cpr increments
    assert sc.target_counts(2 * math.pi) - sc.target_counts(0.0) == polarity * 2 ** 17 * 100


def test_envelope_clamps_range_then_step() -> None:
    env = Envelope(-1.0, 1.0, 0.01)
    assert env.limit(0.005, 0.0) == (0.005, False)
    assert env.limit(0.5, 0.0) == (0.01, True)
    assert env.limit(5.0, 0.995) == (1.0, True)
    assert env.limit(math.nan, 0.2) == (0.2, True)


def _sample(state: str, q: float) -> Sample:
    return Sample(cia402.statusword(state), q, 0.0, q, 0.0)


def test_axis_no_jump_enable_then_steps_toward_command() -> None:
    axis = Axis(Envelope(-3.0, 3.0, 0.01), command_timeout=0.1)
    axis.set_command(0.5, 0.0)                    # a command far away, before enabling
    axis.update(_sample(cia402.SWITCHED_ON, 0.2))
    assert axis.output(0.0) == (cia402.CW_ENABLE_OPERATION, 0.2)
    axis.update(_sample(cia402.OPERATION_ENABLED, 0.2))
    assert axis.output(0.002) == (cia402.CW_ENABLE_OPERATION, 0.2)   # first: the actual one
    cw, target = axis.output(0.003)
    assert cw == cia402.CW_ENABLE_OPERATION and target == pytest.approx(0.21)
    for k in range(100):
        axis.set_command(0.5, 0.004 + 0.002 * k)
        cw, target = axis.output(0.004 + 0.002 * k)
    assert target == pytest.approx(0.5)


def test_axis_command_timeout_holds() -> None:
    axis = Axis(Envelope(-3.0, 3.0, 1.0), command_timeout=0.1)
    axis.update(_sample(cia402.OPERATION_ENABLED, 0.0))
    assert axis.output(0.0)[1] == 0.0
    axis.set_command(0.3, 0.0)
    assert axis.output(0.05)[1] == pytest.approx(0.3) and not axis.stale
    axis.set_command(0.3, 0.0)
    assert axis.output(0.2)[1] == pytest.approx(0.3) and axis.stale   # holds, says so
    axis.set_command(0.4, 0.21)
    assert axis.output(0.21)[1] == pytest.approx(0.4) and not axis.stale


def test_axis_fault_holds_and_recover_resets_with_edge() -> None:
    axis = Axis(Envelope(), command_timeout=1.0)
    axis.update(_sample(cia402.FAULT, 0.1))
    assert axis.output(0.0) == (cia402.CW_DISABLE_VOLTAGE, 0.1)
    axis.recover()
    assert axis.output(0.002)[0] == cia402.CW_FAULT_RESET
    assert axis.output(0.004)[0] == cia402.CW_DISABLE_VOLTAGE
    axis.update(_sample(cia402.SWITCH_ON_DISABLED, 0.1))
    assert axis.output(0.006)[0] == cia402.CW_SHUTDOWN


def test_axis_shutdown_phases() -> None:
    axis = Axis(Envelope(), command_timeout=1.0)
    axis.update(_sample(cia402.OPERATION_ENABLED, 0.1))
    axis.output(0.0)
    axis.stop('quick_stop')
    assert axis.output(0.002) == (cia402.CW_QUICK_STOP, 0.1)
    axis.update(_sample(cia402.QUICK_STOP_ACTIVE, 0.1))
    axis.stop('disable')
    assert axis.output(0.004)[0] == cia402.CW_DISABLE_VOLTAGE
