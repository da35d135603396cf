"""The shipped Foxglove layout against what the apps read: keys, enum values, the user script.

No copy of the app runs here. Instead the tables below list, per panel type, the config keys
the apps' own code reads, taken from the TypeScript config types of their open-source code:

- Foxglove Studio, the last open-source history: commit
  ``a65add813d0c1271a21a023a08fd66252dc9a054`` ("Merge release/v1.86.0 into main", as kept by
  github:o16s/foxglove-opensource), ``packages/studio-base/src/...``;
- Lichtblick (the open-source fork of Foxglove Studio): github:lichtblick-suite/lichtblick
  commit ``66adecb99ca4363b1028c750919c9046609f5c85``, ``packages/suite-base/src/...``.

The files (``F:`` Foxglove's path under studio-base, ``L:`` Lichtblick's under suite-base):

- layout format: F ``context/CurrentLayoutContext/actions.ts`` (``LayoutData``),
  ``types/panels.ts`` (``UserScript``, ``PlaybackConfig``); react-mosaic's ``MosaicParent``;
- panel title: F ``util/layout.ts`` ``PANEL_TITLE_CONFIG_KEY = "foxglovePanelTitle"``,
  L ``util/layout.ts`` ``"lichtblickPanelTitle"`` (read by ``components/PanelToolbar``);
- Plot: F ``panels/Plot/config.ts``, L ``panels/Plot/utils/config.ts`` (``PlotConfig``,
  ``PlotPath``); ``util/time.ts`` (``TimestampMethod``);
- StateTransitions: ``panels/StateTransitions/types.ts`` (``StateTransitionConfig``);
- 3D: ``panels/ThreeDeeRender/IRenderer.ts`` (``RendererConfig``, ``FollowMode``),
  ``camera.ts`` (``CameraState``), ``settings.ts`` (``BaseSettings``, ``CustomLayerSettings``),
  ``renderables/Grids.ts`` (``LayerSettingsGrid``), ``renderables/Urdfs.ts``
  (``LayerSettingsCustomUrdf``), ``ModelCache.ts`` (``MeshUpAxis``),
  ``renderables/PublishClickTool.ts`` (``PublishClickType``);
- DiagnosticSummary: F ``panels/diagnostics/util.ts``, L ``panels/DiagnosticSummary/types.ts``;
  RawMessages: F ``panels/RawMessages/types.ts``, L ``panels/RawMessagesCommon/types.ts``;
  RosOut: ``panels/Log/types.ts``; CallService: ``panels/CallService/types.ts``; Parameters:
  ``panels/Parameters/index.tsx`` (no config read; its default config's ``title`` is read by
  nothing);
- user scripts: L ``players/UserScriptPlayer/transformerWorker/generateTypesLib.ts`` and
  ``typescript/userUtils/types.ts``: a time is ``{sec: number, nsec: number}``, ``Input<T>`` is
  ``{topic, receiveTime, message}``; compiled with ``strict: true``, ES2022 (``utils.ts``).

The tables hold the keys both apps read (the layout is for either); Lichtblick reads a few more
(Plot ``xAxisLabel``/``yAxisLabel``, StateTransitions ``xAxisLabel``, scene light settings),
which Foxglove ignores, so the layout does not use them.
"""
from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
from pathlib import Path

import pytest

from adaptive_control.foxglove import layout
from adaptive_control.testing import harness

ROOT = Path(__file__).resolve().parents[1]
SHIPPED = ROOT / 'config' / 'foxglove' / 'adaptive_control.json'

TITLE_KEYS = {'foxglovePanelTitle', 'lichtblickPanelTitle'}
LAYOUT_KEYS = {'configById', 'layout', 'globalVariables', 'playbackConfig', 'userNodes',
               'version'}
MOSAIC_KEYS = {'first', 'second', 'direction', 'splitPercentage'}

