"""CiA 402 drives over CANopen (python-canopen).

* :mod:`.master`: the CANopen master (NMT, SDO, PDO, SYNC, EMCY, heartbeat)
* :mod:`.bringup`: bring-up of one drive: SDO configuration, PDO mapping
* :mod:`.cia402`: the CiA 402 drive logic, transport-free
* :mod:`.sim_drive`: ``drive_sim``, a simulated drive on a CAN bus, and its EDS
"""
