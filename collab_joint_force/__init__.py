"""collab_joint_force: sensorless force tracking for a collaborative joint (ICIRA 2021)."""

__version__ = '0.1.0'
PACKAGE = 'collab_joint_force'
