"""The control loop across hosts: network namespaces joined by a switch.

Each "host" is a network namespace with its own interface on a bridge (``netns_support``):
``sim_plant``, ``controller`` and ``recorder`` run as real processes on different hosts and
talk over UDP through the veth links only (shared memory is off: real hosts have none). The
tests skip, naming the reason, where namespaces cannot be made (not root, no iproute2).
Select them with ``-m multihost``.

What must happen:

- lock-step on 2 and 3 hosts: the bag equals the offline simulator (every sample);
- discovery: ``subnet`` and a discovery server connect the hosts, from what the launch file
  and ``bringup`` pass; ``localhost`` connects only processes of one host; a client whose
  server is not there finds nobody;
- random loss of 1 % / 10 % of the UDP packets on the plant's link: lock-step stays exact
  (reliable QoS repairs); in real time every torque the controller answered reaches the plant
  and the bag's stamp-gap count is exactly what the bag lacks;
- a 0.5 s outage of the controller's link (real time): the controller's watchdog publishes
  the safe torque within its timeout (plus scheduling slack), the plant applies zero torque
  after ``torque_timeout``; after the link returns both resume and the arm tracks again
  (resume time measured); no process dies, no non-finite value in any stream;
- the controller's host gone for good: the plant applies zero torque; a controller started on
  another host takes over and the arm tracks again.

Numbers (times to safe torque and to resume, losses) are printed (``-s``), not asserted
tightly: the machine is shared.
"""
from __future__ import annotations

import dataclasses
import math
import time

import numpy as np
import pytest

from adaptive_control.bag.reader import BagReader
from adaptive_control.bringup import RECORDED_BEFORE_START
from adaptive_control.testing import harness
from netns_support import *  # noqa: F401,F403 (the fixtures)

pytestmark = [pytest.mark.ros, pytest.mark.multihost]

MS = 1_000_000
STATE_TOPICS = ('/joint_states', '/joint_torques', '/adaptive_controller/theta_hat',
                '/adaptive_controller/reference', '/diagnostics')


# --- helpers ------------------------------------------------------------------------------

def _start_recorder(cluster, host, bag, *extra, **kw):
    return cluster.start(host, 'recorder', '--ros-args', '-p', f'output:={bag}', *extra,
                         name='recorder', **kw)


def _wait_recorder_ready(recorder, timeout=60.0):
    """Wait until the recorder subscribed the controller's outputs (as bringup does).

    It logs ``subscribed to <topic>`` when it creates the subscription; the match with a
    writer on another host follows within a few announcement periods, hence the extra 0.5 s.
    """
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        out = recorder.output()
        if all(f'subscribed to {t} ' in out for t in RECORDED_BEFORE_START):
            time.sleep(0.5)
            return
        assert recorder.running(), out
        time.sleep(0.05)
    raise AssertionError('recorder did not subscribe the controller topics:\n'
                         + recorder.output())


def _plant_args(mode, duration, *extra):
    return ['--ros-args', '-p', f'mode:={mode}', '-p', f'duration:={duration}', '-p',
            'min_subscribers:=2', *extra]


def _ctrl_args(mode, *extra):
    return ['--ros-args', '-p', f'watchdog.mode:={mode}', *extra]


def _finish(proc, timeout):
    code = proc.wait(timeout)
    assert code is not None, f'{proc.name} still running after {timeout} s\n' + \
        proc.output()[-3000:]
    return code


def _run_summary(proc, node):
    """Return the run summary ``node`` of the process ``proc`` wrote in its ROS_LOG_DIR."""
    return harness.summary(proc.ros_log_dir, node)


def _summary(plant):
    s = _run_summary(plant, 'sim_plant')
    assert s['end'] == 'duration', (s, plant.output()[-2000:])
    return s['states_published'], s['torques_received'], s['torques_rejected']


def _answered(ctrl):
    return _run_summary(ctrl, 'adaptive_controller')['samples_published']


