"""Demo scenario ``trajectory``: a FollowJointTrajectory goal on a ros2_control arm, per law.

``adaptive-control demo --robot panda --plant mujoco --scenario trajectory [--laws ...]
[--out DIR]``

For each law: ``sim_plant interface:=ros2_control`` (the stand-in for joint_state_broadcaster
and an effort JointGroupEffortController, lock-step) and the controller (``reference:=
trajectory``, ``joint_torques`` remapped to ``/effort_controller/commands``) as real processes
on an isolated localhost graph; this process is the action client. One multi-waypoint goal from
the posture at start; a payload (``payload.mass`` on the last link, sim_plant's ``payload.*``)
is picked up mid-way. The states, references and commands are recorded in
``DIR/trajectory/<law>.npz``; ``DIR/trajectory/report.md`` tabulates per law: the result, the
path error (max |q - q_d| during the goal), the goal error (max |q - q_goal| at the result), the
time to the goal tolerance (from the goal's start, when every |q - q_goal| < tolerance) and
the peak torque.

The gains (what the scenario changes, and why). A URDF arm's default gains come from
``config/arm.yaml``'s bandwidths (``K_p,i = 50 rad/s / (H^-1)_ii``, ``Lambda = 10 rad/s``;
:mod:`adaptive_control.laws.defaults`). On the Panda's wrist that is ``K_p`` 0.307
(joint 6) and 0.009 (joint 7): with ``Lambda`` 10, a stiffness ``K_p Lambda`` of about 3 and
0.1 N m/rad, against which the 0.3 kg payload sags joint 6 by 0.2-0.3 rad. With those gains
no law reaches the 0.01 rad goal tolerance (measured: ``arteaga_tang`` aborts on the 0.3 rad
path tolerance at joint 6, 0.3 s after the payload, ``computed_torque`` likewise at joint 7;
``pd_gravity`` ends 0.25 rad off at joint 7). The scenario runs every law with the
same stiffer gains, :func:`scenario_gains`: the bandwidths :data:`BANDWIDTH_K_P` (150 rad/s)
and :data:`BANDWIDTH_LAMBDA` (30 rad/s), three times the defaults, through the same rule and
the same sampling caps (:func:`adaptive_control.laws.defaults.derive`: the Panda's ``T
lambda_max(H^-1 K_p)`` is 0.43 there, below the cap of 0.5, so ``K_p`` is exactly three times
the default; ``T Lambda`` = 0.03); ``gamma0`` and the law's own gains are the defaults.

Measured: ``arteaga_tang`` ends PATH_TOLERANCE_VIOLATED, its wrist (joint 7) 0.30 rad off
after the payload; ``pd_gravity`` and ``computed_torque`` end GOAL_TOLERANCE_VIOLATED (joint 7
0.195 rad and 0.075 rad from the goal: the payload is not in their model). A run does not
repeat to the last digit, although the loop is lock-step: the goal starts at the sample it
arrives at, which depends on wall-clock timing. **The scenario is not robust for the adaptive
law**: the saturated 57-parameter loop grows a difference in the last bit, so the same gains
gave SUCCESSFUL (path error 0.040 rad) on a commit of an earlier session (the step's rounding
has changed since), and its path error was 0.75 rad in one run and 0.31 rad in others (two
BLAS threads; one thread, after the wait for the controller's first torque was added). With
the same feedback gains and 4x ``gamma0`` it ends
SUCCESSFUL (path error 0.14 rad); with 3x ``gamma0`` it fails again. Earlier measurements
of the neighbourhood (multiples of the default K_p, Lambda, gamma0) agree: 3x K_p alone ends
0.09 rad off at joint 7; 3x or 5x Lambda alone, 2x K_p with 3x or 4x Lambda, and 3x K_p, 3x
Lambda with 6x gamma0 break the path tolerance at joint 6 or 7; 3x, 3x with 2x gamma0
misses the goal tolerance after a command peak of 1325 N m. With these gains the law's
wrist torque chatters after the payload (joint 6: 0.19 N m rms above 50 Hz; the baselines
0.02-0.03 N m). A lighter payload with the default gains is no way out either: at 0.1 kg
``arteaga_tang`` ends 0.012 rad off at joints 3 and 6.
The paper's arm keeps its explicit gains (``config/paper.yaml``).
"""
from __future__ import annotations

