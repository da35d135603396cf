"""The shipped Foxglove layout, ``config/foxglove/adaptive_control.json``, and its generator.

The layout reads the project's topics by their names, so it works on the live graph (through
``foxglove_bridge``) and on the recorded bags (opened in Foxglove as MCAP files) alike:

- **Plot** ``q_tilde`` per joint (deg): a layout user script (``q_tilde``) pairs each
  ``/joint_states`` message with the ``/adaptive_controller/reference`` of the same stamp (the
  reference the controller computed for that state) and publishes ``q - q_d`` on
  ``/studio_script/q_tilde`` (by joint name);
- **Plot** ``theta_hat`` against ``theta``: ``/adaptive_controller/theta_hat.data[k]`` and, as
  constant reference lines, the true ``theta_k`` of the params file (two plots: the small and
  the large parameters);
- **Plot** commanded against applied torque per joint: ``/joint_torques.data[i]`` and
  ``/joint_states.effort[i]`` (the plant's effort is the saturated torque it applied);
- **Plot** ``rho``: the Arteaga-Tang robust gain, ``/adaptive_controller/internals.data[n]``
  (its signals are ``s_1 .. s_n, rho, ...``; other laws put other signals there);
- **State Transitions** of the controller's safety state (``/diagnostics``, status
  ``adaptive_controller: safety``, value ``state``) and of the law in force (status
  ``adaptive_controller: timing``, value ``law``: in every diagnostics message from the
  controller's start, so the row shows the law from the first message on -- live, after a
  late connect, and on a bag -- and a swap within one ``diagnostics_period``);
- **Diagnostics** (summary of ``/diagnostics``), **Raw Messages** of the internals, **Log**
  (``/rosout``), **Parameters**, **Service Call** (``/adaptive_controller/reset``);
- **3D**: the URDF with visuals from the bridge (``/foxglove/robot_description``) at the
  frames of the bridge's transforms, and
  the same URDF with frame prefix ``desired/`` for the desired pose (translucent: its
  ``fallbackColor`` has an alpha, which the app uses for visuals without a material, as the
  bridge's stick figures are).

Only keys the apps read are written (``test/test_foxglove_layout.py`` checks them against the
panel config types of Foxglove's and Lichtblick's open-source code): a panel's title is
``foxglovePanelTitle`` in Foxglove and ``lichtblickPanelTitle`` in Lichtblick, so both are set;
the units are in the titles (Foxglove's Plot has no axis label key).

The 3D panel needs the bridge (its transforms and visual URDF), so on a bag it shows the arm
when the bag is replayed through the bridge (``adaptive-control replay BAG`` + ``foxglove_bridge``).

Regenerate it with ``python -m adaptive_control.foxglove.layout [--params FILE]`` (printed
to stdout; the number of joints and ``theta`` come from the params file, default the shipped
``config/paper.yaml``).
"""
from __future__ import annotations

import argparse
import json
import math
import sys
from typing import Sequence

Q_TILDE_TOPIC = '/studio_script/q_tilde'
SAFETY_STATUS = 'adaptive_controller: safety'
#: the controller's diagnostic status whose value ``law`` is the law in force
TIMING_STATUS = 'adaptive_controller: timing'
#: the per-panel title key of each app (Foxglove, Lichtblick); each reads its own
TITLE_KEYS = ('foxglovePanelTitle', 'lichtblickPanelTitle')
#: the bridge's channel of the URDF with visuals (foxglove_bridge ``visual_description_topic``)
VISUAL_DESCRIPTION = '/foxglove/robot_description'

#: the user script computing q_tilde = q - q_d (TypeScript, Foxglove's user script API; the
#: apps give a ROS 2 time as ``{sec, nsec}``, not the message's ``{sec, nanosec}``)
Q_TILDE_SCRIPT = """\
// q_tilde = q - q_d per joint (by name): each /joint_states message is paired with the
// /adaptive_controller/reference of the same stamp (the controller stamps its reference like
// the state it answers). Works live and on recorded bags. A stamp is {sec, nsec} here (the
// app's Time), not the ROS 2 message's {sec, nanosec}.
import { Input } from "./types";

export const inputs = ["/joint_states", "/adaptive_controller/reference"];
export const output = "%(output)s";

type Output = {
  stamp_s: number;
  name: string[];
  q_tilde: number[];
  q_tilde_deg: number[];
};

const states = new Map<string, Map<string, number>>();

export default function script(
  event: Input<"/joint_states"> | Input<"/adaptive_controller/reference">,
): Output | undefined {
  const m = event.message;
  const key = `${m.header.stamp.sec}.${m.header.stamp.nsec}`;
  if (event.topic === "/joint_states") {
    const q = new Map<string, number>();
    m.name.forEach((n: string, i: number) => q.set(n, m.position[i] ?? NaN));
    states.set(key, q);
    while (states.size > 500) {
      const oldest = states.keys().next().value;
      if (oldest === undefined) break;
      states.delete(oldest);
    }
    return undefined;
  }
  const q = states.get(key);
  if (q === undefined) return undefined;
  states.delete(key);
  const e = m.name.map((n: string, i: number) => (q.get(n) ?? NaN) - (m.position[i] ?? NaN));
  return {
    stamp_s: m.header.stamp.sec + m.header.stamp.nsec * 1e-9,
    name: Array.from(m.name),
    q_tilde: e,
    q_tilde_deg: e.map((v: number) => (v * 180) / Math.PI),
  };
}
""" % {'output': Q_TILDE_TOPIC}