def _lockstep_bag_equals_simulator(bag, duration, retries):
    """Assert the lock-step bag holds the simulator's run exactly (as on one host).

    ``retries``: the states the plant re-published (a torque later than ``lockstep_retry``,
    e.g. a repair on a lossy link); the bag holds those twice, and the reader drops them.
    """
    from adaptive_control.compare.from_bag import run_from_bag
    from adaptive_control.simulate import load_setup, simulate

    run = run_from_bag(bag)
    p_ctrl, p_plant = load_setup()
    sim = simulate('arteaga_tang', p_ctrl, duration, saturate=bool(p_plant['saturate']),
                   plant_params=p_plant)
    assert run.meta['dropped_samples'] == 0, run.meta
    assert run.meta['repeated_states'] <= retries, (run.meta, retries)
    n = run.t.size
    # the recorder is stopped right after the plant's last state; it may miss the tail
    assert n > sim.t.size // 2, (n, sim.t.size, run.meta.get('counts'))
    sim = dataclasses.replace(sim, **{k: getattr(sim, k)[:n] for k in (
        't', 'q', 'q_dot', 'q_d', 'q_d_dot', 'tau', 'tau_applied', 'theta_hat')})
    for name in ('t', 'q', 'q_dot', 'q_d', 'q_d_dot', 'tau', 'theta_hat'):
        np.testing.assert_allclose(getattr(run, name), getattr(sim, name), rtol=0, atol=1e-9,
                                   err_msg=name)
    np.testing.assert_allclose(run.tau_applied[:-1], sim.tau_applied[:-1], rtol=0, atol=1e-9)
    return n


def _lockstep_run(cluster, where, duration, drop=None):
    """Plant, controller, recorder on the hosts ``where`` names; return the bag's sample count.

    ``drop``: ``(host, percent)`` of UDP packets lost at random on that host's link.
    """
    bag = cluster.tmp_path / 'bag'
    rec = _start_recorder(cluster, where['recorder'], bag)
    ctrl = cluster.start(where['controller'], 'controller', *_ctrl_args('lockstep'),
                         name='controller')
    _wait_recorder_ready(rec)
    if drop:
        cluster.lan.drop(*drop)
    plant = cluster.start(where['plant'], 'sim_plant', *_plant_args('lockstep', duration),
                          name='sim_plant')
    assert _finish(plant, 120) == 0, plant.output()[-3000:]
    dropped = cluster.lan.dropped(drop[0]) if drop else 0
    if drop:
        cluster.lan.drop(drop[0], 0)
    assert ctrl.stop() == 0, ctrl.output()[-3000:]
    assert rec.stop() == 0, rec.output()[-3000:]
    states, received, rejected = _summary(plant)
    assert states == int(round(duration * 1000)) + 1 and rejected == 0
    assert received >= states   # one torque per state (a re-published state: answered again)
    out = _run_summary(plant, 'sim_plant')
    n = _lockstep_bag_equals_simulator(bag, duration, out['lockstep_retries'])
    return n, dropped, out


def _bag(bag):
    """Return the streams of a bag: states, torques, diagnostics, ... (log time in ns)."""
    out = {t: [] for t in STATE_TOPICS}
    for m, msg in BagReader(bag).decoded_messages(STATE_TOPICS):
        out[m.topic].append((m.log_time, msg))
    return out


def _stamp(msg):
    return msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec


def _statuses(diags, name):
    """``(log time, level, message, values)`` of every status called ``name``."""
    return [(t, st.level, st.message, {kv.key: kv.value for kv in st.values})
            for t, arr in diags for st in arr.status if st.name == name]


def _all_finite(streams):
    for topic in ('/joint_states', '/adaptive_controller/reference'):
        for _, m in streams[topic]:
            assert all(math.isfinite(v) for v in (*m.position, *m.velocity, *m.effort)), topic
    for topic in ('/joint_torques', '/adaptive_controller/theta_hat'):
        for _, m in streams[topic]:
            assert all(math.isfinite(v) for v in m.data), topic


def _tracking_error_deg(states, refs=None):
    """``(log ns, stamp ns, max_i |q_i - q_d,i| in deg, effort)`` per state.

    ``q_d`` is the controller's own reference of that stamp where ``refs`` (the recorded
    ``~/reference``) has one: a controller that takes over counts its time from its own first
    state, so its reference starts at ``q_d(0)`` again. Otherwise the offline ``q_d`` at the
    stamp (a controller started with the plant).
    """
    from adaptive_control.config.files import merged_params
    from adaptive_control.trajectory import Trajectory
    traj = Trajectory.from_params(merged_params(None, 'adaptive_controller'))
    q_ref = {_stamp(m): np.array(m.position) for _, m in (refs or [])}
    out = []
    for t, m in sorted(states, key=lambda x: _stamp(x[1])):
        k = _stamp(m)
        q_d = q_ref[k] if k in q_ref else traj.evaluate(k * 1e-9).q_d
        out.append((t, k, float(np.degrees(np.abs(np.array(m.position) - q_d)).max()),
                    list(m.effort)))
    return out


