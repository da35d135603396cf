"""Live view through Foxglove: the ROS-free parts of the bridge.

- :mod:`.schemas` -- ``ros2msg`` schemas of topic and service types (from the installed
  message definitions, as the bags store them);
- :mod:`.kinematics` -- the arm's URDF (with visuals) and per-link transforms by forward
  kinematics (Pinocchio);
- :mod:`.parameters` -- ROS 2 parameter values to and from the values of Foxglove's protocol;
- :mod:`.logs` -- the SDK's log records to the node's logger, one error line per client drop;
- :mod:`.layout` -- the shipped layout and its generator.

The node is :mod:`adaptive_control.nodes.foxglove_bridge`.
"""