#: panel type -> config keys read by both apps (besides the title keys)
PANEL_KEYS = {
    'Plot': {'paths', 'minXValue', 'maxXValue', 'minYValue', 'maxYValue', 'showLegend',
             'legendDisplay', 'showPlotValuesInLegend', 'showXAxisLabels', 'showYAxisLabels',
             'isSynced', 'xAxisVal', 'xAxisPath', 'followingViewWidth', 'sidebarDimension',
             'showSidebar', 'sidebarWidth'},
    'StateTransitions': {'isSynced', 'paths', 'xAxisMaxValue', 'xAxisMinValue', 'xAxisRange',
                         'showPoints'},
    'DiagnosticSummary': {'minLevel', 'pinnedIds', 'topicToRender', 'hardwareIdFilter',
                          'sortByLevel', 'secondsUntilStale'},
    'RawMessages': {'diffEnabled', 'diffMethod', 'diffTopicPath', 'expansion',
                    'showFullMessageForDiff', 'topicPath', 'fontSize'},
    'RosOut': {'searchTerms', 'minLogLevel', 'topicToRender', 'nameFilter'},
    'Parameters': set(),
    'CallService': {'serviceName', 'requestPayload', 'layout', 'buttonText', 'buttonTooltip',
                    'buttonColor'},
    '3D': {'cameraState', 'followTf', 'followMode', 'scene', 'publish', 'transforms', 'topics',
           'layers', 'imageMode'},
}
PLOT_PATH_KEYS = {'value', 'enabled', 'color', 'label', 'timestampMethod', 'showLine',
                  'lineSize'}
STATE_PATH_KEYS = {'value', 'enabled', 'color', 'label', 'timestampMethod'}
CAMERA_KEYS = {'distance', 'perspective', 'phi', 'target', 'targetOffset', 'targetOrientation',
               'thetaOffset', 'fovy', 'near', 'far'}
SCENE_KEYS = {'enableStats', 'backgroundColor', 'labelScaleFactor', 'ignoreColladaUpAxis',
              'meshUpAxis', 'transforms', 'syncCamera', 'topicsVisible'}
SCENE_TRANSFORMS_KEYS = {'editable', 'showLabel', 'labelSize', 'axisScale', 'lineWidth',
                         'lineColor', 'enablePreloading'}
PUBLISH_KEYS = {'type', 'poseTopic', 'pointTopic', 'poseEstimateTopic',
                'poseEstimateXDeviation', 'poseEstimateYDeviation',
                'poseEstimateThetaDeviation'}
CUSTOM_LAYER_KEYS = {'visible', 'frameLocked', 'instanceId', 'layerId', 'label', 'order'}
LAYER_KEYS = {
    'foxglove.Grid': CUSTOM_LAYER_KEYS | {'frameId', 'size', 'divisions', 'lineWidth', 'color',
                                          'position', 'rotation'},
    'foxglove.Urdf': CUSTOM_LAYER_KEYS | {'sourceType', 'url', 'filePath', 'parameter', 'topic',
                                          'framePrefix', 'displayMode', 'fallbackColor'},
}
ENUMS = {
    'legendDisplay': {'floating', 'top', 'left', 'none'},
    'xAxisVal': {'timestamp', 'index', 'custom', 'currentCustom'},
    'timestampMethod': {'receiveTime', 'headerStamp'},
    'diffMethod': {'custom', 'previous message'},
    'followMode': {'follow-pose', 'follow-position', 'follow-none'},
    'meshUpAxis': {'y_up', 'z_up'},
    'publish.type': {'pose_estimate', 'pose', 'point'},
    'displayMode': {'auto', 'visual', 'collision'},
    'sourceType': {'url', 'filePath', 'param', 'topic'},
    'CallService.layout': {'vertical', 'horizontal'},
    'direction': {'row', 'column'},
}
COLOR = re.compile(r'#[0-9a-fA-F]{6}([0-9a-fA-F]{2})?$')


