"""The configuration layer (ROS-free): parameter tables, node schemas, params files, the robot.

From the bottom up:

- :mod:`~adaptive_control.config.files` -- ROS 2 params files (YAML), flattened; the shipped
  files in ``config/``;
- :mod:`~adaptive_control.config.schema` -- :class:`~adaptive_control.config.schema.Param`,
  :class:`~adaptive_control.config.schema.Schema`, the validators, the ``/**`` section
  :data:`~adaptive_control.config.schema.SHARED`, and
  :func:`~adaptive_control.config.schema.resolve`, through which each piece (a law's gains, the
  trajectory, the safety limits) reads its own table of parameters;
- :mod:`~adaptive_control.config.robot` -- the one robot resolver: the robot a set of
  parameters names, its model, and the complete parameters for it;
- :mod:`~adaptive_control.config.safety` -- the controller's input limits and safety
  parameters;
- :mod:`~adaptive_control.config.controller`, :mod:`~adaptive_control.config.plant`,
  :mod:`~adaptive_control.config.bridge` -- each node's schema, composed of the tables, and its
  validated configuration;
- :mod:`~adaptive_control.config.nodes` -- all of them together: complete params files, the
  ``params`` command, the parameter reference.

Nothing here imports rclpy (except the descriptors of
:meth:`~adaptive_control.config.schema.Schema.descriptor`, built on demand in a node).
This package's ``__init__`` imports nothing, so that the maths below it (laws, trajectory) can
import :mod:`~adaptive_control.config.schema` alone.
"""
