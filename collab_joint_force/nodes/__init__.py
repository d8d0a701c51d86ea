"""Thin ROS 2 nodes: parameters, message conversion, calls into the core, publishing."""

#: node name -> module with its SCHEMA and main(); one YAML of defaults each in config/.
NODE_MODULES = {
    'sim_bridge': 'collab_joint_force.nodes.sim_bridge',
    'observer': 'collab_joint_force.nodes.observer',
    'impedance_controller': 'collab_joint_force.nodes.impedance_controller',
    'recorder': 'collab_joint_force.nodes.recorder',
    'player': 'collab_joint_force.nodes.player',
    'drive_bridge': 'collab_joint_force.nodes.drive_bridge',
}
