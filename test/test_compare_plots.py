"""compare.plots: the figures are written, carry every run, and stay readable when one diverges."""
from __future__ import annotations

import numpy as np
import pytest
from matplotlib.image import imread

from adaptive_control.compare import plots
from test_compare_common import synthetic_run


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