# --- lock-step exactness ------------------------------------------------------------------

@pytest.mark.parametrize('layout', ['2 hosts', '3 hosts'])
def test_lockstep_across_hosts_equals_the_simulator(hosts, layout):
    """Plant, controller, recorder on 2 or 3 hosts: the bag is the offline simulator's run."""
    if layout == '2 hosts':
        cluster = hosts('plant', 'controller')
        where = {'plant': 'plant', 'controller': 'controller', 'recorder': 'plant'}
    else:
        cluster = hosts('plant', 'controller', 'recorder')
        where = {h: h for h in ('plant', 'controller', 'recorder')}
    n, _, out = _lockstep_run(cluster, where, 1.0)
    speed = f"{out['steps_per_s']:.0f}"
    print(f'\nlock-step across {layout}: {n} samples equal the simulator; {speed} steps/s')


# --- discovery ----------------------------------------------------------------------------

def _server(cluster, host, port=11811):
    addr = cluster[host].address
    srv = cluster.start(host, 'fast-discovery-server', '-i', '0', '-l', addr, '-p', str(port),
                        name='discovery_server', discovery=None)
    assert srv.wait_for_output('Server is running', 20), srv.output()
    return f'server:{addr}:{port}'


@pytest.mark.parametrize('discovery', ['subnet', 'server', 'localhost'])
def test_launch_discovery_across_hosts(hosts, discovery):
    """The launch file's processes, one per host, with the environment ``discovery:=`` gives.

    subnet / server: the plant runs its 0.5 s and the recorder on the third host records
    every state; localhost: the plant finds no controller on its own host and gives up.
    """
    from adaptive_control import launch_config as lc

    cluster = hosts('plant', 'controller', 'recorder')
    if discovery == 'server':
        discovery = _server(cluster, 'recorder')
    bag = cluster.tmp_path / 'bag'
    procs = {p.executable: p for p in lc.bringup_processes(
        duration='0.5', record=str(bag), discovery=discovery)}
    assert set(procs) == {'recorder', 'controller', 'sim_plant'}
    started = {}
    for exe, host in (('recorder', 'recorder'), ('controller', 'controller'),
                      ('sim_plant', 'plant')):
        p = procs[exe]
        extra = ['-p', 'sim_plant:wait_for_controller:=4.0'] if exe == 'sim_plant' else []
        started[exe] = cluster.start(host, exe, '--ros-args', *p.ros_arguments, *extra,
                                     '--ros-args', *(['-r', f'__node:={p.name}'] if p.name
                                                     else []),
                                     discovery=None, env=dict(p.env), name=exe)
        if exe == 'controller' and discovery != 'localhost':
            _wait_recorder_ready(started['recorder'])
    plant = started['sim_plant']
    code = _finish(plant, 90)
    for exe in ('controller', 'recorder'):
        assert started[exe].stop() == 0, started[exe].output()[-2000:]
    if discovery == 'localhost':
        assert code == 1 and 'no controller' in plant.output(), plant.output()[-2000:]
        return
    assert code == 0, plant.output()[-3000:]
    assert _summary(plant)[:2] == (501, 501)
    streams = _bag(bag)
    stamps = [_stamp(m) for _, m in streams['/joint_states']]
    assert stamps[-5:] == [k * MS for k in range(496, 501)]
    assert len(streams['/joint_torques']) >= 400


def test_discovery_server_absent_finds_nobody(hosts):
    """Clients of a server that is not running do not find each other (no multicast)."""
    cluster = hosts('plant', 'controller')
    discovery = f'server:{cluster["controller"].address}:11811'
    ctrl = cluster.start('controller', 'controller', *_ctrl_args('lockstep'),
                         discovery=discovery, name='controller')
    plant = cluster.start('plant', 'sim_plant', *_plant_args('lockstep', 0.5, '-p',
                                                             'min_subscribers:=1', '-p',
                                                             'wait_for_controller:=4.0'),
                          discovery=discovery, name='sim_plant')
    assert _finish(plant, 60) == 1 and 'no controller' in plant.output(), plant.output()
    assert ctrl.stop() == 0
    # the same two hosts with the server started: connected
    _server(cluster, 'controller')
    plant = cluster.start('plant', 'sim_plant', *_plant_args('lockstep', 0.5, '-p',
                                                             'min_subscribers:=1'),
                          discovery=discovery, name='sim_plant')
    ctrl = cluster.start('controller', 'controller', *_ctrl_args('lockstep'),
                         discovery=discovery, name='controller')
    assert _finish(plant, 60) == 0, plant.output()[-3000:]
    assert _summary(plant)[0] == 501


