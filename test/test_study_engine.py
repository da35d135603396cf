"""The study engine: keys, cache hits and misses, resume, and the same results on every backend."""
import json
import math

import numpy as np
import pytest

from adaptive_control.studies.cache import Cache
from adaptive_control.studies.engine import RunConfig, config_from_dict, execute
from adaptive_control.studies.execution import Incomplete, StudyError, run_configs
from adaptive_control.studies.perturb import StudyPlant, payload_theta

SHORT = dict(duration=0.3)


def _configs():
    return [RunConfig('arteaga_tang', **SHORT),
            RunConfig('tomei', sigma_q=1e-4, sigma_q_dot=0.1, seed=3, **SHORT),
            RunConfig('yao_tomizuka', saturate=False, **SHORT),        # diverges at 1 kHz
            RunConfig('arteaga_tang', delay=1, stribeck=0.05, **SHORT)]


def _comparable(results):
    return [{k: r[k] for k in ('key', 'config', 'metrics', 'series')} for r in results]


def test_key_is_the_configuration():
    """Equal configs share a key; any field, and gain order does not matter."""
    a = RunConfig('tomei', gains=(('tomei.k_s', 3.0), ('tomei.k_y', 0.1)))
    b = RunConfig('tomei', gains=(('tomei.k_y', 0.1), ('tomei.k_s', 3.0)))
    assert a.key() == b.key()
    assert RunConfig('tomei', rate=2000.0).key() != RunConfig('tomei').key()
    assert RunConfig('tomei', seed=1).key() != RunConfig('tomei').key()
    assert config_from_dict(a.as_dict()) == a
    with pytest.raises(ValueError, match='unknown law'):
        RunConfig('no_such_law')
    with pytest.raises(ValueError, match='rate'):
        RunConfig('tomei', rate=0.0)
    with pytest.raises(ValueError, match='continuous'):
        RunConfig('tomei', continuous=True, delay=1)


def test_cache_hit_miss_corrupt_and_resume(tmp_path):
    """A rerun computes nothing; a corrupt entry is recomputed; a budget stops and resumes."""
    cfgs = _configs()
    cache_dir = tmp_path / 'cache'
    stats = {}
    with pytest.raises(Incomplete) as info:
        run_configs(cfgs, cache_dir, jobs=1, budget=2, progress=False, stats=stats)
    assert (info.value.done, info.value.total) == (2, 4)
    assert stats['computed'] == 2
    stats = {}
    first = run_configs(cfgs, cache_dir, jobs=1, progress=False, stats=stats)
    assert (stats['cached'], stats['computed']) == (2, 2)
    stats = {}
    again = run_configs(cfgs, cache_dir, jobs=1, progress=False, stats=stats)
    assert (stats['cached'], stats.get('computed', 0)) == (4, 0)
    assert _comparable(again) == _comparable(first)
    # a truncated entry, and one stored under another key, are not trusted
    cache = Cache(cache_dir)
    p0 = cache.path(cfgs[0].key())
    p0.write_text(p0.read_text()[:100])
    p1 = cache.path(cfgs[1].key())
    doc = json.loads(p1.read_text())
    doc['config']['seed'] = 99
    p1.write_text(json.dumps(doc))
    stats = {}
    fixed = run_configs(cfgs, cache_dir, jobs=1, progress=False, stats=stats)
    assert (stats['cached'], stats['computed']) == (2, 2)
    assert _comparable(fixed) == _comparable(first)
    assert not list(cache_dir.rglob('*.tmp'))


def test_serial_processes_and_dask_agree(tmp_path):
    """The same results in this process, in 2 local processes and on a Dask LocalCluster."""
    distributed = pytest.importorskip('distributed')
    cfgs = _configs()
    serial = run_configs(cfgs, tmp_path / 'a', jobs=1, progress=False)
    local = run_configs(cfgs, tmp_path / 'b', jobs=2, progress=False)
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cluster:
        remote = run_configs(cfgs, tmp_path / 'c', dask=cluster.scheduler_address,
                             progress=False)
    assert _comparable(local) == _comparable(serial)
    assert _comparable(remote) == _comparable(serial)
    assert serial[2]['metrics']['diverged_at_s'] is not None      # the divergence is a result
    assert serial[0]['metrics']['diverged_at_s'] is None


def test_dead_dask_address_is_one_error_quickly(tmp_path):
    """A scheduler that does not answer: StudyError within a few seconds, nothing cached."""
    import time
    pytest.importorskip('distributed')
    t0 = time.monotonic()
    with pytest.raises(StudyError, match='does not answer'):
        run_configs(_configs()[:1], tmp_path / 'cache', dask='tcp://127.0.0.1:9',
                    progress=False)
    assert time.monotonic() - t0 < 15
    assert not list((tmp_path).rglob('*.json'))


def test_empty_sweep(tmp_path):
    """No configuration at all is an error, not an empty result."""
    with pytest.raises(StudyError, match='empty'):
        run_configs([], tmp_path, jobs=1, progress=False)


