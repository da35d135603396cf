"""The parameters of the ``sim_plant`` node: its schema and validated configuration (ROS-free).

:data:`SCHEMA` declares every parameter once (see :mod:`adaptive_control.config.schema`);
every parameter of the plant is read-only (set at start-up). :class:`PlantConfig` checks the
flat values against the schema and builds the robot model
(:func:`adaptive_control.config.robot.load_model`) and the plant
(:func:`adaptive_control.plants.make_plant`).

``interface`` picks the plant's ROS interface: ``native`` (its own topics) or ``ros2_control``
(a stand-in for a ros2_control robot; the ``ros2_control.*`` parameters, see
:mod:`sim_plant.node`): :attr:`PlantConfig.state_joint_names` and
:attr:`PlantConfig.state_order` give the JointState's names and where each comes from,
:attr:`PlantConfig.command_index` the model joint of each command entry.
"""
from __future__ import annotations

import math

from ..plants import PLANT_KINDS, make_plant, payload_change, plant_substeps
from ..timebase import NS_PER_S, period_ns
from .robot import check_model_params, load_model, schema_defaults
from ..robots.reyes_kelly import ReyesKelly
from .schema import SHARED, Derived, Param, Schema, ge, gt, length, one_of, size_of, unique

NODE_NAME = 'sim_plant'
MODES = ('realtime', 'lockstep')
#: the plant's ROS interface: its own topics, or those of a ros2_control robot
INTERFACES = ('native', 'ros2_control')
#: ros2_control interface: the order of the JointState names
JOINT_ORDERS = ('model', 'reversed')
#: in ``ros2_control.extra_joints``: stands for the robot's name
ROBOT_PLACEHOLDER = '<robot>'

_JOINT = size_of('joints', 'one per joint')