@pytest.mark.parametrize('discovery', ['subnet', 'localhost'])
def test_bringup_discovery_reaches_another_host(hosts, discovery):
    """``bringup --discovery``: its nodes are seen from another host unless ``localhost``.

    (``server`` gives the environment of the launch processes: tested above.)

    bringup runs plant and controller on host ``a`` (1 s lock-step, exit 0 in every mode);
    a recorder on host ``b`` with the same discovery records its states, or none (localhost).
    """
    cluster = hosts('a', 'b')
    bag = cluster.tmp_path / 'bag'
    rec = _start_recorder(cluster, 'b', bag, '-p', 'topics:=["/joint_states"]',
                          discovery=discovery if discovery != 'localhost' else 'subnet')
    time.sleep(1.0)
    bringup = cluster.start('a', 'adaptive-control', 'bringup', '--duration', '1.0',
                            '--discovery', discovery, '--domain-id', str(cluster.domain_id),
                            '--log-dir', str(cluster.tmp_path / 'bringup'), '--quiet',
                            discovery=None, name='bringup')
    assert _finish(bringup, 120) == 0, bringup.output()[-3000:]
    out = bringup.output()
    assert f'discovery {"LOCALHOST" if discovery == "localhost" else "SUBNET"}' in out, out
    assert rec.stop() == 0, rec.output()[-2000:]
    states = _bag(bag)['/joint_states']
    if discovery == 'localhost':
        assert states == [], 'a localhost graph was seen from another host'
    else:
        assert len(states) > 100 and _stamp(states[-1][1]) == 1000 * MS, len(states)


# --- faults on the link -------------------------------------------------------------------

@pytest.mark.parametrize('percent', [1, 10])
def test_random_loss_lockstep_stays_exact(hosts, nft_ok, percent):
    """Loss on the plant's link: reliable QoS repairs every sample; the run stays exact."""
    cluster = hosts('plant', 'controller', 'recorder')
    duration = 0.5 if percent == 1 else 0.3
    t0 = time.monotonic()
    n, dropped, out = _lockstep_run(cluster, {h: h for h in ('plant', 'controller',
                                                             'recorder')},
                                    duration, drop=('plant', percent))
    assert dropped > 0, 'the drop rule dropped nothing'
    speed, retries = f"{out['steps_per_s']:.0f}", out['lockstep_retries']
    print(f'\nlock-step, {percent} % UDP loss on the plant link: {dropped} packets dropped, '
          f'{n} samples exact, {speed} steps/s, {retries} states re-published, '
          f'{time.monotonic() - t0:.1f} s')


def _realtime_cluster(hosts, duration, ctrl_extra=(), plant_extra=(), local_bag=None):
    """Plant, controller, recorder on their hosts, real time; the plant has started.

    ``local_bag``: a second recorder on the controller's host (torques and diagnostics), which
    sees what the controller publishes while its link is down.
    """
    cluster = hosts('plant', 'controller', 'recorder')
    bag = cluster.tmp_path / 'bag'
    rec = _start_recorder(cluster, 'recorder', bag)
    if local_bag:
        _start_recorder(cluster, 'controller', cluster.tmp_path / 'bag_controller_host', '-p',
                        'topics:=["/joint_torques", "/diagnostics"]')
    ctrl = cluster.start('controller', 'controller', *_ctrl_args('realtime', *ctrl_extra),
                         name='controller')
    _wait_recorder_ready(rec)
    plant = cluster.start('plant', 'sim_plant', *_plant_args('realtime', duration,
                                                             *plant_extra), name='sim_plant')
    assert plant.wait_for_output('starting at sample 0', 60), plant.output()
    return cluster, bag, rec, ctrl, plant


