"""The declarative parameter schemas of the nodes.

Every parameter defined once, the docs generated from them, the simple checks, and where an
override comes from.
"""
from __future__ import annotations

import math
from pathlib import Path

import pytest

from adaptive_control.config.controller import SCHEMA as CONTROLLER
from adaptive_control.config.controller import ControllerConfig
from adaptive_control.config.plant import SCHEMA as PLANT
from adaptive_control.config.plant import PlantConfig
from adaptive_control.config.nodes import all_schemas
from adaptive_control.config.schema import (FROM_FILE, SHARED, Derived, Param, Schema, gt,
                                            markdown, one_of, size_of, unique)
from adaptive_control.config.files import load_params

DOCS = Path(__file__).resolve().parent.parent / 'docs' / 'parameters.md'


@pytest.mark.parametrize('schema', [CONTROLLER, PLANT], ids=lambda s: s.node)
def test_the_shipped_file_holds_deployment_data_of_the_schema_only(schema):
    """Every value of the node's sections in config/paper.yaml is a schema default.

    Each is a parameter of the schema whose default is that value (FROM_FILE); every other
    default is in the schema.
    """
    shipped = load_params(None, schema.node)
    assert set(shipped) == set(schema.from_file())
    defaults = schema.defaults()
    assert list(defaults) == schema.names
    for p in schema:
        if p.default is FROM_FILE:
            assert defaults[p.name] == shipped[p.name]
        else:
            assert p.name not in shipped


def test_shared_parameters_are_defined_once_for_both_nodes():
    for p in SHARED:
        assert CONTROLLER[p.name].description == PLANT[p.name].description == p.description
        # the robot is fixed at start-up on both nodes; the rest can change on the controller
        assert CONTROLLER[p.name].read_only == (p.group == 'robot') and PLANT[p.name].read_only


@pytest.mark.parametrize('schema', [CONTROLLER, PLANT], ids=lambda s: s.node)
def test_every_parameter_is_documented_and_typed(schema):
    defaults = schema.defaults()
    schema.check(defaults)
    for p in schema:
        assert len(p.description) > 10, p.name
        value = defaults[p.name]
        if p.type == 'double':
            assert isinstance(value, float) and p.range is not None, p.name
        elif p.type == 'int':
            assert isinstance(value, int) and not isinstance(value, bool), p.name
        d = schema.descriptor(p.name)
        assert d.type == int(schema.ros_type(p.name).value) and d.read_only == p.read_only
        assert d.description.startswith(p.description) and d.additional_constraints == \
            p.constraints()
        if p.unit:
            assert d.description.endswith(f'[{p.unit}]')
        if p.range is not None:
            rng = d.floating_point_range or d.integer_range
            assert (rng[0].from_value, rng[0].to_value) == p.range


def test_defaults_build_the_node_configurations():
    cfg = ControllerConfig(CONTROLLER.defaults())
    assert cfg.law.name == 'arteaga_tang' and cfg.safety.safe_torque == (0.0, 0.0)
    assert cfg.limits.max_stamp_gap == CONTROLLER['input_limits.max_stamp_gap'].default
    plant = PlantConfig(PLANT.defaults())
    assert plant.payload_theta == list(PLANT.defaults()['model.theta'])
    assert plant.mode == 'realtime' and plant.n_joints == 2


def test_docs_are_generated_from_the_schemas():
    """``docs/parameters.md`` is :func:`markdown` of the schemas.

    Regenerate it with ``python -m adaptive_control.config > docs/parameters.md``.
    """
    text = markdown(all_schemas(viewer=True))
    assert DOCS.read_text() == text
    assert '| `arteaga_tang.rho1` | double | 2.5 (paper.yaml) |  | in [2, 1e+09]; > 2 |' in text
    assert '| `safe_torque` | double array | zero, one per joint | N m | one per joint |' in text