import math
import signal
import sys
import time
from pathlib import Path

import numpy as np

COMMANDS = '/effort_controller/commands'
ACTION = '/adaptive_controller/follow_joint_trajectory'
#: the laws the scenario runs by default: the paper's law and two non-adaptive baselines
LAWS = ('arteaga_tang', 'pd_gravity', 'computed_torque')
#: goal waypoints: offsets from the start posture (rad, every joint the same sign pattern)
WAYPOINTS = ((0.75, 0.15), (1.5, 0.3), (2.25, 0.15), (3.0, 0.25))
PATTERN = (1.0, -1.0, 1.0, -1.0, 1.0, -1.0, 1.0)
PATH_TOL = 0.3         # rad
GOAL_TOL = 0.01        # rad
GOAL_TIME_TOL = 2.0    # s
PAYLOAD_TIME = 1.5     # s of simulated time (the goal starts within a few ms of the plant)
PAYLOAD_MASS = 0.3     # kg on the last link
#: the scenario's feedback bandwidths (rad/s): three times config/arm.yaml's (module docstring)
BANDWIDTH_K_P = 150.0
BANDWIDTH_LAMBDA = 30.0


def scenario_gains(robot: str) -> dict:
    """Return the ``K_p`` and ``Lambda`` every law runs with (module docstring).

    :func:`adaptive_control.laws.defaults.derive` of :data:`BANDWIDTH_K_P` and
    :data:`BANDWIDTH_LAMBDA` at the controller's rate, with its sampling caps; ``{}`` (the
    shipped gains) for the paper's arm.
    """
    from .config.controller import controller_defaults
    from .config.robot import is_paper_arm, load_model, robot_arguments
    from .laws.defaults import derive
    from .trajectory import Trajectory
    source = robot_arguments(robot)
    if is_paper_arm(robot):
        return {}
    p = controller_defaults(source)
    model = load_model(p)
    d = derive(model, p['rate'], bandwidth_K_p=BANDWIDTH_K_P,
               bandwidth_Lambda=BANDWIDTH_LAMBDA, gamma0=p['gamma0'],
               trajectory=Trajectory.default_for(model))
    return {'K_p': [float(v) for v in d.K_p], 'Lambda': [float(v) for v in d.Lambda]}


def _duration(t: float):
    from builtin_interfaces.msg import Duration
    sec, frac = divmod(float(t), 1.0)
    return Duration(sec=int(sec), nanosec=int(round(frac * 1e9)))


def _overrides(params: dict) -> list[str]:
    """``-p name:=value`` arguments of ``params`` (arrays as YAML lists of floats)."""
    out = []
    for name, value in params.items():
        if isinstance(value, (list, tuple, np.ndarray)):
            text = '[' + ', '.join(repr(float(v)) for v in value) + ']'
        else:
            text = repr(float(value)) if isinstance(value, float) else str(value)
        out += ['-p', f'{name}:={text}']
    return out


def _stamp(msg) -> float:
    return msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec


def run_law(law: str, out: Path, robot: str, plant: str, timeout: float = 300.0,
            gains: dict | None = None) -> dict:
    """Run the scenario for ``law``; save ``out/<law>.npz``; return its metrics.

    ``gains``: controller parameters (name -> value) given to every law (``-p``).
    """
    from rclpy.action import ActionClient
    from control_msgs.action import FollowJointTrajectory
    from control_msgs.msg import JointTolerance
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64MultiArray
    from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

    from .config.robot import load_model, robot_arguments
    from .testing import harness
    from .config.nodes import node_params
    model = load_model(node_params(robot_arguments(robot), 'sim_plant', None))
    joints = list(model.joint_names)
    lease = harness.allocate_domain()
    log_dir = out / 'logs' / law
    env = harness.ros_env(lease.domain_id, log_dir / 'ros')
    node = harness.make_test_node(f'trajectory_demo_{law}', lease.domain_id)
    procs = []
    try:
        states = harness.collect(node, JointState, '/joint_states')
        refs = harness.collect(node, JointState, '/adaptive_controller/reference')
        torques = harness.collect(node, Float64MultiArray, COMMANDS)
        ctrl = harness.RosProcess(
            ['controller', '--ros-args', '-r', f'joint_torques:={COMMANDS}', '-p',
             f'robot:={robot}', '-p', f'law:={law}', '-p', 'reference:=trajectory',
             *_overrides(gains or {})],
            env=env, log_path=log_dir / 'controller.log', name='controller')
        procs.append(ctrl)
        client = ActionClient(node, FollowJointTrajectory, ACTION)
        if not harness.spin_until(node, client.server_is_ready, 60):
            raise RuntimeError(f'{law}: no action server: {ctrl.output()[-2000:]}')
        sim = harness.RosProcess(
            ['sim_plant', '--ros-args', '-p', f'robot:={robot}', '-p', f'engine:={plant}',
             '-p', 'mode:=lockstep', '-p', 'interface:=ros2_control', '-p', 'duration:=0.0',
             '-p', f'payload.time:={PAYLOAD_TIME}', '-p', f'payload.mass:={PAYLOAD_MASS}'],
            env=env, log_path=log_dir / 'sim_plant.log', name='sim_plant')
        procs.append(sim)
        if not harness.spin_until(node, lambda: len(states) > 0, 60):
            raise RuntimeError(f'{law}: no joint state: {sim.output()[-2000:]}')
        # the controller takes goals from its first state on, which may come after ours (the
        # plant starts once one reader is matched): its first torque says it has one
        if not harness.spin_until(node, lambda: len(torques) > 0, 60):
            raise RuntimeError(f'{law}: no torque from the controller: {ctrl.output()[-2000:]}')
        pos = dict(zip(states[-1].name, states[-1].position))
        q0 = np.array([pos[j] for j in joints])
        pattern = np.resize(np.array(PATTERN), len(joints))
        goal = FollowJointTrajectory.Goal()
        goal.trajectory = JointTrajectory(joint_names=joints)   # header.stamp 0: on receipt
        for t, dq in WAYPOINTS:
            goal.trajectory.points.append(JointTrajectoryPoint(
                positions=(q0 + dq * pattern).tolist(), time_from_start=_duration(t)))
        q_goal = q0 + WAYPOINTS[-1][1] * pattern
        goal.path_tolerance = [JointTolerance(name=j, position=PATH_TOL) for j in joints]
        goal.goal_tolerance = [JointTolerance(name=j, position=GOAL_TOL, velocity=-1.0)
                               for j in joints]
        goal.goal_time_tolerance = _duration(GOAL_TIME_TOL)
        t_wall = time.monotonic()
        sent = client.send_goal_async(goal)
        harness.spin_until(node, sent.done, 30)
        handle = sent.result()
        if handle is None or not handle.accepted:
            raise RuntimeError(f'{law}: goal not accepted: {ctrl.output()[-2000:]}')
        n_start = len(states)
        res = handle.get_result_async()
        if not harness.spin_until(node, res.done, timeout):
            raise RuntimeError(f'{law}: no result after {timeout:g} s')
        result = res.result().result
        n_end = len(states)
        wall = time.monotonic() - t_wall
        harness.spin_for(node, 0.3)
        client.destroy()
    finally:
        for p in reversed(procs):
            if p.returncode is None:
                p.stop(signal.SIGINT)
        harness.destroy_test_node(node)
        lease.release()

    def table(msgs):
        return {round(_stamp(m) * 1e9): m for m in msgs}
    by_ref = table(refs)
    rows = []
    for m in states[n_start:n_end]:
        r = by_ref.get(round(_stamp(m) * 1e9))
        if r is None:
            continue
        p = dict(zip(m.name, m.position))
        rows.append((_stamp(m), [p[j] for j in joints], list(r.position)))
    t = np.array([r[0] for r in rows])
    q = np.array([r[1] for r in rows])
    q_d = np.array([r[2] for r in rows])
    tau = np.array([list(m.data) for m in torques])
    out.mkdir(parents=True, exist_ok=True)
    np.savez(out / f'{law}.npz', t=t, q=q, q_d=q_d, tau=tau, q_goal=q_goal, joints=joints)
    t0 = t[0] if len(t) else math.nan
    inside = np.abs(q - q_goal).max(axis=1) < GOAL_TOL if len(t) else np.array([], bool)
    t_tol = math.nan
    if inside.any():
        # from the last entry into the tolerance on
        k = len(inside) - int(np.argmin(inside[::-1])) if not inside.all() else 0
        if k < len(inside):
            t_tol = t[k] - t0
    return {
        'law': law, 'error_code': int(result.error_code), 'error_string': result.error_string,
        'path_error': float(np.abs(q - q_d).max()) if len(t) else math.nan,
        'goal_error': float(np.abs(q[-1] - q_goal).max()) if len(t) else math.nan,
        'time_to_tol': float(t_tol), 'peak_torque': float(np.abs(tau).max()),
        'samples': len(t), 'wall_s': wall, 'finite': bool(np.isfinite(tau).all()),
    }