@pytest.mark.parametrize('percent', [1, 10])
def test_random_loss_realtime_loses_no_answered_torque(hosts, nft_ok, percent):
    """Real time, loss on the plant's link: each torque sent reaches the plant; the bag counts.

    The bag (third host) lacks exactly the states its stamp-gap count says.
    """
    cluster, bag, rec, ctrl, plant = _realtime_cluster(hosts, 2.0)
    cluster.lan.drop('plant', percent)
    assert _finish(plant, 60) == 0, plant.output()[-3000:]
    dropped = cluster.lan.dropped('plant')
    cluster.lan.drop('plant', 0)
    time.sleep(0.3)
    assert ctrl.stop() == 0, ctrl.output()[-3000:]
    assert rec.stop() == 0, rec.output()[-3000:]
    published, received, rejected = _summary(plant)
    answered = _answered(ctrl)
    assert published == 2001 and rejected == 0 and dropped > 0
    # no answered torque lost: every one reaches the plant, but for the last answers, which a
    # lossy link may still be repairing when the plant stops at its duration (a repair waits
    # for a heartbeat and a NACK: tens of ms; 8 answers of 351 at 10 % loss on a quiet
    # machine, 51 of 407 at load 7, when the controller answers few states and late)
    assert 0 <= answered - received <= 1 + answered // 4, (received, answered)
    # (a state repaired late is answered only if it is still the newest: skip_stale)
    assert answered > 0
    streams = _bag(bag)
    states = streams['/joint_states']
    gaps = _run_summary(rec, 'recorder')['topics']['/joint_states']['stamp_gaps']
    first, missing = gaps['first_ns'], gaps['missing']
    stamps = sorted({_stamp(m) for _, m in states})
    assert first == stamps[0]
    # what the bag lacks between its first and last state is what it counted
    assert (stamps[-1] - stamps[0]) // MS + 1 - len(stamps) == missing
    _all_finite(streams)
    lost_ctrl = _run_summary(ctrl, 'adaptive_controller')['states_lost']
    print(f'\nreal time, {percent} % UDP loss on the plant link: {dropped} packets dropped; '
          f'torques answered {answered} = received {received}; states lost at the controller '
          f'{lost_ctrl}; bag: {len(stamps)} states, {missing} counted missing')


def _zero_runs(err):
    """``(first stamp, stamp after the run)`` of each run of zero applied torque (stamps ns)."""
    runs, start = [], None
    for _, k, _, eff in err[1:]:            # sample 0 carries no applied torque
        if eff == [0.0, 0.0]:
            start = k if start is None else start
        elif start is not None:
            runs.append((start, k))
            start = None
    if start is not None:
        runs.append((start, None))
    return runs


def _after_cut(err):
    """Return the zero-torque run the cut caused (the first over 100 ms) and the last torque.

    The last torque: the stamp from which the plant held the same torque until the zero
    torque (it applies the newest torque until ``torque_timeout``).
    """
    runs = _zero_runs(err)
    long_runs = [r for r in runs if (r[1] or err[-1][1]) - r[0] > 100 * MS]
    assert long_runs, f'no zero-torque run over 100 ms: {runs[:10]}'
    start, end = long_runs[0]
    before = [(k, eff) for _, k, _, eff in err if k < start]
    held = before[-1][1]
    last = before[-1][0]
    for k, eff in reversed(before):
        if eff != held:
            break
        last = k
    return start, end, last


def _tracking_again(err, after_ns, bound_deg=1.0):
    """Return the stamp from which ``|q - q_d|`` stays below ``bound_deg`` (after ``after_ns``)."""
    later = [(k, e) for _, k, e, _ in err if k > after_ns]
    bad = [k for k, e in later if e >= bound_deg]
    rest = [k for k, _ in later if not bad or k > bad[-1]]
    return rest[0] if rest else None


def _trip_during(diags, t0_ns, t1_ns):
    """Return the controller's first STALE status published (header stamp) in ``[t0, t1]``."""
    for _, arr in diags:
        t = _stamp(arr)
        for st in arr.status:
            if st.name == 'adaptive_controller: safety' and st.message.startswith('STALE') \
                    and t0_ns <= t <= t1_ns:
                return t, {kv.key: kv.value for kv in st.values}
    return None, None


