"""The parameters of the ``sim_plant`` node: its schema and validated configuration (ROS-free).

:data:`SCHEMA` declares every parameter once (see :mod:`adaptive_control.nodes.schema`);
every parameter of the plant is read-only (set at start-up). :class:`PlantConfig` checks the
flat values against the schema and builds the arm (``ArmParams.from_params``).
"""
from __future__ import annotations

from ..model import ArmParams
from ..plant import Plant, period_ns
from .schema import SHARED, Derived, Param, Schema, gt, one_of, size_of

NODE_NAME = 'sim_plant'
MODES = ('realtime', 'lockstep')

_JOINT = size_of('joint_names', 'one per joint')

SCHEMA = Schema(NODE_NAME, [
    *SHARED,
    Param('rate', 'double', 'sampling rate; sample k has the stamp k * round(1e9 / rate) ns',
          'Hz', range=(1.0, 100000.0), validators=(gt(0.0),)),
    Param('q0', 'double_array', 'initial joint positions', 'rad', validators=(_JOINT,)),
    Param('q_dot0', 'double_array', 'initial joint velocities', 'rad/s', validators=(_JOINT,)),
    Param('saturate', 'bool', 'clip the commanded torque to [-tau_max, tau_max]'),
    Param('substeps', 'int', 'RK4 sub-steps per sampling period (the smooth Coulomb term is '
          'stiff near v = 0)', range=(1, 10000)),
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
    Param('payload.time', 'double', 'simulated time of a payload change (theta := '
          'payload.theta); < 0 = none', 's', default=-1.0, range=(-1.0, 1.0e9)),
    Param('payload.theta', 'double_array', 'true arm parameters after the payload change',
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
]).read_only()


def plant_defaults() -> dict:
    """Return every parameter of the node with its default.

    The schema's defaults; deployment data from the shipped config/paper.yaml.
    """
    return SCHEMA.defaults()


class PlantConfig:
    """Validated configuration of the node (ROS-free; ``ValueError`` names the parameter)."""

    def __init__(self, p: dict):
        SCHEMA.check(p)
        self.arm = ArmParams.from_params(p)
        self.joint_names = list(self.arm.joint_names)
        self.n_joints = len(self.joint_names)
        self.rate = float(p['rate'])
        self.period_ns = period_ns(self.rate)
        self.q0 = [float(v) for v in p['q0']]
        self.q_dot0 = [float(v) for v in p['q_dot0']]
        self.saturate = p['saturate']
        self.substeps = p['substeps']
        self.mode = p['mode']
        self.duration = float(p['duration'])
        self.n_last = int(round(self.duration * self.rate)) if self.duration > 0 else None
        self.noise_seed = p['noise.seed']
        self.position_std = float(p['noise.position_std'])
        self.velocity_std = float(p['noise.velocity_std'])
        self.payload_time = float(p['payload.time'])
        self.payload_theta = [float(v) for v in p['payload.theta']]
        self.torque_timeout = float(p['torque_timeout'])
        self.wait_for_controller = float(p['wait_for_controller'])
        self.min_subscribers = p['min_subscribers']
        self.lockstep_retry = float(p['lockstep_retry'])

    def make_plant(self) -> Plant:
        return Plant(self.arm, self.q0, self.q_dot0, substeps=self.substeps,
                     saturate=self.saturate)
