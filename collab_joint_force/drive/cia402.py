"""CiA 402 (IEC 61800-7-201) drive profile logic, independent of the transport.

Nothing here knows about CAN: the same functions serve a CANopen master (``drive_bridge``), the
simulated drive (``drive_sim``) and, later, an EtherCAT (CoE) master, which uses the same object
dictionary. Time is passed in explicitly; no wall clock is read.

Power drive state machine (statusword 0x6041, bits 0-3, 5, 6; ``x`` = don't care)::

    Not ready to switch on   xxxx xxxx x0xx 0000
    Switch on disabled       xxxx xxxx x1xx 0000
    Ready to switch on       xxxx xxxx x01x 0001
    Switched on              xxxx xxxx x01x 0011
    Operation enabled        xxxx xxxx x01x 0111
    Quick stop active        xxxx xxxx x00x 0111
    Fault reaction active    xxxx xxxx x0xx 1111
    Fault                    xxxx xxxx x0xx 1000

Controlword 0x6040 commands (bits 0-3 and 7): shutdown 0x06 (transitions 2, 6, 8), switch on
0x07 (3, 5), enable operation 0x0F (4, 16), disable voltage 0x00 (7, 9, 10, 12), quick stop
0x02 (7, 10, 11), fault reset 0x80 on its rising edge (15).

Units: the drive counts position in increments of its motor encoder (0x6064 position actual,
0x607A target position), the link encoder in 0x60E4 (additional position actual value, sub 1),
velocity 0x606C in motor increments per second, torque 0x6077 in thousandths of the rated
torque 0x6076 (motor side). :class:`Scaling` converts to link-side SI units.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Dict, Optional, Tuple

# --------------------------------------------------------------------------- state machine
NOT_READY = 'NOT READY TO SWITCH ON'
SWITCH_ON_DISABLED = 'SWITCH ON DISABLED'
READY_TO_SWITCH_ON = 'READY TO SWITCH ON'
SWITCHED_ON = 'SWITCHED ON'
OPERATION_ENABLED = 'OPERATION ENABLED'
QUICK_STOP_ACTIVE = 'QUICK STOP ACTIVE'
FAULT_REACTION_ACTIVE = 'FAULT REACTION ACTIVE'
FAULT = 'FAULT'

#: (mask, value) of the statusword for each state, checked in this order.
STATUS_PATTERNS = (
    (FAULT_REACTION_ACTIVE, 0x4F, 0x0F),
    (FAULT, 0x4F, 0x08),
    (NOT_READY, 0x4F, 0x00),
    (SWITCH_ON_DISABLED, 0x4F, 0x40),
    (READY_TO_SWITCH_ON, 0x6F, 0x21),
    (SWITCHED_ON, 0x6F, 0x23),
    (OPERATION_ENABLED, 0x6F, 0x27),
    (QUICK_STOP_ACTIVE, 0x6F, 0x07),
)

#: The statusword bits 0-6 a drive reports in each state (quick stop bit 5 set unless stopping).
STATUS_BITS = {NOT_READY: 0x00, SWITCH_ON_DISABLED: 0x40, READY_TO_SWITCH_ON: 0x21,
               SWITCHED_ON: 0x23, OPERATION_ENABLED: 0x27, QUICK_STOP_ACTIVE: 0x07,
               FAULT_REACTION_ACTIVE: 0x0F, FAULT: 0x08}

SW_FAULT = 1 << 3
SW_VOLTAGE_ENABLED = 1 << 4
SW_WARNING = 1 << 7
SW_REMOTE = 1 << 9
SW_TARGET_REACHED = 1 << 10
SW_INTERNAL_LIMIT = 1 << 11
SW_FOLLOWS_COMMAND = 1 << 12     # CSP: the drive follows the target value
SW_FOLLOWING_ERROR = 1 << 13     # CSP

CW_DISABLE_VOLTAGE = 0x00
CW_QUICK_STOP = 0x02
CW_SHUTDOWN = 0x06
CW_SWITCH_ON = 0x07
CW_ENABLE_OPERATION = 0x0F
CW_FAULT_RESET = 0x80

MODE_CSP = 8   # modes of operation 0x6060: cyclic synchronous position


def decode_state(statusword: int) -> str:
    """The state named by a statusword (an unknown pattern reads as not ready)."""
    for name, mask, value in STATUS_PATTERNS:
        if statusword & mask == value:
            return name
    return NOT_READY


def statusword(state: str, follows: bool = False, warning: bool = False) -> int:
    """The statusword a drive in ``state`` reports (voltage and remote bits set)."""
    sw = STATUS_BITS[state] | SW_REMOTE
    if state not in (NOT_READY, SWITCH_ON_DISABLED):
        sw |= SW_VOLTAGE_ENABLED
    if follows and state == OPERATION_ENABLED:
        sw |= SW_FOLLOWS_COMMAND
    if warning:
        sw |= SW_WARNING
    return sw


def command_toward(state: str, enable: bool) -> int:
    """The controlword that moves a drive in ``state`` one transition toward Operation
    enabled (``enable``) or Switch on disabled (not ``enable``). Fault needs
    :func:`fault_reset_word` instead (an edge, not a level)."""
    if not enable:
        if state == OPERATION_ENABLED:
            return CW_QUICK_STOP
        return CW_DISABLE_VOLTAGE
    return {SWITCH_ON_DISABLED: CW_SHUTDOWN, READY_TO_SWITCH_ON: CW_SWITCH_ON,
            SWITCHED_ON: CW_ENABLE_OPERATION, OPERATION_ENABLED: CW_ENABLE_OPERATION,
            QUICK_STOP_ACTIVE: CW_DISABLE_VOLTAGE}.get(state, CW_DISABLE_VOLTAGE)


def fault_reset_word(previous_controlword: int) -> int:
    """Fault reset acts on the rising edge of bit 7: 0x80 after a word without it, else 0."""
    return CW_DISABLE_VOLTAGE if previous_controlword & CW_FAULT_RESET else CW_FAULT_RESET


def drive_transition(state: str, controlword: int, previous_controlword: int) -> str:
    """The state a drive enters from ``state`` on ``controlword`` (the drive's side of the
    state machine, used by the simulated drive). Transition numbers as in CiA 402."""
    cw = controlword & 0x8F
    if state == FAULT:
        rising = controlword & CW_FAULT_RESET and not previous_controlword & CW_FAULT_RESET
        return SWITCH_ON_DISABLED if rising else FAULT                      # 15
    if state in (NOT_READY, FAULT_REACTION_ACTIVE):
        return state
    low = cw & 0x0F
    if low & 0x02 == 0:                                                      # disable voltage
        return SWITCH_ON_DISABLED                                            # 7, 9, 10, 12
    if low & 0x06 == 0x02:                                                   # quick stop
        if state == OPERATION_ENABLED:
            return QUICK_STOP_ACTIVE                                         # 11
        return SWITCH_ON_DISABLED if state != QUICK_STOP_ACTIVE else state   # 7, 10
    if state == QUICK_STOP_ACTIVE:
        return OPERATION_ENABLED if low == 0x0F else state                   # 16
    if low & 0x07 == 0x06:                                                   # shutdown
        return READY_TO_SWITCH_ON                                            # 2, 6, 8
    if low == 0x07:                                                          # switch on
        return SWITCHED_ON if state in (READY_TO_SWITCH_ON, SWITCHED_ON,
                                        OPERATION_ENABLED) else state        # 3, 5
    if low == 0x0F:                                                          # enable op.
        if state == SWITCHED_ON or state == OPERATION_ENABLED:
            return OPERATION_ENABLED                                         # 4
        if state == READY_TO_SWITCH_ON:
            return SWITCHED_ON                                               # 3 (3+4)
    return state


# --------------------------------------------------------------------------- error codes
#: Emergency error codes (CiA 301 / CiA 402), also the value of 0x603F (error code).
ERROR_CODES: Dict[int, str] = {
    0x0000: 'no error',
    0x1000: 'generic error',
    0x2310: 'continuous over-current',
    0x2320: 'short circuit at the outputs',
    0x3210: 'DC link over-voltage',
    0x3220: 'DC link under-voltage',
    0x4210: 'excess temperature of the device',
    0x4310: 'excess temperature of the drive',
    0x5113: 'supply voltage of the electronics low',
    0x5530: 'data storage (non-volatile memory) error',
    0x6010: 'software reset (watchdog)',
    0x7121: 'motor blocked',
    0x7300: 'sensor error',
    0x7305: 'incremental sensor 1 fault (motor encoder)',
    0x7306: 'incremental sensor 2 fault (link encoder)',
    0x8110: 'CAN overrun (objects lost)',
    0x8120: 'CAN in error passive mode',
    0x8130: 'life guard or heartbeat error',
    0x8140: 'recovered from bus off',
    0x8250: 'RPDO timeout',
    0x8611: 'following error (position deviation too large)',
    0x8612: 'reference limit (software position limit)',
    0xFF00: 'device specific',
}
#: (mask, value, meaning) of the code classes, for codes missing from :data:`ERROR_CODES`.
ERROR_CLASSES = ((0xFF00, 0x1000, 'generic'), (0xF000, 0x2000, 'current'),
                 (0xF000, 0x3000, 'voltage'), (0xF000, 0x4000, 'temperature'),
                 (0xFF00, 0x5000, 'device hardware'), (0xF000, 0x6000, 'device software'),
                 (0xFF00, 0x7000, 'additional modules'), (0xF000, 0x8000, 'monitoring'),
                 (0xFF00, 0x9000, 'external error'), (0xFF00, 0xF000, 'additional functions'),
                 (0xFF00, 0xFF00, 'device specific'))


def error_meaning(code: int) -> str:
    """The meaning of an EMCY / 0x603F error code: the exact code or else its class."""
    if code in ERROR_CODES:
        return ERROR_CODES[code]
    for mask, value, text in ERROR_CLASSES:
        if code & mask == value:
            return f'{text} error'
    return 'unknown error'


def describe_error(code: int) -> str:
    """``0x8611 following error (...)``: the code and its meaning, for logs and diagnostics."""
    return f'0x{code:04X} {error_meaning(code)}'


# --------------------------------------------------------------------------- units
@dataclass(frozen=True)
class Scaling:
    """Drive units <-> link-side SI units of one joint.

    ``theta = polarity (motor_counts - motor_offset) 2 pi / (motor_cpr N)`` [rad, link side]
    ``q = polarity (link_counts - link_offset) 2 pi / link_cpr`` [rad]
    ``qd = polarity v_counts 2 pi / (motor_cpr N)`` [rad/s]
    ``tau = polarity t_permille / 1000 rated_torque N`` [Nm, link side]
    ``tau_j = transmission_stiffness (theta - q)`` (dual-encoder joint torque)
    """

    motor_cpr: float = 2 ** 17        # motor encoder increments per motor revolution
    link_cpr: float = 2 ** 21         # link encoder increments per link revolution
    gear_ratio: float = 100.0
    rated_torque: float = 0.4         # Nm at the motor (0x6076)
    polarity: int = 1                 # +1 or -1
    motor_offset: int = 0             # motor increments at q = 0
    link_offset: int = 0              # link increments at q = 0
    transmission_stiffness: float = 1.0e4   # Nm/rad, for the dual-encoder torque

    @property
    def _rad_per_motor_count(self) -> float:
        return 2.0 * math.pi / (self.motor_cpr * self.gear_ratio)

    def motor_angle(self, counts: int) -> float:
        """Motor angle in link-side radians from 0x6064."""
        return self.polarity * (counts - self.motor_offset) * self._rad_per_motor_count

    def link_angle(self, counts: int) -> float:
        """Link angle [rad] from 0x60E4:1."""
        return self.polarity * (counts - self.link_offset) * 2.0 * math.pi / self.link_cpr

    def velocity(self, counts_per_s: int) -> float:
        """Link-side velocity [rad/s] from 0x606C."""
        return self.polarity * counts_per_s * self._rad_per_motor_count

    def torque(self, permille: int) -> float:
        """Link-side torque [Nm] from 0x6077."""
        return self.polarity * permille * 1e-3 * self.rated_torque * self.gear_ratio

    def target_counts(self, q: float) -> int:
        """0x607A (motor increments) for a link angle q [rad]; the drive's dual-loop servo
        tracks the link at ``q`` (its motor encoder scale times the gear ratio)."""
        return int(round(self.polarity * q / self._rad_per_motor_count)) + self.motor_offset

    def target_angle(self, counts: int) -> float:
        """Inverse of :meth:`target_counts`."""
        return self.motor_angle(counts)

    # inverse conversions, the drive's side (the simulated drive reports through these)
    def motor_counts(self, theta: float) -> int:
        return self.target_counts(theta)

    def link_counts(self, q: float) -> int:
        return int(round(self.polarity * q * self.link_cpr / (2.0 * math.pi))) + self.link_offset

    def velocity_counts(self, qd: float) -> int:
        return int(round(self.polarity * qd / self._rad_per_motor_count))

    def torque_permille(self, tau: float) -> int:
        return int(round(self.polarity * tau * 1e3 / (self.rated_torque * self.gear_ratio)))

    def joint_torque(self, theta: float, q: float) -> float:
        """Dual-encoder joint torque K_t (theta - q) [Nm]."""
        return self.transmission_stiffness * (theta - q)


# --------------------------------------------------------------------------- envelope
@dataclass(frozen=True)
class Envelope:
    """Where a target may go: ``q_min <= q <= q_max`` [rad] and ``|q_k - q_{k-1}| <= max_step``
    [rad per cycle]."""

    q_min: float = -math.pi
    q_max: float = math.pi
    max_step: float = 0.002

    def limit(self, wanted: float, previous: float) -> Tuple[float, bool]:
        """(target, limited): ``wanted`` clamped to the range, then to one step from
        ``previous``. A non-finite ``wanted`` holds ``previous``."""
        if not math.isfinite(wanted):
            return previous, True
        q = min(max(wanted, self.q_min), self.q_max)
        q = min(max(q, previous - self.max_step), previous + self.max_step)
        return q, q != wanted


# --------------------------------------------------------------------------- one axis
@dataclass
class Sample:
    """What a drive reported at one SYNC, in SI units."""

    statusword: int
    position: float          # link [rad]
    velocity: float          # [rad/s]
    motor_angle: float       # link side [rad]
    torque_actual: float     # [Nm], from 0x6077
    joint_torque: float = math.nan   # [Nm], K_t (theta - q) from the two encoders


class Axis:
    """The master's logic for one CiA 402 drive in CSP, called once per cycle.

    ``update(sample)`` with the drive's report, ``set_command(q, t)`` with the last command,
    ``output(t) -> (controlword, target [rad])`` for the next cycle. Rules:

    * while not Operation enabled the target is the actual position; on the cycle the drive
      reports Operation enabled the target starts from the actual position (enabling never
      moves the joint), then follows the command within the :class:`Envelope`;
    * no command for ``command_timeout`` [s]: the target holds the position it had
      (``stale`` is True) until a new command arrives, which is then approached by steps;
    * a Fault: the target is the actual position, the axis stays down until :meth:`recover`.
    """

    def __init__(self, envelope: Envelope, command_timeout: float) -> None:
        self.envelope = envelope
        self.command_timeout = command_timeout
        self.want_enabled = True
        self.sample: Optional[Sample] = None
        self.state = NOT_READY
        self.target: Optional[float] = None
        self.controlword = CW_DISABLE_VOLTAGE
        self._command: Optional[float] = None
        self._command_t = -math.inf
        self._reset_pending = False
        self.limited = 0
        self.stale = False
        self.frozen = False          # hold the target, ignore commands (e.g. heartbeat lost)
        self.stopping = ''           # '', 'quick_stop' or 'disable': the shutdown sequence

    def update(self, sample: Sample) -> None:
        self.sample = sample
        self.state = decode_state(sample.statusword)

    def set_command(self, q: float, t: float) -> None:
        self._command = q
        self._command_t = t

    def enable(self) -> None:
        self.want_enabled = True

    def disable(self) -> None:
        self.want_enabled = False

    def recover(self) -> None:
        """Reset a fault (edge on bit 7) and enable again, starting from the actual position."""
        self._reset_pending = True
        self.want_enabled = True
        self.frozen = False

    def stop(self, phase: str) -> None:
        """Shutdown: 'quick_stop' (Operation enabled -> Quick stop active), then 'disable'
        (disable voltage: Switch on disabled)."""
        self.stopping = phase

    @property
    def enabled(self) -> bool:
        return self.state == OPERATION_ENABLED

    def output(self, t: float) -> Tuple[int, float]:
        """(controlword, target [rad]) to send for the next cycle; needs one sample first."""
        actual = self.sample.position if self.sample is not None else 0.0
        if self.state in (FAULT, FAULT_REACTION_ACTIVE):
            cw = fault_reset_word(self.controlword) if self._reset_pending else CW_DISABLE_VOLTAGE
            self.target = None
            self.controlword = cw
            return cw, actual
        self._reset_pending = False
        if self.stopping:
            quick = self.stopping == 'quick_stop' and self.state == OPERATION_ENABLED
            self.controlword = CW_QUICK_STOP if quick else CW_DISABLE_VOLTAGE
            return self.controlword, self.target if self.target is not None else actual
        cw = command_toward(self.state, self.want_enabled)
        if self.state != OPERATION_ENABLED or not self.want_enabled:
            self.target = None
            self.controlword = cw
            return cw, actual
        if self.target is None:             # first enabled cycle: the actual position
            self.target = actual
            self.controlword = cw
            return cw, actual
        self.stale = t - self._command_t > self.command_timeout
        if self._command is not None and not self.stale and not self.frozen:
            self.target, limited = self.envelope.limit(self._command, self.target)
            self.limited += limited
        self.controlword = cw
        return cw, self.target
