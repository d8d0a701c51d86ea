"""Bring-up of a CiA 402 drive over python-canopen: SDO configuration, PDO mapping.

For each node: NMT pre-operational; SDO read of 0x1000 (a node that does not answer fails here)
and of every object used (a drive lacking one fails); 0x6060 = 8 and 0x6061 read back (a drive
refusing cyclic synchronous position fails); 0x60C2 interpolation period = the SYNC period;
0x1017 heartbeat producer time; PDO mapping (RPDO1: controlword 0x6040 + target position 0x607A;
TPDO1: statusword 0x6041 + position actual 0x6064 + torque actual 0x6077; TPDO2: velocity actual
0x606C + link position 0x60E4:1; all synchronous, type 1, the other PDOs disabled). Each failure
raises :class:`DriveError`, one line naming the node id and the object.
"""

from __future__ import annotations

import logging
from typing import Any, Optional, Tuple

from collab_joint_force.drive import cia402
REQUIRED = ((0x6040, 0, 'controlword'), (0x6041, 0, 'statusword'),
            (0x6060, 0, 'modes of operation'), (0x6061, 0, 'modes of operation display'),
            (0x6064, 0, 'position actual value'), (0x606C, 0, 'velocity actual value'),
            (0x6077, 0, 'torque actual value'), (0x607A, 0, 'target position'),
            (0x60C2, 1, 'interpolation time period'),
            (0x60E4, 1, 'additional position actual value (link encoder)'),
            (0x1017, 0, 'producer heartbeat time'))
RPDO1 = ((0x6040, 0), (0x607A, 0))
TPDOS = (((0x6041, 0), (0x6064, 0), (0x6077, 0)), ((0x606C, 0), (0x60E4, 1)))


def _not_our_abort(record: logging.LogRecord) -> bool:
    """python-canopen logs the abort it sends after an SDO timeout; :class:`DriveError` says
    it in one line already."""
    return not str(record.msg).startswith('Transfer aborted by client')


logging.getLogger('canopen.sdo.client').addFilter(_not_our_abort)


class DriveError(RuntimeError):
    """Bring-up failed; the message is one line naming the node and the object."""


def interpolation_period(period: float) -> Tuple[int, int]:
    """0x60C2 (value, index) with value x 10^index = period, value <= 255."""
    for index in (-3, -4, -5, -6):
        value = period / 10.0 ** index
        if round(value) <= 255 and abs(value - round(value)) < 1e-6:
            return int(round(value)), index
    raise ValueError(f'sync_period {period} s has no exact 0x60C2 value')


def sdo(node: Any, index: int, sub: int, what: str, value: Optional[int] = None) -> int:
    """Read (``value`` None) or write one object; :class:`DriveError` naming it on failure."""
    from canopen.sdo import SdoAbortedError, SdoCommunicationError
    where = f'node {node.id}: object 0x{index:04X}:{sub} ({what})'
    try:
        obj = node.sdo[index]
        var = obj[sub] if sub or not hasattr(obj, 'raw') else obj
        if value is None:
            return var.raw
        var.raw = value
        return value
    except KeyError:
        raise DriveError(f'{where} missing from the EDS') from None
    except SdoAbortedError as exc:
        verb = 'refused' if value is not None else 'missing on the drive'
        raise DriveError(f'{where} {verb}: SDO abort 0x{exc.code:08X}') from None
    except SdoCommunicationError:
        raise DriveError(f'{where}: no answer within {node.sdo.RESPONSE_TIMEOUT:g} s '
                         '(SDO timeout): is the node id right and the drive powered?'
                         ) from None


def configure(node: Any, cfg: Any) -> None:
    """Pre-operational, check the objects, mode 8, interpolation period, heartbeat."""
    nid = node.id
    node.nmt.state = 'PRE-OPERATIONAL'
    sdo(node, 0x1000, 0, 'device type')
    for index, sub, what in REQUIRED:
        sdo(node, index, sub, what)
    try:
        sdo(node, 0x6060, 0, 'modes of operation', cia402.MODE_CSP)
    except DriveError as exc:
        raise DriveError(f'{exc} (the drive refuses mode 8, cyclic synchronous '
                         'position)') from None
    shown = sdo(node, 0x6061, 0, 'modes of operation display')
    if shown != cia402.MODE_CSP:
        raise DriveError(f'node {nid}: object 0x6061:0 (modes of operation display) '
                         f'reads {shown} after 0x6060 = 8: the drive refuses mode 8')
    value, index = interpolation_period(cfg.sync_period)
    sdo(node, 0x60C2, 1, 'interpolation time period value', value)
    sdo(node, 0x60C2, 2, 'interpolation time index', index)
    sdo(node, 0x1017, 0, 'producer heartbeat time',
        max(1, int(round(cfg.heartbeat_period * 1000))))


def map_pdos(node: Any) -> None:
    """RPDO1, TPDO1, TPDO2 as :data:`RPDO1`, :data:`TPDOS` (synchronous), the rest off."""
    from canopen.sdo import SdoAbortedError, SdoCommunicationError
    nid = node.id
    node.rpdo.read(from_od=True)
    node.tpdo.read(from_od=True)
    for pdos, cob_base, layout in ((node.rpdo, 0x200, (RPDO1,)), (node.tpdo, 0x180, TPDOS)):
        for number, pdo in pdos.map.items():
            pdo.clear()
            entries = layout[number - 1] if number <= len(layout) else ()
            for index, sub in entries:
                pdo.add_variable(index, sub)
            pdo.enabled = bool(entries)
            pdo.cob_id = cob_base + 0x100 * (number - 1) + nid
            pdo.trans_type = 1
        try:
            pdos.save()
        except (SdoAbortedError, SdoCommunicationError) as exc:
            raise DriveError(f'node {nid}: PDO mapping refused: {exc}') from None