@pytest.mark.parametrize('name,value,needle', [
    ('rate', 'fast', "parameter 'rate': expected a number, got 'fast'"),
    ('rate', True, "parameter 'rate': expected a number"),
    ('rate', math.inf, "parameter 'rate': value inf is not finite"),
    ('rate', 0.5, "parameter 'rate': must be in [1, 100000], got 0.5"),
    ('K_p', [150.0], "parameter 'K_p': expected 2 values (one per joint), got 1"),
    ('K_p', [150.0, 0.0], "parameter 'K_p': must be > 0, got 0.0"),
    ('K_p', 'big', "parameter 'K_p': expected a list of numbers"),
    ('gamma0', [0.1] * 8, "parameter 'gamma0': expected 9 values (one per model parameter)"),
    ('arteaga_tang.rho1', 2.0, "parameter 'arteaga_tang.rho1': must be > 2, got 2.0"),
    ('arteaga_tang.kappa', [1.001] * 8 + [1.0], "'arteaga_tang.kappa': must be > 1, got 1.0"),
    ('law', 'pid', "parameter 'law': unknown law 'pid'; choose one of arteaga_tang"),
    ('watchdog.mode', 'maybe', "parameter 'watchdog.mode': expected one of auto, realtime, "
                               "lockstep, got 'maybe'"),
    ('skip_stale', 'yes', "parameter 'skip_stale': expected true or false, got 'yes'"),
    ('joints', ['a', 'a'], "parameter 'joints': expected distinct non-empty names"),
    ('joints', ['a', 3], "parameter 'joints': expected a string"),
    ('safe_torque', [0.0], "parameter 'safe_torque': expected 2 values (one per joint)"),
])
def test_simple_checks_name_the_parameter(name, value, needle):
    p = CONTROLLER.defaults()
    p[name] = value
    with pytest.raises(ValueError) as err:
        CONTROLLER.check(p)
    assert needle in str(err.value)
    with pytest.raises(ValueError) as err:      # the node's configuration checks it first
        ControllerConfig(p)
    assert needle in str(err.value)


def test_plant_checks():
    p = PLANT.defaults()
    for name, value, needle in [('substeps', 10.5, "'substeps': expected an integer"),
                                ('substeps', 0, "'substeps': must be in [1, 10000]"),
                                ('mode', 'turbo', "'mode': expected one of realtime, lockstep"),
                                ('q0', [0.0], "'q0': expected 2 values (one per joint)"),
                                ('payload.theta', [1.0], "'payload.theta': expected 9 values")]:
        with pytest.raises(ValueError, match=None) as err:
            PlantConfig({**p, name: value})
        assert needle in str(err.value), (name, str(err.value))


def test_sizes_follow_the_arm():
    """No fixed lengths: the per-joint vectors follow ``joint_names``."""
    schema = Schema('n', [Param('joint_names', 'string_array', 'joints', default=['a', 'b', 'c']),
                          Param('k', 'double_array', 'gains', default=[1.0, 2.0, 3.0],
                                validators=(size_of('joint_names', 'one per joint'), gt(0.0))),
                          Param('z', 'double_array', 'zeros',
                                default=Derived(lambda d: [0.0] * len(d['joint_names']), 'z'),
                                validators=(size_of('joint_names'),)),
                          Param('m', 'string', 'mode', default='x', validators=(one_of('x'),)),
                          Param('u', 'string_array', 'names', default=['p'],
                                validators=(unique(),))])
    d = schema.defaults({})
    assert d['z'] == [0.0, 0.0, 0.0]
    schema.check(d)
    with pytest.raises(ValueError, match="'k': expected 3 values"):
        schema.check({**d, 'k': [1.0, 2.0]})
    assert schema.resolve({'k': [4.0, 5.0, 6.0], 'joint_names': ['a', 'b', 'c']}, ['k']) == \
        {'k': [4.0, 5.0, 6.0]}
    with pytest.raises(ValueError, match='declared twice'):
        Schema('n', [Param('a', 'int', 'x', default=1), Param('a', 'int', 'y', default=2)])
    with pytest.raises(ValueError, match='range applies'):
        Param('a', 'string', 'x', range=(0, 1))


def test_groups_cover_what_the_controller_applies():
    groups = {p.group for p in CONTROLLER}
    assert groups == {'law', 'gains', 'initial', 'trajectory', 'input_limits', 'joints',
                      'safety', 'rate', 'diagnostics', 'skip_stale', 'robot', 'reference',
                      'applied_torque', 'lifecycle', 'publish'}
    assert CONTROLLER['theta_hat0'].group == 'initial'      # applied at a reset only
    assert CONTROLLER['tau_max'].group == 'safety'


# --- where an override comes from ---------------------------------------------------------

def _overrides(args, ros_domain):
    """Return the overrides real rclpy resolves for a node ``adaptive_controller`` from ``args``."""
    import rclpy
    from rclpy.context import Context
    from rclpy.signals import SignalHandlerOptions

    context = Context()
    rclpy.init(args=['x', '--ros-args', *args], context=context, domain_id=ros_domain,
               signal_handler_options=SignalHandlerOptions.NO)
    try:
        node = rclpy.create_node('adaptive_controller', context=context)
        try:
            return {k: v.value for k, v in node._parameter_overrides.items()}
        finally:
            node.destroy_node()
    finally:
        context.try_shutdown()