def _extra(what: str, got: dict, allowed: set) -> list[str]:
    return [f'{what}.{k}' for k in sorted(set(got) - allowed)]


def _bad_enum(what: str, value, name: str) -> list[str]:
    return [] if value in ENUMS[name] else [f'{what} = {value!r} (one of {sorted(ENUMS[name])})']


def layout_problems(doc: dict) -> list[str]:
    """Every key of ``doc`` that the apps do not read, and every invalid enum value."""
    bad = _extra('layout', doc, LAYOUT_KEYS)
    bad += _extra('playbackConfig', doc.get('playbackConfig', {}), {'speed'})
    for sid, script in doc.get('userNodes', {}).items():
        bad += _extra(f'userNodes.{sid}', script, {'name', 'sourceCode'})

    def tree(node, where='layout.layout'):
        if isinstance(node, str):
            return []
        out = _extra(where, node, MOSAIC_KEYS) + _bad_enum(f'{where}.direction',
                                                           node.get('direction'), 'direction')
        return out + tree(node['first'], where + '.first') + \
            tree(node['second'], where + '.second')
    bad += tree(doc['layout'])
    for pid, cfg in doc['configById'].items():
        kind = pid.split('!')[0]
        if kind not in PANEL_KEYS:
            bad.append(f'{pid}: panel type {kind!r} not in the table')
            continue
        bad += _extra(pid, cfg, PANEL_KEYS[kind] | TITLE_KEYS)
        titles = {cfg[k] for k in TITLE_KEYS if k in cfg}
        if titles and (len(titles) != 1 or not TITLE_KEYS <= set(cfg)):
            bad.append(f'{pid}: the title is not the same under {sorted(TITLE_KEYS)}')
        if kind == 'Plot':
            bad += _bad_enum(f'{pid}.legendDisplay', cfg['legendDisplay'], 'legendDisplay')
            bad += _bad_enum(f'{pid}.xAxisVal', cfg['xAxisVal'], 'xAxisVal')
        if kind in ('Plot', 'StateTransitions'):
            keys = PLOT_PATH_KEYS if kind == 'Plot' else STATE_PATH_KEYS
            for i, path in enumerate(cfg['paths']):
                bad += _extra(f'{pid}.paths[{i}]', path, keys)
                bad += _bad_enum(f'{pid}.paths[{i}].timestampMethod', path['timestampMethod'],
                                 'timestampMethod')
        if kind == 'RawMessages':
            bad += _bad_enum(f'{pid}.diffMethod', cfg['diffMethod'], 'diffMethod')
            if not (cfg.get('expansion') in ('all', 'none', None)
                    or isinstance(cfg['expansion'], dict)):
                bad.append(f'{pid}.expansion = {cfg["expansion"]!r}')
        if kind == 'CallService' and 'layout' in cfg:
            bad += _bad_enum(f'{pid}.layout', cfg['layout'], 'CallService.layout')
        if kind == '3D':
            bad += _extra(f'{pid}.cameraState', cfg['cameraState'], CAMERA_KEYS)
            bad += _bad_enum(f'{pid}.followMode', cfg['followMode'], 'followMode')
            scene = cfg.get('scene', {})
            bad += _extra(f'{pid}.scene', scene, SCENE_KEYS)
            bad += _extra(f'{pid}.scene.transforms', scene.get('transforms', {}),
                          SCENE_TRANSFORMS_KEYS)
            if 'meshUpAxis' in scene:
                bad += _bad_enum(f'{pid}.scene.meshUpAxis', scene['meshUpAxis'], 'meshUpAxis')
            bad += _extra(f'{pid}.publish', cfg['publish'], PUBLISH_KEYS)
            bad += _bad_enum(f'{pid}.publish.type', cfg['publish']['type'], 'publish.type')
            for lid, la in cfg['layers'].items():
                where = f'{pid}.layers.{lid}'
                if la.get('layerId') not in LAYER_KEYS:
                    bad.append(f'{where}.layerId = {la.get("layerId")!r}')
                    continue
                bad += _extra(where, la, LAYER_KEYS[la['layerId']])
                if la['instanceId'] != lid:
                    bad.append(f'{where}.instanceId = {la["instanceId"]!r}')
                if la['layerId'] == 'foxglove.Urdf':
                    bad += _bad_enum(f'{where}.displayMode', la['displayMode'], 'displayMode')
                    bad += _bad_enum(f'{where}.sourceType', la['sourceType'], 'sourceType')
                    if not COLOR.match(la.get('fallbackColor', '#ffffff')):
                        bad.append(f'{where}.fallbackColor = {la["fallbackColor"]!r}')
    return bad


