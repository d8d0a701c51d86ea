"""CiA 402 drives over CANopen: the master (``master``, ``bringup``), the simulated drive
(``sim``, ``drive_sim``) and the closed loop with the bus figures (``loop``). The drive logic
that does not depend on the transport is :mod:`collab_joint_force.core.cia402`."""
