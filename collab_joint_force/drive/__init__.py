"""CiA 402 drives over CANopen (python-canopen): the protocol, the master, a drive's bring-up
and a simulated drive.

May import: ``core/``, ``params``, ``conversions``, ``cdr``, ``qos`` (the layers below; the
simulated drive steps ``core.sim``); not ``schemas/``, ``nodes/`` or anything above.

* :mod:`.master`: the CANopen master (NMT, SDO, PDO, SYNC, EMCY, heartbeat)
* :mod:`.bringup`: bring-up of one drive: SDO configuration, PDO mapping
* :mod:`.cia402`: the CiA 402 drive logic, transport-free
* :mod:`.sim_drive`: ``drive_sim``, a simulated drive on a CAN bus, and its EDS
"""