def test_every_layout_key_is_one_the_apps_read():
    doc = json.loads(SHIPPED.read_text())
    assert layout_problems(doc) == []
    # each panel with a title in the generator has it under both apps' keys
    config = doc['configById']
    assert config['Plot!q_tilde']['foxglovePanelTitle'] == 'q_tilde = q - q_d (deg)'
    assert config['Plot!q_tilde']['lichtblickPanelTitle'] == 'q_tilde = q - q_d (deg)'
    # the desired pose stays translucent without the ignored `opacity`: an alpha < 1 in the
    # fallback colour, which colours the stick figures (visuals without a material)
    desired = config['3D!arm']['layers']['desired']
    assert int(desired['fallbackColor'][7:9], 16) < 255


def test_the_key_check_catches_what_the_apps_ignore():
    """The check itself: each kind of ignored key or invalid value is reported."""
    doc = json.loads(SHIPPED.read_text())
    cfg = doc['configById']
    cfg['Plot!rho']['title'] = 'x'
    cfg['Plot!rho']['yAxisLabel'] = 'x'
    cfg['Plot!rho']['paths'][0]['timestampMethod'] = 'logTime'
    cfg['3D!arm']['layers']['desired']['opacity'] = 0.5
    cfg['3D!arm']['layers']['desired']['displayMode'] = 'custom'
    cfg['3D!arm']['scene']['transforms']['visible'] = True
    cfg['StateTransitions!safety']['lichtblickPanelTitle'] = 'other'
    problems = layout_problems(doc)
    for needle in ('Plot!rho.title', 'Plot!rho.yAxisLabel', "timestampMethod = 'logTime'",
                   'layers.desired.opacity', "displayMode = 'custom'",
                   'scene.transforms.visible', 'StateTransitions!safety: the title'):
        assert any(needle in p for p in problems), (needle, problems)


# --- the q_tilde user script ----------------------------------------------------------------

def _strip_comments_and_strings(src: str) -> str:
    src = re.sub(r'//[^\n]*', '', src)
    return re.sub(r'"(\\.|[^"\\])*"|`(\\.|[^`\\])*`', '""', src)


def test_q_tilde_script_reads_the_apps_time_and_is_balanced():
    """Without a TypeScript compiler: the stamp is read as {sec, nsec}; brackets balance."""
    script = json.loads(SHIPPED.read_text())['userNodes']['q_tilde']['sourceCode']
    assert script == layout.Q_TILDE_SCRIPT
    code = _strip_comments_and_strings(script)
    fields = re.findall(r'\.stamp\.(\w+)', re.sub(r'//[^\n]*', '', script))
    assert fields and set(fields) == {'sec', 'nsec'}, fields
    stack = []
    for ch in code:
        if ch in '([{':
            stack.append(ch)
        elif ch in ')]}':
            assert stack and '([{'[')]}'.index(ch)] == stack.pop(), 'unbalanced'
    assert not stack
    assert re.search(r'export default function script\(', code)
    assert 'export const inputs' in code and 'export const output' in code