def test_param_sources_resolve_as_rclpy_does(tmp_path, ros_domain):
    """For every override, ParamSources names the entry whose value rclpy put in force.

    Checked against rclpy itself: node sections beat /** sections in the order the sections
    first appear, a later value beats an earlier one within a section.
    """
    from adaptive_control.nodes.common import ParamSources

    f = tmp_path / 'f.yaml'
    f.write_text('/**:\n  ros__parameters:\n    a: 1.0\n    b: 1.0\n'
                 'adaptive_controller:\n  ros__parameters:\n    a: 2.0\n    c: 2.0\n')
    g = tmp_path / 'g.yaml'
    g.write_text('/adaptive_controller:\n  ros__parameters:\n    c: 3.0\n    d: 3.0\n')
    cases = [
        ['--params-file', str(f), '-p', 'a:=5.0', '-p', 'b:=5.0', '-p', 'e:=5.0'],
        ['-p', 'a:=5.0', '-p', 'b:=5.0', '-p', 'c:=5.0', '--params-file', str(f)],
        ['--params-file', str(f), '-p', 'adaptive_controller:a:=7.0', '-p',
         'adaptive_controller:b:=7.0'],
        ['-p', 'adaptive_controller:a:=7.0', '--params-file', str(f)],
        ['--params-file', str(f), '--params-file', str(g), '-p', 'd:=8.0'],
        ['--params-file', str(g), '--params-file', str(f)],
    ]
    given = {f'params file: {f}, section /**': {'a': 1.0, 'b': 1.0},
             f'params file: {f}': {'a': 2.0, 'c': 2.0},
             f'params file: {g}': {'c': 3.0, 'd': 3.0}}
    for args in cases:
        for opt, arg in zip(args, args[1:]):
            if opt == '-p':
                rule, _, v = arg.partition(':=')
                given[f'command line: -p {arg}'] = {rule.rpartition(':')[2]: float(v)}
        real = _overrides(args, ros_domain)
        sources = ParamSources('adaptive_controller', ['x', '--ros-args', *args])
        assert real
        for name, value in real.items():
            winner = sources.winner(name)
            assert given[winner][name] == value, (args, name, winner, value)
    assert ParamSources('adaptive_controller', ['x']).summary() == 'defaults'


def test_startup_error_names_the_source(tmp_path):
    from adaptive_control.nodes.common import ParameterError, ParamSources, startup_error

    f = tmp_path / 'f.yaml'
    f.write_text('/**:\n  ros__parameters:\n    tau_max: [1.0, -1.0]\n'
                 'adaptive_controller:\n  ros__parameters:\n    law: pid\n')
    args = ['x', '--ros-args', '--params-file', str(f), '-p', 'output:=3']
    sources = ParamSources('adaptive_controller', args)
    text = str(startup_error(ParameterError('output', "unknown parameter 'output'"),
                             sources=sources))
    assert text == "invalid parameter (command line: -p output:=3): unknown parameter 'output'"
    text = str(startup_error(ValueError("parameter 'law': unknown law 'pid'"), sources=sources))
    assert text.startswith(f'invalid parameter (params file: {f}): ')
    text = str(startup_error(ValueError("parameter 'tau_max': must be > 0"), sources=sources))
    assert text.startswith(f'invalid parameter (params file: {f}, section /**): ')
    # a parameter that was not overridden (a cross-field check): every source is listed
    text = str(startup_error(ValueError("parameter 'arteaga_tang.L_margin': need L < l"),
                             sources=sources))
    assert text.startswith(f'invalid parameter (params file: {f}, section /**; command line: -p '
                           f'output:=3; params file: {f}): ')
    assert sources.shadowed() == []
    shadow = ParamSources('adaptive_controller', args + ['-p', 'law:=tomei'])
    assert shadow.shadowed() == [('law', 'command line: -p law:=tomei', f'params file: {f}')]
    # with the node's section first, the /** section (and a plain -p in it) wins
    f.write_text('adaptive_controller:\n  ros__parameters:\n    law: pid\n'
                 '/**:\n  ros__parameters:\n    tau_max: [1.0, -1.0]\n')
    shadow = ParamSources('adaptive_controller', args + ['-p', 'law:=tomei'])
    assert shadow.shadowed() == [] and shadow.winner('law') == 'command line: -p law:=tomei'