SCHEMA = Schema(NODE_NAME, [
    *SHARED,
    Param('rate', 'double', 'sampling rate; sample k has the stamp k * round(1e9 / rate) ns',
          'Hz', range=(1.0, 100000.0), validators=(gt(0.0),)),
    Param('q0', 'double_array', 'initial joint positions', 'rad', validators=(_JOINT,)),
    Param('q_dot0', 'double_array', 'initial joint velocities', 'rad/s', validators=(_JOINT,)),
    Param('engine', 'string', "builtin: the model's own dynamics (the compiled closed form "
          'for the paper\'s arm, Pinocchio for a URDF); pinocchio: RK4 of pinocchio.aba plus the '
          "URDF's friction; mujoco: MuJoCo loading the URDF (damping, frictionloss)",
          default='builtin', validators=(one_of(*PLANT_KINDS, what='engine'),)),
    Param('saturate', 'bool', 'clip the commanded torque to [-tau_max, tau_max]'),
    Param('substeps', 'int', 'integration steps per 1 ms (per period at 1 kHz; at another rate '
          'ceil(substeps 1000 / rate) per period, so the step is fixed in seconds, as offline): '
          'RK4 sub-steps (builtin, pinocchio; the smooth Coulomb term is stiff near v = 0), or '
          'MuJoCo steps (mujoco)', range=(1, 10000)),
    Param('mode', 'string', 'realtime: a wall-clock timer at the rate; lockstep: wait for the '
          'torque of each state (and publish /clock)', default='realtime',
          validators=(one_of(*MODES),)),
    Param('duration', 'double', 'simulated time to run, then exit 0 (0 = forever)', 's',
          default=0.0, range=(0.0, 1.0e9)),
    Param('noise.seed', 'int', 'seed of the measurement noise generator', default=0,
          range=(0, 2**31 - 1)),
    Param('noise.position_std', 'double', 'standard deviation of the noise added to the '
          'published position', 'rad', default=0.0, range=(0.0, 10.0)),
    Param('noise.velocity_std', 'double', 'standard deviation of the noise added to the '
          'published velocity', 'rad/s', default=0.0, range=(0.0, 100.0)),
    Param('payload.time', 'double', 'simulated time of a payload change (payload.mass, or '
          'theta := payload.theta); < 0 = none', 's', default=-1.0, range=(-1.0, 1.0e9)),
    Param('payload.mass', 'double', 'a point mass added at payload.time on payload.link at '
          'payload.offset (any engine; 0 = none)', 'kg', default=0.0, range=(0.0, 1.0e6),
          validators=(ge(0.0),)),
    Param('payload.link', 'string', 'link carrying payload.mass; empty = the child link of '
          'the last joint', default=''),
    Param('payload.offset', 'double_array', 'position of payload.mass in the frame of '
          'payload.link', 'm', default=[0.0, 0.0, 0.0],
          validators=(length(3, 'x, y, z'),)),
    Param('payload.theta', 'double_array', "the paper's arm, builtin engine: true parameters "
          'after the payload change (instead of payload.mass)',
          default=Derived(lambda d: list(d['model.theta']), 'model.theta'),
          validators=(size_of('model.theta', 'one per model parameter'),)),
    Param('torque_timeout', 'double', 'real time: no torque for this long -> apply zero torque '
          'and warn; 0 = never', 's', default=0.02, range=(0.0, 3600.0)),
    Param('wait_for_controller', 'double', 'wait up to this long for a controller (subscribed '
          'to the states, publishing torques) before sample 0; 0 = do not wait', 's',
          default=30.0, range=(0.0, 3600.0)),
    Param('min_subscribers', 'int', 'readers of the state topic (controller, recorder, ...) to '
          'wait for before sample 0', default=1, range=(0, 1000)),
    Param('lockstep_retry', 'double', 'lock-step: publish the current state again if its '
          'torque has not come within this long', 's', default=2.0, range=(0.01, 3600.0),
          validators=(gt(0.0),)),
    Param('interface', 'string', 'native: joint_states with the model\'s joints stamped from '
          't = 0, labelled torques on joint_torques; ros2_control: a stand-in for a ros2_control '
          'robot with joint_state_broadcaster and an effort JointGroupEffortController (the '
          'ros2_control.* parameters)', default='native',
          validators=(one_of(*INTERFACES, what='interface'),)),
    Param('ros2_control.joint_order', 'string', 'ros2_control: order of the JointState names: '
          'model = the model\'s joints then ros2_control.extra_joints (as '
          'joint_state_broadcaster appends its extra_joints); reversed = that list reversed',
          default='reversed', validators=(one_of(*JOINT_ORDERS),)),
    Param('ros2_control.extra_joints', 'string_array', 'ros2_control: unactuated joints in the '
          'JointState besides the model\'s (position, velocity, effort 0); '
          f'`{ROBOT_PLACEHOLDER}` stands for the robot\'s name (the URDF\'s robot name)',
          # a constant; Derived for its text in the docs (markdown would drop a bare <robot>)
          default=Derived(lambda d: [f'{ROBOT_PLACEHOLDER}_finger_joint'],
                          f'[`{ROBOT_PLACEHOLDER}_finger_joint`]'),
          validators=(unique(),)),
    Param('ros2_control.epoch', 'double', 'ros2_control: stamp (and /clock) of sample 0, '
          'sample k has epoch + k * period (to the nanosecond)', 's', default=1.7e9,
          range=(0.0, 4.0e9)),
    Param('ros2_control.publish_effort', 'bool', 'ros2_control: fill the JointState effort '
          'field (the applied torque); false = leave it empty', default=True),
    Param('ros2_control.command_topic', 'string', 'ros2_control: the topic of the effort '
          'commands (std_msgs/Float64MultiArray, unlabelled, one value per '
          'ros2_control.command_joints entry): the forward command controller\'s ~/commands',
          default='/effort_controller/commands'),
    Param('ros2_control.command_joints', 'string_array', 'ros2_control: the joints of the '
          'commands, in their order (the effort controller\'s joints parameter); a model '
          'joint not listed gets zero torque',
          default=Derived(lambda d: list(d['joints']), 'joints'),
          validators=(unique(),)),
]).read_only()


def epoch_ns(epoch: float) -> int:
    """Return ``epoch`` seconds in integer nanoseconds (the whole seconds exactly)."""
    sec = math.floor(epoch)
    return int(sec) * NS_PER_S + int(round((epoch - sec) * NS_PER_S))


def plant_defaults(values: dict | None = None) -> dict:
    """Return every parameter of the node with its default, for the robot ``values`` name.

    The schema's defaults; deployment data from the shipped params file for that robot
    (:func:`adaptive_control.config.robot.complete_params`: ``config/paper.yaml`` for the paper's
    arm).
    """
    return schema_defaults(SCHEMA, values or {})


