"""compare.plots: the figures are written, carry every run, and stay readable when one diverges."""
from __future__ import annotations

import numpy as np
import pytest
from matplotlib.image import imread

from adaptive_control.compare import plots
from test_compare_common import synthetic_run, synthetic_run_n


def _three():
    a = synthetic_run(duration=4.0, law='arteaga_tang')
    b = synthetic_run(duration=4.0, law='yao_tomizuka', decay=0.05, a=(0.02, 0.01))
    c = synthetic_run(duration=4.0, law='tomei', decay=0.02, a=(0.005, 0.03))
    return [a, b, c]


def test_fig1_png_and_panels(tmp_path):
    runs = _three()
    path = plots.fig1(runs, tmp_path / 'sub' / 'fig1.png')
    img = imread(path)
    assert img.shape[0] > 1000 and img.shape[1] > 1000      # a real, large raster
    assert img[..., :3].std() > 0.05                        # not blank
    fig = plots.make_fig1(runs)
    axes = fig.axes
    assert len(axes) == 10
    legend = fig.legends[0]
    assert [t.get_text() for t in legend.get_texts()] == [
        'Arteaga-Tang (3)', 'Yao-Tomizuka (28)', 'Tomei (30)']
    # (a): q_tilde_1 in degrees for each run, in run order after reversing the draw order
    lines = plots._handles(axes[0], 3)
    for ln, r in zip(lines, runs):
        assert np.allclose(ln.get_ydata(), np.degrees(r.q_tilde[:, 0]))
    assert axes[4].get_yscale() == 'log'                     # ||theta_tilde||
    # torque limits drawn on the commanded and applied tau_2 panels
    for ax in (axes[7], axes[9]):
        ys = {round(float(ln.get_ydata()[0]), 9) for ln in ax.lines[3:]
              if len(set(np.asarray(ln.get_ydata(), dtype=float))) == 1}
        assert {15.0, -15.0} <= ys
    assert axes[0].get_title().startswith('(a)') and axes[9].get_title().startswith('(j)')


def test_diverged_run_does_not_crush_the_axes():
    runs = _three()
    bad = runs[2]
    k = int(np.searchsorted(bad.t, 3.0))
    bad.q[k:, 0] += np.linspace(0.0, 50.0, bad.t.size - k)   # off to 2900 deg
    bad.q[-10:] = np.nan
    fig = plots.make_fig1(runs)
    lo, hi = fig.axes[0].get_ylim()
    scale = max(np.max(np.abs(np.degrees(r.q_tilde[:, 0]))) for r in runs[:2])
    assert hi < 3 * scale and lo > -3 * scale
    labels = [t.get_text() for t in fig.legends[0].get_texts()]
    assert labels[2].startswith('Tomei (30) (unstable at 3')
    # with only stable runs the axes are left to matplotlib
    fig_ok = plots.make_fig1(_three())
    assert 'diverged run off scale' not in [t.get_text() for t in fig_ok.axes[0].texts]


def test_commanded_torque_far_above_the_limit_uses_symlog():
    runs = _three()
    runs[1].tau[:, 1] *= 100.0                              # asks 1600 N m of a 15 N m joint
    fig = plots.make_fig1(runs)
    assert fig.axes[7].get_yscale() == 'symlog'
    assert fig.axes[6].get_yscale() == 'linear'             # joint 1 stays within 3 x limit


def test_theta_hat_panels(tmp_path):
    runs = _three()
    plots.theta_hat_panels(runs, tmp_path / 'theta.png')
    assert imread(tmp_path / 'theta.png').shape[0] > 800
    fig = plots.make_theta_hat_panels(runs)
    assert len(fig.axes) == 9
    for i, ax in enumerate(fig.axes):
        est = plots._handles(ax, 3)
        assert np.allclose(est[0].get_ydata(), runs[0].theta_hat[:, i])
        truth = ax.lines[3]
        assert np.allclose(truth.get_ydata(), runs[0].theta[i])
        assert f'{runs[0].theta[i]:g}' in ax.get_title()


def test_bad_arguments():
    with pytest.raises(ValueError, match='no runs'):
        plots.make_fig1([])
    with pytest.raises(ValueError, match='labels'):
        plots.make_fig1(_three(), labels=['only one'])


# --- any number of joints and parameters ---------------------------------------------------

def _seven(p=40):
    return [synthetic_run_n(n=7, p=p, duration=4.0, law='arteaga_tang'),
            synthetic_run_n(n=7, p=p, duration=4.0, law='yao_tomizuka', decay=0.1),
            synthetic_run_n(n=7, p=p, duration=4.0, law='tomei', decay=0.03)]


