"""The closed loop run as separate processes and timed, two ways.

As deployed over DDS (``sim_bridge``, ``observer``, ``impedance_controller``), timed against
two floors (``make bench`` runs it through :mod:`collab_joint_force.bench`):

* :mod:`.run`: starts and times the configurations, the recorder run and the replay speed
* :mod:`.probe`: its processes: the real nodes plus timestamps
* :mod:`.floor`: the same three-process loop in plain Python, no ROS
* :mod:`.ros_floor`: the loop's three hops over rclpy with no work
* :mod:`.stats`: the figures of one loop run from the timestamps

Over a CAN bus (``drive_sim`` + ``drive_bridge`` in place of the simulated bridge):

* :mod:`.can`: the loop over python-can's ``udp_multicast`` bus, the bus figures
  (``python -m collab_joint_force.bench.loop.can``)

May import: what ``bench/`` may (``scenarios/`` and every layer below it); only the modules
that start nodes import ``nodes/``.
"""