_COLORS = ['#4e98e2', '#f5774d', '#61cbff', '#b1dd8b', '#f7df71', '#d95bb1', '#9b7ddb',
           '#5cd6a9', '#e05f5f', '#a0a0a0']


def _path(value: str, label: str, k: int = 0, enabled: bool = True) -> dict:
    return {'value': value, 'enabled': enabled, 'timestampMethod': 'receiveTime',
            'label': label, 'color': _COLORS[k % len(_COLORS)]}


def _titled(title: str) -> dict:
    """Return the panel title under each app's key."""
    return {key: title for key in TITLE_KEYS}


def _plot(title: str, paths: list[dict]) -> dict:
    return {**_titled(title), 'paths': paths, 'showXAxisLabels': True,
            'showYAxisLabels': True, 'showLegend': True, 'legendDisplay': 'floating',
            'showPlotValuesInLegend': True, 'isSynced': True, 'xAxisVal': 'timestamp',
            'sidebarDimension': 240}


def _split(first, second, direction: str, percent: float = 50.0) -> dict:
    return {'first': first, 'second': second, 'direction': direction,
            'splitPercentage': percent}


def _urdf_layer(instance: str, label: str, prefix: str, color: str, order: int) -> dict:
    """Return a URDF layer; ``color`` (``#rrggbb[aa]``) colours visuals without a material."""
    return {'visible': True, 'frameLocked': True, 'label': label, 'instanceId': instance,
            'layerId': 'foxglove.Urdf', 'sourceType': 'topic', 'topic': VISUAL_DESCRIPTION,
            'url': '', 'filePath': '', 'parameter': '', 'framePrefix': prefix,
            'displayMode': 'auto', 'fallbackColor': color, 'order': order}


def diagnostic_value_path(status: str, key: str) -> str:
    """Message path of the value ``key`` of the diagnostic status ``status``."""
    return f'/diagnostics.status[:]{{name=="{status}"}}.values[:]{{key=="{key}"}}.value'