def test_link_outage_safe_torque_then_resume(hosts):
    """0.5 s outage of the controller's link in real time.

    The controller's watchdog publishes the safe torque (zero) after its 5 ms timeout (bound
    500 ms: a starved process on a loaded machine), the plant applies zero torque
    ``torque_timeout`` (20 ms) after its last torque; after the link returns the plant gets
    torques again and the arm is back within 1 deg of q_d; no process dies, every value is
    finite. The plant's times are counted in its ticks (stamps: 1 ms each on a quiet machine,
    fewer ticks than ms when ticks come late), the controller's from the publish stamps of
    its diagnostics: the recorders' receive times lag behind on a loaded machine.
    """
    cluster, bag, rec, ctrl, plant = _realtime_cluster(hosts, 5.0, local_bag=True)
    local_bag = cluster.tmp_path / 'bag_controller_host'
    time.sleep(1.0)
    t_cut = time.time_ns()
    cluster.lan.cut('controller')
    time.sleep(0.5)
    t_back = time.time_ns()
    cluster.lan.restore('controller')
    assert _finish(plant, 60) == 0, plant.output()[-3000:]
    time.sleep(0.3)
    assert all(p.running() for p in cluster.procs if p is not plant), 'a process died'
    cluster.stop_all()
    assert all(p.returncode == 0 for p in cluster.procs), cluster.procs
    streams, local = _bag(bag), _bag(local_bag)
    _all_finite(streams)
    _all_finite(local)
    # the controller: a watchdog trip published during the outage, and its safe torque
    t_trip, values = _trip_during(local['/diagnostics'], t_cut, t_back)
    assert t_trip is not None, 'no watchdog trip during the outage'
    t_safe_ms = (t_trip - t_cut) * 1e-6
    reaction_ms = float(values['watchdog_reaction_last_ms'])
    assert 5.0 <= reaction_ms < 500.0 and t_safe_ms < 500.0, (reaction_ms, t_safe_ms)
    marks = [[d.label for d in m.layout.dim[1:]] for _, m in local['/joint_torques']]
    safe = [m for (_, m), mk in zip(local['/joint_torques'], marks)
            if mk == ['watchdog_safe_torque']]
    assert safe and all(list(m.data) == [0.0, 0.0] for m in safe)
    safety = _statuses(local['/diagnostics'], 'adaptive_controller: safety')
    assert any(v['state'] != 'STALE' for t, _, _, v in safety if t > t_back), 'never re-armed'
    # the plant (seen from the recorder host, which kept its link)
    err = _tracking_error_deg(streams['/joint_states'])
    start, end, last_torque = _after_cut(err)
    assert end is not None, 'the plant never got a torque again'
    fallback_ms = (start - last_torque) / MS
    # torque_timeout (20 ms of the plant's clock), counted in its ticks (late ticks on a
    # loaded machine make fewer)
    assert 5.0 <= fallback_ms <= 125.0, fallback_ms
    assert 'no torque for more than 20 ms: applying zero torque' in plant.output()
    zero_ms = (end - start) / MS                           # the outage + the way back
    torque_again_ms = (end - last_torque) / MS - 500.0     # after the link returned
    t_ok = _tracking_again(err, end)
    worst = max(e for _, k, e, _ in err if start <= k <= end + 200 * MS)
    assert t_ok is not None, f'not back within 1 deg (worst {worst:.1f} deg)'
    resume_ms = (t_ok - end) / MS
    published, received, _ = _summary(plant)
    missing = _run_summary(rec, 'recorder')['topics']['/joint_states']['stamp_gaps']['missing']
    print(f'\n0.5 s outage of the controller link: controller safe torque {t_safe_ms:.1f} ms '
          f'after the cut (its watchdog: {reaction_ms:.1f} ms after its last state); plant: '
          f'zero torque {fallback_ms:.0f} ms after its last torque, for {zero_ms:.0f} ms, i.e. '
          f'torque again ~{torque_again_ms:.0f} ms after the link returned, within 1 deg of '
          f'q_d {resume_ms:.0f} ms later (plant ticks; worst {worst:.1f} deg); plant received '
          f'{received} torques for {published} states; bag states missing {missing}')