def test_runaway_stops_the_run_early():
    """A diverging law stops at its divergence, with the time recorded."""
    r = execute(RunConfig('tomei', saturate=False, duration=5.0))
    d = r['metrics']['diverged_at_s']
    assert d is not None and d < 1.0
    assert r['meta']['wall_s'] < 5.0


def test_payload_theta_and_reidentification():
    """A point mass adds m (l1^2 + r^2), m l1 r, m r^2, g m l1, g m r to t1..t5."""
    theta = np.arange(1.0, 10.0)
    new = payload_theta(theta, 2.0, 0.1)
    np.testing.assert_allclose(new - theta, [2 * (0.45 ** 2 + 0.01), 2 * 0.045, 0.02,
                                             9.81 * 0.9, 9.81 * 0.2, 0, 0, 0, 0])
    r = execute(RunConfig('arteaga_tang', duration=3.5, payload_mass=1.0, payload_time=2.5))
    m = r['metrics']
    assert m['theta_rel_before'] is not None and m['theta_rel_end'] is not None
    # the error after the change is measured against the new parameters
    t = np.array(r['series']['t'])
    rel = np.array(r['series']['theta_rel'])
    k = np.searchsorted(t, 2.5)
    assert rel[k] > 10 * rel[k - 1]
    assert m['theta_rel_end'] < rel[k]


def test_delay_and_noise_in_the_plant():
    """One sample of delay applies the previous command; noise is seeded; true states kept."""
    from adaptive_control.plants import make_plant
    from adaptive_control.robots.reyes_kelly import ReyesKelly
    from adaptive_control.simulate import load_setup
    from adaptive_control.trajectory import Trajectory

    p_ctrl, p_plant = load_setup()
    model = ReyesKelly.from_params(p_plant)
    traj = Trajectory.from_params(p_ctrl, 2)

    def plant(**kw):
        return StudyPlant(make_plant('builtin', model, saturate=True), traj, 1e-3, **kw)

    d = plant(delay=1)
    assert np.all(d.step(np.array([10.0, 1.0]), 1e-3) == 0.0)
    np.testing.assert_array_equal(d.step(np.array([500.0, -2.0]), 1e-3), [10.0, 1.0])
    np.testing.assert_array_equal(d.step(np.zeros(2), 1e-3), [150.0, -2.0])   # saturated
    a, b = plant(sigma_q=1e-3, seed=7), plant(sigma_q=1e-3, seed=7)
    a.step(np.zeros(2), 1e-3)
    b.step(np.zeros(2), 1e-3)
    np.testing.assert_array_equal(a.q, b.q)
    assert not np.array_equal(a.q, a.inner.q)
    np.testing.assert_array_equal(a.true_q[-1], a.inner.q)
    c = plant(sigma_q=1e-3, seed=8)
    c.step(np.zeros(2), 1e-3)
    assert not np.array_equal(a.q, c.q)
    spread = np.std([plant(sigma_q=1e-3, seed=s).q[0] for s in range(200)])   # q0 = 0
    assert math.isclose(float(spread), 1e-3, rel_tol=0.25)


def test_study_and_simulate_integrate_the_plant_alike():
    """One substep rule (plant step 0.1 ms): a study's run is ``simulate``'s run, at any rate."""
    from adaptive_control.compare import metrics as metrics_mod
    from adaptive_control import simulate as simulate_mod

    p_ctrl, p_plant = simulate_mod.load_setup()
    for law, rate, sat in (('arteaga_tang', 2000.0, True), ('tomei', 500.0, False)):
        study = execute(RunConfig(law, rate=rate, saturate=sat, duration=0.3))['metrics']
        run = simulate_mod.simulate(law, p_ctrl, 0.3, rate, saturate=sat, plant_params=p_plant)
        alone = metrics_mod.compute(run)
        for key in ('unstable_at_s', 'q_tilde_1_max_deg_transient', 'q_tilde_2_max_deg_transient',
                    'tau_1_peak_Nm'):
            assert study[key] == alone[key], (law, rate, key)
    plant_substeps = simulate_mod.plant_substeps
    assert run.meta['substeps'] == plant_substeps(500.0) == 20
    assert [plant_substeps(r) for r in (250.0, 1000.0, 2000.0, 3000.0, 10000.0, 20000.0)] \
        == [40, 10, 5, 4, 1, 1]
    assert plant_substeps(1000.0, p_plant) == 10            # the paper's demo: unchanged
    assert simulate_mod.simulate('pd_gravity', p_ctrl, 0.01, 1000.0,
                                 plant_params=p_plant).meta['substeps'] == 10
    with pytest.raises(ValueError, match='rate'):
        plant_substeps(0.0)


def test_a_new_metric_invalidates_the_cache(monkeypatch):
    """A metric added to compare.metrics (its notes) changes every key: no stale entry lacks it."""
    from adaptive_control.compare import metrics as metrics_mod

    before = RunConfig('tomei').key()
    monkeypatch.setitem(metrics_mod.METRIC_NOTES, 'verdict', 'diverged, chattering, ...')
    assert RunConfig('tomei').key() != before
    monkeypatch.undo()
    assert RunConfig('tomei').key() == before