class PlantConfig:
    """Validated configuration of the node (ROS-free; ``ValueError`` names the parameter)."""

    def __init__(self, p: dict):
        SCHEMA.check(p)
        self.model = load_model(p)
        check_model_params(p, self.model)
        self.joint_names = list(self.model.joint_names)
        self.n_joints = len(self.joint_names)
        self.engine = p['engine']
        self.tau_max = [float(v) for v in p['tau_max']]
        self.rate = float(p['rate'])
        self.period_ns = period_ns(self.rate)
        self.q0 = [float(v) for v in p['q0']]
        self.q_dot0 = [float(v) for v in p['q_dot0']]
        self.saturate = p['saturate']
        # the plant parameter is the count at 1 kHz: the integration step is fixed in seconds
        self.substeps = plant_substeps(self.rate, p)
        self.mode = p['mode']
        self.duration = float(p['duration'])
        self.n_last = int(round(self.duration * self.rate)) if self.duration > 0 else None
        self.noise_seed = p['noise.seed']
        self.position_std = float(p['noise.position_std'])
        self.velocity_std = float(p['noise.velocity_std'])
        self.payload_time = float(p['payload.time'])
        self.payload_theta = [float(v) for v in p['payload.theta']]
        self.payload_mass = float(p['payload.mass'])
        self.payload_link = p['payload.link'] or None
        self.payload_offset = [float(v) for v in p['payload.offset']]
        theta_changed = self.payload_theta != [float(v) for v in self.model.theta]
        if theta_changed and self.payload_mass > 0.0:
            raise ValueError("parameters 'payload.theta' and 'payload.mass': give the payload "
                             'one way')
        # only the closed form's plant takes a theta (Plant.set_theta)
        if theta_changed and not (self.engine == 'builtin' and isinstance(self.model, ReyesKelly)):
            raise ValueError("parameter 'payload.theta': only for the paper's arm on the builtin "
                             'engine (its closed form takes theta); use payload.mass')
        self.torque_timeout = float(p['torque_timeout'])
        self.wait_for_controller = float(p['wait_for_controller'])
        self.min_subscribers = p['min_subscribers']
        self.lockstep_retry = float(p['lockstep_retry'])
        self.interface = p['interface']
        self.joint_order = p['ros2_control.joint_order']
        self.extra_joints = [j.replace(ROBOT_PLACEHOLDER, self.model.name)
                             for j in p['ros2_control.extra_joints']]
        clash = [j for j in self.extra_joints if j in self.joint_names]
        if clash:
            raise ValueError(f"parameter 'ros2_control.extra_joints': {clash} are joints of "
                             f'the model {self.joint_names}; extra joints are the others')
        self.epoch_ns = epoch_ns(float(p['ros2_control.epoch']))
        self.publish_effort = p['ros2_control.publish_effort']
        self.command_topic = p['ros2_control.command_topic']
        if not self.command_topic:
            raise ValueError("parameter 'ros2_control.command_topic': empty")
        self.command_joints = list(p['ros2_control.command_joints'])
        unknown = [j for j in self.command_joints if j not in self.joint_names]
        if unknown:
            extra = [j for j in unknown if j in self.extra_joints]
            raise ValueError(
                f"parameter 'ros2_control.command_joints': {unknown} are not joints of the "
                f'model {self.joint_names}'
                + (f' ({extra} are unactuated extra joints: no effort command interface)'
                   if extra else ''))

    @property
    def state_joint_names(self) -> list[str]:
        """The names of the published JointState, in order."""
        if self.interface == 'native':
            return list(self.joint_names)
        names = self.joint_names + self.extra_joints
        return names[::-1] if self.joint_order == 'reversed' else names

    @property
    def state_order(self) -> list[int] | None:
        """ros2_control: index of each JointState entry in ``[model joints, extra joints]``.

        None for the native interface (the model's joints, in order).
        """
        if self.interface == 'native':
            return None
        names = self.joint_names + self.extra_joints
        return [names.index(j) for j in self.state_joint_names]

    @property
    def command_index(self) -> list[int]:
        """ros2_control: the model index of each command entry."""
        return [self.joint_names.index(j) for j in self.command_joints]

    def make_plant(self):
        """Return the plant (:func:`adaptive_control.plants.make_plant`) at ``q0, q_dot0``."""
        plant = make_plant(self.engine, self.model, self.q0, self.q_dot0,
                           substeps=self.substeps, saturate=self.saturate)
        plant.set_effort_limits(self.tau_max)
        return plant

    def make_payload_change(self):
        """Return ``change(plant) -> plant`` applying the payload, or None without one."""
        if self.payload_time < 0.0:
            return None
        if self.payload_mass > 0.0:
            return payload_change(self.engine, self.model, self.payload_mass, self.payload_link,
                                  self.payload_offset, substeps=self.substeps,
                                  saturate=self.saturate)
        theta = list(self.payload_theta)

        def change(plant):
            plant.set_theta(theta)
            return plant
        return change