def test_controller_host_gone_another_takes_over(hosts):
    """The controller's host is cut off for good (no goodbye); a controller on another host.

    The plant applies zero torque ``torque_timeout`` after its last torque and keeps running;
    a controller started on the recorder's host takes over: torques again, and the arm back
    within 1 deg of q_d.
    """
    cluster, bag, rec, ctrl, plant = _realtime_cluster(hosts, 12.0)
    time.sleep(1.0)
    cluster.lan.cut('controller')
    time.sleep(0.3)
    ctrl2 = cluster.start('recorder', 'controller', *_ctrl_args('realtime'), name='controller')
    assert _finish(plant, 60) == 0, plant.output()[-3000:]
    time.sleep(0.3)
    assert all(p.running() for p in cluster.procs if p is not plant), 'a process died'
    cluster.stop_all()
    assert all(p.returncode == 0 for p in cluster.procs), cluster.procs
    streams = _bag(bag)
    _all_finite(streams)
    err = _tracking_error_deg(streams['/joint_states'], streams['/adaptive_controller/reference'])
    start, end, last_torque = _after_cut(err)
    assert end is not None, 'the new controller never took over\n' + ctrl2.output()[-2000:]
    fallback_ms = (start - last_torque) / MS
    assert 5.0 <= fallback_ms <= 125.0, fallback_ms
    t_ok = _tracking_again(err, end)
    assert t_ok is not None, 'not back within 1 deg of q_d'
    print(f'\ncontroller host cut off: plant zero torque {fallback_ms:.0f} ms after its last '
          f'torque; a controller started on another host 0.3 s after the cut: torque again '
          f'{(end - start) / 1e9:.2f} s after the fallback, within 1 deg of q_d '
          f'{(t_ok - end) / 1e9:.2f} s later')


# --- the hosts themselves -------------------------------------------------------------------

def test_hosts_are_isolated_and_cleaned_up(netns_ok, tmp_path):
    """A LAN's namespaces reach each other only through the switch; close deletes them all.

    A process killed with SIGKILL leaves its namespaces; :func:`netns.sweep_stale` (run by
    the fixtures before the first LAN of a test process) deletes them.
    """
    import subprocess
    import sys

    from adaptive_control.testing import netns

    def listed():
        return subprocess.run(['ip', 'netns', 'list'], capture_output=True,
                              text=True).stdout

    probe = ('import socket, sys\n'
             's = socket.socket()\n'
             's.settimeout(1.0)\n'
             'try:\n'
             '    s.connect((sys.argv[1], 9))\n'
             'except ConnectionRefusedError:\n'
             "    print('up')\n"       # the host answered (a RST from the closed port)
             'except OSError:\n'
             "    print('down')\n")

    def reachable(lan, src, dst):
        return lan.run(src, [sys.executable, '-c', probe, lan[dst].address]).stdout.strip()

    with netns.Lan(['a', 'b']) as lan:
        assert reachable(lan, 'a', 'b') == 'up'
        lan.cut('b')
        assert reachable(lan, 'a', 'b') == 'down'
        lan.restore('b')
        assert reachable(lan, 'a', 'b') == 'up'
        # no link of the LAN in the root namespace
        root = subprocess.run(['ip', '-o', 'link'], capture_output=True, text=True).stdout
        assert lan.hosts['a'].port not in root and lan.tag not in root
        names = [h.netns for h in lan.hosts.values()] + [lan.switch]
        assert all(n in listed() for n in names)
    assert not any(n in listed() for n in names)
    # a test process killed without cleaning up: its namespaces are swept later
    code = ('import os, signal\n'
            'from adaptive_control.testing import netns\n'
            "lan = netns.Lan(['x'])\n"
            'print(lan.switch, flush=True)\n'
            'os.kill(os.getpid(), signal.SIGKILL)\n')
    res = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                         timeout=60)
    left = res.stdout.strip()
    assert left and left in listed(), res.stderr
    assert left in netns.sweep_stale() and left not in listed()


def test_hosts_unavailable_says_why():
    """Without iproute2 or without root the reason is given (the fixtures skip with it)."""
    import subprocess
    import sys

    code = 'from adaptive_control.testing import netns; print(netns.unavailable())'
    res = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                         env={'PATH': '/nonexistent'}, timeout=60)
    assert 'iproute2' in res.stdout, res.stdout + res.stderr
    import os
    if os.geteuid() == 0:     # the same as an ordinary user (uid 65534, after the import)
        drop = code.replace('; print', '; import os; os.setgid(65534); os.setuid(65534); print')
        res = subprocess.run([sys.executable, '-c', drop], capture_output=True, text=True,
                             timeout=60)
        assert 'need root' in res.stdout, res.stdout + res.stderr
