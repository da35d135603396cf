"""The parameters of the ``foxglove_bridge`` node (ROS-free): its schema.

The node (:mod:`adaptive_control.nodes.foxglove_bridge`) declares, describes and checks them
from :data:`SCHEMA`; every parameter is read-only (set at start-up).
"""
from __future__ import annotations

from .schema import Param, Schema, gt, one_of

NODE_NAME = 'foxglove_bridge'
DEFAULT_PORT = 8765
#: services not offered through the bridge by default: every node's parameter and
#: type-description services (the parameters are served as parameters)
DEFAULT_SERVICE_EXCLUDE = [
    r'.*/(describe|get|list|set)_parameters(_atomically)?$', r'.*/get_parameter_types$',
    r'.*/get_type_description$']

SCHEMA = Schema(NODE_NAME, [
    Param('host', 'string', 'address the WebSocket server listens on', default='127.0.0.1'),
    Param('port', 'int', 'TCP port of the WebSocket server (0 = any free port)',
          default=DEFAULT_PORT, range=(0, 65535)),
    Param('discovery_period', 'double', 'how often the graph is searched for topics, '
          'services and nodes', 's', default=1.0, range=(0.05, 60.0), validators=(gt(0.0),)),
    Param('topics.include', 'string_array', 'regular expressions: topics served (full match)',
          default=['.*']),
    Param('topics.exclude', 'string_array', 'regular expressions: topics not served',
          default=[]),
    Param('services.exclude', 'string_array', 'regular expressions: services not offered',
          default=DEFAULT_SERVICE_EXCLUDE),
    Param('reliability', 'string', 'QoS of the bridge\'s readers of volatile topics: '
          'best_effort never makes a publisher resend or wait', default='best_effort',
          validators=(one_of('best_effort', 'reliable'),)),
    Param('depth', 'int', 'history depth of the bridge\'s readers', default=100,
          range=(1, 100000)),
    Param('backlog', 'int', 'messages queued per client in the server; beyond, the oldest '
          'data message is dropped', default=1024, range=(1, 1000000)),
    Param('robot', 'string', 'the arm of the transforms: "" = the URDF the graph publishes on '
          'description_topic (sim_plant does); else a shipped name (reyes_kelly, panda) or a '
          'URDF path', default=''),
    Param('description_topic', 'string', 'std_msgs/String topic of the robot\'s URDF '
          '(transient local)', default='/robot_description'),
    Param('publish_robot_description', 'bool', 'with robot set: also publish its URDF on '
          'description_topic (a graph without sim_plant, e.g. a replayed bag)', default=False),
    Param('visual_description_topic', 'string', 'bridge channel of the URDF with stick-figure '
          'visuals added (what the 3D panel draws; std_msgs/String)',
          default='/foxglove/robot_description'),
    Param('joint_states_topic', 'string', 'JointState topic of the arm\'s pose',
          default='/joint_states'),
    Param('reference_topic', 'string', 'JointState topic of the desired pose ("" = none)',
          default='/adaptive_controller/reference'),
    Param('desired_prefix', 'string', 'frame prefix of the desired pose\'s links',
          default='desired/'),
    Param('tf_topic', 'string', 'bridge channel of the transforms (foxglove.FrameTransforms)',
          default='/tf'),
    Param('tf_rate', 'double', 'transforms per second at most, per pose', 'Hz', default=30.0,
          range=(0.1, 1000.0), validators=(gt(0.0),)),
    Param('nice', 'int', 'niceness of every thread of the bridge (0 = unchanged): on a busy '
          'machine the loop\'s nodes get the CPU first', default=10, range=(0, 19)),
    Param('call_timeout', 'double', 'how long a parameter or service call through the bridge '
          'waits for the node', 's', default=5.0, range=(0.1, 600.0), validators=(gt(0.0),)),
]).read_only()