def test_fig1_panels_follow_the_joint_count(tmp_path):
    runs = _seven()
    img = imread(plots.fig1(runs, tmp_path / 'fig7.png'))
    assert img.shape[0] > 1000 and img.shape[1] > 1500 and img[..., :3].std() > 0.05
    fig = plots.make_fig1(runs)
    axes = [ax for ax in fig.axes if ax.get_title()]       # (the secondary y axis has none)
    assert len(axes) == 16                                   # 7 + 1, 7 + 1: a 4 x 4 grid
    titles = [ax.get_title() for ax in axes]
    for j in range(7):
        assert titles[j].startswith(f'({"abcdefg"[j]}) tracking error')
        assert titles[j].endswith(f'J{j + 1}')
        assert titles[8 + j].startswith(f'({"ijklmno"[j]}) commanded torque')
        assert titles[8 + j].endswith(f'J{j + 1}')
        lines = plots._handles(axes[j], 3)
        for ln, r in zip(lines, runs):
            assert np.allclose(ln.get_ydata(), np.degrees(r.q_tilde[:, j]))
        est = plots._handles(axes[8 + j], 3)
        assert np.allclose(est[0].get_ydata(), runs[0].tau[:, j])
    assert 'norm' in titles[7] and axes[7].get_yscale() == 'log'
    assert 'parameter error' in titles[15] and axes[15].get_yscale() == 'log'
    # torque limits on every torque panel; ||theta_tilde|| has the S line
    for ax in axes[8:15]:
        ys = {round(float(ln.get_ydata()[0]), 9) for ln in ax.lines[3:]}
        assert {15.0, -15.0} <= ys
    assert any(np.allclose(ln.get_ydata(), 0.008) for ln in axes[15].lines[3:])
    # one grid of 4 columns: panels of the same column share their x position
    x0 = sorted({round(ax.get_position().x0, 3) for ax in axes})
    assert len(x0) == 4
    assert [t.get_text() for t in fig.legends[0].get_texts()] == [
        'Arteaga-Tang (3)', 'Yao-Tomizuka (28)', 'Tomei (30)']


@pytest.mark.parametrize('n, panels, columns', [(1, 4, 2), (3, 8, 2), (5, 12, 3), (6, 14, 4)])
def test_fig1_grid_for_other_joint_counts(n, panels, columns):
    fig = plots.make_fig1([synthetic_run_n(n=n, p=6, duration=1.0)])
    axes = [ax for ax in fig.axes if ax.get_title()]
    assert len(axes) == panels
    assert len({round(ax.get_position().x0, 3) for ax in axes}) == columns


def test_fig1_refuses_mixed_joint_counts():
    with pytest.raises(ValueError, match='different joint counts'):
        plots.make_fig1([synthetic_run(duration=1.0), synthetic_run_n(n=7, duration=1.0)])


def test_small_parameter_count_gets_one_panel_each():
    runs = _seven(p=12)
    fig = plots.make_theta_hat_panels(runs)
    assert len(fig.axes) == 12
    for i, ax in enumerate(fig.axes):
        assert np.allclose(plots._handles(ax, 3)[1].get_ydata(), runs[1].theta_hat[:, i])
        assert f'th_{i + 1};' in ax.get_title()
    assert fig.axes[8].get_xlabel() == 't (s)' and fig.axes[7].get_xlabel() == ''


def test_many_parameters_get_error_maps(tmp_path):
    runs = _seven(p=40)
    runs[2].theta_hat[2000:, 5] = np.nan
    assert imread(plots.theta_hat_panels(runs, tmp_path / 'th.png')).shape[0] > 1000
    fig = plots.make_theta_hat_panels(runs)
    maps = fig.axes[:3]
    for ax, r in zip(maps, runs):
        data = ax.images[0].get_array()
        assert data.shape == (40, 1500)                     # 4001 samples in 1500 columns
        err, s = plots.normalised_error(r)
        np.testing.assert_allclose(data[:, 0], np.clip(err[:2].mean(axis=0), -1, 1),
                                   rtol=1e-12)
        np.testing.assert_allclose(data[:, -1], np.clip(err[-3:].mean(axis=0), -1, 1),
                                   rtol=1e-12)              # the end of the run is shown
    # theta_40 = 0: measured against 1 % of the largest parameter (40)
    assert s[-1] == pytest.approx(0.4) and s[0] == pytest.approx(2.0)
    assert np.ma.getmaskarray(maps[2].images[0].get_array())[5, -1]   # NaN shows as missing
    rel = plots._handles(fig.axes[3], 3)
    assert np.allclose(rel[0].get_ydata(), runs[0].theta_tilde_norm
                       / np.linalg.norm(runs[0].theta))
    assert fig.axes[3].get_yscale() == 'log'
