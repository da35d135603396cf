"""The lowest modules import nothing above them.

``robots/`` (the arm models) and the small ROS-free helpers (``checks``, ``programs``,
``timebase``) sit at the bottom of the package: the configuration layer, the laws, the
trajectory and the nodes are built on them, never the other way round. A fresh interpreter
imports every one of them and must not have loaded any module of the upper layers (an
import of one of those, even inside a function that the import runs, brings it in).
"""
from __future__ import annotations

import json
import pkgutil
import subprocess
import sys

import adaptive_control.robots

BOTTOM = ['adaptive_control.checks', 'adaptive_control.programs', 'adaptive_control.timebase',
          'adaptive_control.discovery_server', 'adaptive_control.robots',
          *(f'adaptive_control.robots.{m.name}'
            for m in pkgutil.iter_modules(adaptive_control.robots.__path__))]
ABOVE = ('adaptive_control.config', 'adaptive_control.laws', 'adaptive_control.trajectory',
         'adaptive_control.filters', 'adaptive_control.plants', 'adaptive_control.nodes',
         'adaptive_control.testing', 'rclpy')


def _loaded_after_importing(modules, cwd) -> list[str]:
    code = ('import importlib, json, sys\n'
            f'for m in {list(modules)!r}:\n'
            '    importlib.import_module(m)\n'
            'print(json.dumps(sorted(sys.modules)))\n')
    # run elsewhere than the source tree: the installed package is imported, as here
    res = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                         timeout=120, cwd=cwd)
    assert res.returncode == 0, res.stderr
    return json.loads(res.stdout.strip().splitlines()[-1])


def test_the_bottom_modules_import_nothing_above_them(tmp_path):
    assert 'adaptive_control.robots.urdf' in BOTTOM and 'adaptive_control.robots.base' in BOTTOM
    loaded = _loaded_after_importing(BOTTOM, tmp_path)
    above = [m for m in loaded if m.split('.')[0] == 'rclpy'
             or any(m == a or m.startswith(a + '.') for a in ABOVE)]
    assert above == [], above