def build(theta: Sequence[float], n_joints: int, root_frame: str = 'base_link') -> dict:
    """Return the layout for an arm of ``n_joints`` joints and true parameters ``theta``."""
    n = int(n_joints)
    p = len(theta)
    config: dict[str, dict] = {}
    config['Plot!q_tilde'] = _plot('q_tilde = q - q_d (deg)', [
        _path(f'{Q_TILDE_TOPIC}.q_tilde_deg[{i}]', f'q_tilde_{i + 1}', i) for i in range(n)])
    for i in range(n):
        config[f'Plot!torque_{i + 1}'] = _plot(f'torque, joint {i + 1} (N m)', [
            _path(f'/joint_torques.data[{i}]', f'tau_{i + 1} commanded', 0),
            _path(f'/joint_states.effort[{i}]', f'tau_{i + 1} applied (saturated)', 1)])
    # theta_hat against theta, split by magnitude so both groups are readable
    big = [k for k in range(p) if abs(theta[k]) >= 5.0]
    small = [k for k in range(p) if k not in big]
    for name, group in (('small', small), ('large', big)):
        if not group:
            continue
        paths = []
        for j, k in enumerate(group):
            paths.append(_path(f'/adaptive_controller/theta_hat.data[{k}]',
                               f'theta_hat_{k + 1}', j))
            paths.append(_path(repr(float(theta[k])), f'theta_{k + 1} (true)', j))
        config[f'Plot!theta_{name}'] = _plot(
            'theta_hat vs theta: ' + ', '.join(f'theta_{k + 1}' for k in group), paths)
    config['Plot!rho'] = _plot('rho (Arteaga-Tang robust gain, eq. 9)', [
        _path(f'/adaptive_controller/internals.data[{n}]', 'rho', 0)])
    config['StateTransitions!safety'] = {
        **_titled('safety state, law'),
        'paths': [{'value': diagnostic_value_path(SAFETY_STATUS, 'state'),
                   'timestampMethod': 'receiveTime', 'label': 'safety state'},
                  {'value': diagnostic_value_path(TIMING_STATUS, 'law'),
                   'timestampMethod': 'receiveTime', 'label': 'law'}],
        'isSynced': True}
    config['DiagnosticSummary!diag'] = {'minLevel': 0, 'pinnedIds': [], 'hardwareIdFilter': '',
                                        'topicToRender': '/diagnostics', 'sortByLevel': True}
    config['RawMessages!internals'] = {'topicPath': '/adaptive_controller/internals',
                                       'diffEnabled': False, 'diffMethod': 'custom',
                                       'diffTopicPath': '', 'showFullMessageForDiff': False,
                                       'expansion': 'all'}
    config['RosOut!log'] = {'searchTerms': [], 'minLogLevel': 1, 'topicToRender': '/rosout'}
    config['Parameters!params'] = _titled('Parameters')
    config['CallService!reset'] = {'serviceName': '/adaptive_controller/reset',
                                   'requestPayload': '{}', 'layout': 'vertical',
                                   'buttonText': 'reset (clear a FAULT)',
                                   'buttonTooltip': 'std_srvs/Trigger ~/reset',
                                   'buttonColor': '#e05f5f'}
    config['3D!arm'] = {
        'cameraState': {'perspective': True, 'distance': 2.0, 'phi': 80.0,
                        'thetaOffset': 90.0, 'target': [0, 0, 0],
                        'targetOffset': [0, 0, -0.3], 'targetOrientation': [0, 0, 0, 1],
                        'fovy': 45, 'near': 0.01, 'far': 5000},
        'followMode': 'follow-pose', 'followTf': root_frame,
        'scene': {'transforms': {'showLabel': False, 'editable': False, 'axisScale': 0.5},
                  'meshUpAxis': 'z_up'},
        'transforms': {}, 'topics': {},
        'layers': {
            'grid': {'visible': True, 'frameLocked': True, 'label': 'Grid',
                     'instanceId': 'grid', 'layerId': 'foxglove.Grid', 'size': 2,
                     'divisions': 20, 'lineWidth': 1, 'color': '#248eff40',
                     'position': [0, 0, 0], 'rotation': [0, 0, 0], 'order': 1},
            'arm': _urdf_layer('arm', 'arm (joint states)', '', '#ffffff', 2),
            # translucent: alpha 0x59 = 0.35
            'desired': _urdf_layer('desired', 'desired pose (reference)', 'desired/',
                                   '#61cbff59', 3),
        },
        'publish': {'type': 'point', 'poseTopic': '/move_base_simple/goal',
                    'pointTopic': '/clicked_point', 'poseEstimateTopic': '/initialpose',
                    'poseEstimateXDeviation': 0.5, 'poseEstimateYDeviation': 0.5,
                    'poseEstimateThetaDeviation': 0.26179939},
        'imageMode': {}}
    torques = 'Plot!torque_1'
    for i in range(1, n):
        torques = _split(torques, f'Plot!torque_{i + 1}', 'column', 100.0 * i / (i + 1))
    thetas = [k for k in ('Plot!theta_small', 'Plot!theta_large') if k in config]
    theta_col = thetas[0] if len(thetas) == 1 else _split(thetas[0], thetas[1], 'column')
    left = _split('3D!arm', _split('StateTransitions!safety', _split(
        'DiagnosticSummary!diag', 'CallService!reset', 'row', 70), 'column', 40), 'column', 55)
    middle = _split('Plot!q_tilde', torques, 'column', 40)
    right = _split(_split(theta_col, 'Plot!rho', 'column', 70),
                   _split('Parameters!params', _split('RawMessages!internals', 'RosOut!log',
                                                      'row'), 'column', 50), 'column', 65)
    layout = _split(left, _split(middle, right, 'row', 50), 'row', 34)
    return {'configById': config, 'globalVariables': {},
            'userNodes': {'q_tilde': {'name': 'q_tilde', 'sourceCode': Q_TILDE_SCRIPT}},
            'playbackConfig': {'speed': 1}, 'layout': layout}


def panel_ids(tree) -> list[str]:
    """Every panel id in a layout tree."""
    if isinstance(tree, str):
        return [tree]
    return panel_ids(tree['first']) + panel_ids(tree['second'])


def main(argv=None) -> int:
    """Print the layout for the params file's arm (``--params``, default paper.yaml)."""
    ap = argparse.ArgumentParser(prog='python -m adaptive_control.foxglove.layout',
                                 description='Print the Foxglove layout (JSON).')
    ap.add_argument('--params', help='params file (default: the shipped config/paper.yaml)')
    args = ap.parse_args(argv)
    from ..config.files import load_params
    values = load_params(args.params, 'adaptive_controller')
    theta = [float(v) for v in values['model.theta']]
    if not all(math.isfinite(v) for v in theta):
        print('error: model.theta has a non-finite value', file=sys.stderr)
        return 2
    n = len(values['joints'])
    json.dump(build(theta, n), sys.stdout, indent=2)
    sys.stdout.write('\n')
    return 0


if __name__ == '__main__':
    sys.exit(main())