def write_report(metrics: list[dict], path: Path, robot: str, plant: str,
                 gains: dict | None = None) -> None:
    """Write the markdown table of the runs (``gains``: those every law ran with)."""
    lines = [f'# Trajectory scenario: {robot} on {plant} (ros2_control stand-in, lock-step)', '',
             f'One FollowJointTrajectory goal of {len(WAYPOINTS)} waypoints over '
             f'{WAYPOINTS[-1][0]:g} s (offsets up to {max(w[1] for w in WAYPOINTS):g} rad), '
             f'path tolerance {PATH_TOL:g} rad, goal tolerance {GOAL_TOL:g} rad within '
             f'{GOAL_TIME_TOL:g} s; a payload of {PAYLOAD_MASS:g} kg on the last link at '
             f't = {PAYLOAD_TIME:g} s.', '',
             *([f'Every law with K_p = {_rounded(gains["K_p"])} and Lambda = '
                f'{_rounded(gains["Lambda"])} (bandwidths {BANDWIDTH_K_P:g} and '
                f'{BANDWIDTH_LAMBDA:g} rad/s, three times the defaults: the wrist\'s default '
                'K_p is too soft for the payload; see adaptive_control/demo_trajectory.py).',
                ''] if gains else []),
             '| law | result | path error max (rad) | goal error (rad) | '
             'time to goal tolerance (s) | peak torque (N m) | samples | wall (s) |',
             '|---|---|---|---|---|---|---|---|']
    for m in metrics:
        if 'failed' in m:
            lines.append(f"| {m['law']} | run failed: {m['failed']} | | | | | | |")
            continue
        res = 'SUCCESSFUL' if m['error_code'] == 0 else \
            f"{m['error_code']} ({m['error_string']})"
        lines.append(f"| {m['law']} | {res} | {m['path_error']:.4f} | {m['goal_error']:.4f} | "
                     f"{m['time_to_tol']:.3f} | {m['peak_torque']:.1f} | {m['samples']} | "
                     f"{m['wall_s']:.1f} |")
    path.write_text('\n'.join(lines) + '\n')


def _rounded(values) -> str:
    return '[' + ', '.join(f'{v:.3g}' for v in values) + ']'


def main(args, out: Path) -> int:
    """Run the scenario for ``args.laws`` (from :mod:`adaptive_control.demo`)."""
    robot = args.robot or 'panda'
    plant = args.plant or 'mujoco'
    laws = args.laws if args.laws_given else list(LAWS)
    dest = out / 'trajectory'
    metrics = []
    gains = scenario_gains(robot)
    for i, law in enumerate(laws, 1):
        print(f'[demo] ({i}/{len(laws)}) trajectory scenario, {law}', flush=True)
        try:
            m = run_law(law, dest, robot, plant, gains=gains)
        except Exception as exc:   # one law failing must not lose the others
            print(f'[demo] {law}: {exc}', file=sys.stderr, flush=True)
            metrics.append({'law': law, 'failed': str(exc).splitlines()[0]})
            continue
        print(f"[demo] {law}: error_code {m['error_code']}, path error {m['path_error']:.4f} "
              f"rad, goal error {m['goal_error']:.4f} rad, peak torque {m['peak_torque']:.1f}, "
              f"{m['wall_s']:.1f} s", flush=True)
        metrics.append(m)
    write_report(metrics, dest / 'report.md', robot, plant, gains)
    print(f'[demo] report {dest / "report.md"}', flush=True)
    return 1 if any('failed' in m for m in metrics) else 0