#: what the app's generated ``./types`` module gives the script for the two topics (a minimal
#: declaration of the shapes of Lichtblick's generateTypesLib.ts and userUtils/types.ts:
#: builtin_interfaces/Time becomes Time {sec, nsec}; float64[] becomes Float64Array)
TYPES_TS = """\
export type Time = { sec: number; nsec: number };
type JointState = {
  header: { stamp: Time; frame_id: string };
  name: string[];
  position: Float64Array;
  velocity: Float64Array;
  effort: Float64Array;
};
export type MessageTypeByTopic = {
  "/joint_states": JointState;
  "/adaptive_controller/reference": JointState;
};
export type Input<T extends keyof MessageTypeByTopic> = {
  topic: T;
  receiveTime: Time;
  message: MessageTypeByTopic[T];
};
"""

#: the script run by node on events of the app's shape: states and references, several in
#: one second and out of order, q_tilde out in degrees
RUN_JS = """\
const script = require("./q_tilde.js").default;
const js = (sec, nsec, q) => ({ header: { stamp: { sec, nsec }, frame_id: "" },
  name: ["joint1", "joint2"], position: Float64Array.from(q), velocity: new Float64Array(2),
  effort: new Float64Array(2) });
const out = [];
const feed = (topic, m) => { const r = script({ topic, receiveTime: m.header.stamp,
  message: m }); if (r !== undefined) out.push(r); };
feed("/joint_states", js(5, 1000000, [0.10, 0.20]));
feed("/joint_states", js(5, 2000000, [0.30, 0.40]));
feed("/adaptive_controller/reference", js(5, 2000000, [0.25, 0.40]));
feed("/adaptive_controller/reference", js(5, 1000000, [0.00, 0.30]));
feed("/adaptive_controller/reference", js(5, 3000000, [9.0, 9.0]));
console.log(JSON.stringify(out));
"""


def _tsc() -> list[str] | None:
    """Return a TypeScript compiler: ``tsc`` on PATH, else npm's ``typescript`` (cached)."""
    found = shutil.which('tsc')
    if found:
        return [found]
    if not (shutil.which('npm') and shutil.which('node')):
        return None
    cache = Path(os.environ.get('XDG_CACHE_HOME', Path.home() / '.cache')) / \
        'adaptive_control' / 'typescript-5.6'
    tsc = cache / 'node_modules' / 'typescript' / 'bin' / 'tsc'
    if not tsc.exists():
        cache.mkdir(parents=True, exist_ok=True)
        try:
            subprocess.run(['npm', 'install', '--prefix', str(cache), '--no-audit', '--no-fund',
                            '--silent', 'typescript@5.6'], check=True, timeout=600,
                           capture_output=True)
        except (subprocess.SubprocessError, OSError):
            return None
    return [shutil.which('node'), str(tsc)] if tsc.exists() else None


def test_q_tilde_script_compiles_and_pairs_states_by_stamp(tmp_path):
    """The script compiles (strict, ES2022, as the apps do) against the app's types and runs."""
    tsc = _tsc()
    if tsc is None:
        pytest.skip('no TypeScript compiler: tsc not on PATH and npm/node missing or the '
                    'npm registry not reachable')
    (tmp_path / 'types.ts').write_text(TYPES_TS)
    (tmp_path / 'q_tilde.ts').write_text(layout.Q_TILDE_SCRIPT)
    res = subprocess.run(tsc + ['--strict', '--target', 'ES2022', '--module', 'commonjs',
                                '--lib', 'es2022', '--outDir', str(tmp_path),
                                str(tmp_path / 'q_tilde.ts')],
                         capture_output=True, text=True, timeout=300, cwd=tmp_path)
    assert res.returncode == 0, res.stdout + res.stderr
    (tmp_path / 'run.js').write_text(RUN_JS)
    run = subprocess.run([shutil.which('node'), 'run.js'], capture_output=True, text=True,
                         timeout=60, cwd=tmp_path)
    assert run.returncode == 0, run.stderr
    out = json.loads(run.stdout)
    # each reference paired with the state of its own stamp (not another of the same second)
    assert [o['stamp_s'] for o in out] == [pytest.approx(5.002), pytest.approx(5.001)]
    assert out[0]['q_tilde'] == [pytest.approx(0.05), pytest.approx(0.0)]
    assert out[1]['q_tilde'] == [pytest.approx(0.10), pytest.approx(-0.10)]
    assert out[0]['q_tilde_deg'][0] == pytest.approx(0.05 * 180 / 3.141592653589793)
    assert out[0]['name'] == ['joint1', 'joint2']


