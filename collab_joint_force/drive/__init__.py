"""CiA 402 drives over CANopen (python-canopen); the transport-free drive logic is
:mod:`collab_joint_force.core.cia402`.

* :mod:`.master`: the CANopen master (NMT, SDO, PDO, SYNC, EMCY, heartbeat)
* :mod:`.bringup`: bring-up of one drive: SDO configuration, PDO mapping
* :mod:`.sim`: ``drive_sim``, a simulated drive on a CAN bus, and its EDS
* :mod:`.loop`: the closed loop over a CAN bus in separate processes, the bus figures
"""
