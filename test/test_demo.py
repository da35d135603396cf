"""The main job end to end: three laws through the real ROS graph, bags, report."""
import json
import subprocess
import sys

import pytest

from adaptive_control.laws import PAPER_LAWS


@pytest.mark.ros
@pytest.mark.slow
def test_demo_leaves_a_bag_per_law_and_a_report(ros_domain, tmp_path):
    out = tmp_path / 'demo'
    proc = subprocess.run([sys.executable, '-m', 'adaptive_control.cli', 'demo', '--duration',
                           '1', '--out', str(out)], capture_output=True, text=True, timeout=240)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    for law in PAPER_LAWS:
        bag = out / 'bags' / law
        assert (bag / 'metadata.yaml').is_file()
        assert len(list(bag.glob('*.mcap'))) == 1
    report = out / 'report'
    for name in ('report.md', 'metrics.csv', 'metrics.json', 'fig1.png', 'theta_hat.png'):
        assert (report / name).is_file(), name
    metrics = json.loads((report / 'metrics.json').read_text())
    assert set(metrics) == set(PAPER_LAWS)
    assert metrics['arteaga_tang']['n_samples'] == 1001
    assert 'report.md' in proc.stdout


def test_demo_rejects_bad_arguments(tmp_path):
    proc = subprocess.run([sys.executable, '-m', 'adaptive_control.cli', 'demo', '--duration',
                           '-1', '--out', str(tmp_path)], capture_output=True, text=True)
    assert proc.returncode == 2 and 'duration' in proc.stderr