# --- the law row ------------------------------------------------------------------------------

_TOKEN = re.compile(r'\.(\w+)|\[(:|\d+)\]|\{(\w+)=="([^"]*)"\}')


def path_values(path: str, messages: dict[str, list]) -> list:
    """Values of a message path (the subset of the apps' syntax the layout uses), per message.

    ``/topic.field[:]{field=="text"}.field[k]...`` over the messages of ``messages[topic]``:
    one list of values per message, in order (empty where the path matches nothing).
    """
    topic, rest = re.match(r'(/[A-Za-z0-9_/]+)(.*)$', path).groups()
    tokens = list(_TOKEN.finditer(rest))
    assert ''.join(t.group(0) for t in tokens) == rest, f'not understood: {path}'
    out = []
    for msg in messages.get(topic, []):
        values = [msg]
        for t in tokens:
            field, index, key, text = t.groups()
            if field is not None:
                values = [getattr(v, field) for v in values]
            elif index == ':':
                values = [x for v in values for x in v]
            elif index is not None:
                values = [v[int(index)] for v in values if int(index) < len(v)]
            else:
                values = [v for v in values if getattr(v, key) == text]
        out.append(values)
    return out


@pytest.mark.ros
@pytest.mark.slow
def test_law_row_shows_the_law_from_the_first_message_and_follows_a_swap(launch, ros_node):
    """The State Transitions "law" path, evaluated on what the real controller publishes.

    It has a value from the controller's first diagnostics on (before any swap; the
    ``/parameter_events`` of the start-up carry the law in ``new_parameters`` only, and a
    viewer that connects later never gets them), and it follows a runtime law swap.
    """
    from diagnostic_msgs.msg import DiagnosticArray
    from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue, ParameterEvent
    from rcl_interfaces.srv import SetParameters

    doc = json.loads(SHIPPED.read_text())
    (law_path,) = [p['value'] for p in doc['configById']['StateTransitions!safety']['paths']
                   if p['label'] == 'law']
    qos = 100
    msgs = {'/diagnostics': harness.collect(ros_node, DiagnosticArray, '/diagnostics', qos),
            '/parameter_events': harness.collect(ros_node, ParameterEvent,
                                                 '/parameter_events', qos)}
    ctrl = launch('controller', name='controller')

    def shown():
        return [v for vs in path_values(law_path, msgs) for v in vs]
    assert harness.spin_until(ros_node, lambda: len(msgs['/diagnostics']) >= 2, 60), \
        ctrl.output()
    assert shown()[:1] == ['arteaga_tang'], (law_path, shown())
    req = SetParameters.Request(parameters=[Parameter(name='law', value=ParameterValue(
        type=ParameterType.PARAMETER_STRING, string_value='tomei'))])
    res = harness.call_service(ros_node, SetParameters, '/adaptive_controller/set_parameters',
                               req)
    assert res.results[0].successful, res.results[0].reason
    # the swap takes effect at the next sample: the plant's states drive it
    plant = launch('sim_plant', '--ros-args', '-p', 'mode:=lockstep', name='sim_plant')
    assert harness.spin_until(ros_node, lambda: shown()[-1:] == ['tomei'], 30), \
        (shown()[-5:], plant.output()[-2000:])
    assert plant.stop() == 0, plant.output()[-2000:]
    assert ctrl.stop() == 0, ctrl.output()[-2000:]
