"""Declarative parameter schemas of the nodes (ROS-free).

After ros2_controllers' ``generate_parameter_library``: one table per node declares every
parameter once.

A :class:`Param` holds the name, the ROS type, the default, a description with the unit, the
ROS range of a scalar, ``read_only``, the simple validators (:func:`gt`, :func:`ge`,
:func:`one_of`, :func:`size_of`, :func:`unique`) and the ``group`` of parameters a run-time
change rebuilds (the node decides what that means). From a :class:`Schema` come

- the defaults the node declares (:meth:`Schema.defaults`);
- the ``ParameterDescriptor`` of each parameter: type, description, range, additional
  constraints, read-only (:meth:`Schema.descriptor`, what ``ros2 param describe`` shows);
- the simple checks, each raising one ``ValueError`` naming the parameter
  (:meth:`Schema.check`); cross-field checks (``L_margin > l_margin``, ``|safe_torque| <=
  tau_max``, ...) stay in the code that builds the configuration;
- the parameter reference ``docs/parameters.md`` (:func:`markdown`; ``python -m
  adaptive_control.config`` prints it).

Defaults: a parameter whose value is deployment data (the arm, the gains, the trajectory:
the paper's Section IV setup) has the default :data:`FROM_FILE`: its value is the one in the
shipped ``config/paper.yaml`` (read by the offline tools too, through
:func:`adaptive_control.config.files.merged_params`); every other default is written here. A
:class:`Derived` default is computed from the other defaults (e.g. one zero per joint).

Each piece of the configuration declares its own table of parameters next to the code that
uses them (a law's gains in its module, the trajectory's in :mod:`adaptive_control.trajectory`,
the safety limits in :mod:`adaptive_control.config.safety`) and resolves its values through it
(:func:`resolve`), so each value is checked once. The node schemas compose the tables:
:mod:`adaptive_control.config.controller`, :mod:`adaptive_control.config.plant`,
:mod:`adaptive_control.config.bridge`; :data:`SHARED` is the ``/**`` section they share.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Any, Callable, Iterable, Iterator, Mapping, Sequence

from .files import load_params

#: ROS parameter types a schema may use
TYPES = ('bool', 'int', 'double', 'string', 'bool_array', 'int_array', 'double_array',
         'string_array')


class _FromFile:
    """Default of a parameter that is deployment data: the value in config/paper.yaml."""

    def __repr__(self) -> str:
        return 'FROM_FILE'


FROM_FILE = _FromFile()


@dataclass(frozen=True)
class Derived:
    """A default computed from the other defaults: ``compute(defaults) -> value``."""

    compute: Callable[[Mapping[str, Any]], Any]
    text: str


# --- validators -------------------------------------------------------------------------------

def _num(x: float) -> str:
    return str(x) if isinstance(x, int) else f'{x:g}'


@dataclass(frozen=True)
class Validator:
    """One simple check: ``check(name, value, values)`` raises ``ValueError``.

    ``text`` is its line in the docs and in the descriptor's ``additional_constraints``.
    """

    text: str
    check: Callable[[str, Any, Mapping[str, Any]], None] = field(repr=False, compare=False)
    #: :func:`size_of`: the array parameter whose length this one must have
    per: str | None = None

    def __call__(self, name: str, value, values: Mapping[str, Any]) -> None:
        self.check(name, value, values)


def _elements(value) -> list:
    return list(value) if isinstance(value, (list, tuple)) else [value]


def _bound(op: str, limit: float) -> Validator:
    ok = (lambda v: v > limit) if op == '>' else (lambda v: v >= limit)

    def check(name, value, _values):
        for v in _elements(value):
            if not ok(v):
                raise ValueError(f'parameter {name!r}: must be {op} {_num(limit)}, got {v}')
    return Validator(f'{op} {_num(limit)}', check)


def gt(limit: float) -> Validator:
    """``value > limit`` (every element of an array)."""
    return _bound('>', limit)


def ge(limit: float) -> Validator:
    """``value >= limit`` (every element of an array)."""
    return _bound('>=', limit)


def one_of(*choices: str, what: str | None = None) -> Validator:
    """Check that ``value`` is one of ``choices``.

    ``what`` names the kind in the message (``unknown law 'pid'; choose one of ...``).
    """
    listed = ', '.join(choices)

    def check(name, value, _values):
        if value not in choices:
            if what:
                raise ValueError(f'parameter {name!r}: unknown {what} {value!r}; choose one of '
                                 + listed)
            raise ValueError(f'parameter {name!r}: expected one of {listed}, got {value!r}')
    return Validator(f'one of {listed}', check)


def size_of(other: str, per: str | None = None) -> Validator:
    """As many elements as the array parameter ``other`` (e.g. one per joint)."""
    per = per or f'one per {other} entry'

    def check(name, value, values):
        n = len(values[other])
        if len(value) != n:
            raise ValueError(f'parameter {name!r}: expected {n} values ({per}), '
                             f'got {len(value)}')
    return Validator(per, check, per=other)


def length(n: int, what: str) -> Validator:
    """Exactly ``n`` elements (``what`` they are, e.g. ``x, y, z``)."""
    def check(name, value, _values):
        if len(value) != n:
            raise ValueError(f'parameter {name!r}: expected {n} values ({what}), '
                             f'got {len(value)}')
    return Validator(f'{n} values: {what}', check)


def unique() -> Validator:
    """Distinct, non-empty entries."""
    def check(name, value, _values):
        if len(set(value)) != len(value) or not all(value):
            raise ValueError(f'parameter {name!r}: expected distinct non-empty names, '
                             f'got {list(value)}')
    return Validator('distinct, non-empty', check)


# --- one parameter ----------------------------------------------------------------------------

@dataclass(frozen=True)
class Param:
    """One parameter of a node (see the module docstring).

    Parameters
    ----------
    name : str
        Dotted ROS name (``arteaga_tang.rho1``).
    type : str
        One of :data:`TYPES`.
    description : str
        What it is (the unit goes in ``unit``; the constraints come from the validators).
    unit : str
        SI unit (``''`` for none).
    default : value, FROM_FILE or Derived
        The default the node declares.
    range : (from, to), optional
        Inclusive ROS range of a scalar (in the descriptor, so rclpy enforces it too).
    validators : tuple of Validator
        Simple checks, in order.
    read_only : bool
        Set once at start-up (``ros2 param set`` refuses it).
    group : str
        What a run-time change of it rebuilds (the node's business).
    """

    name: str
    type: str
    description: str
    unit: str = ''
    default: Any = FROM_FILE
    range: tuple | None = None
    validators: tuple = ()
    read_only: bool = False
    group: str = ''

    def __post_init__(self):
        if self.type not in TYPES:
            raise ValueError(f'{self.name}: unknown type {self.type!r}')
        if self.range is not None and self.type not in ('int', 'double'):
            raise ValueError(f'{self.name}: a ROS range applies to int and double only')

    @property
    def is_array(self) -> bool:
        return self.type.endswith('_array')

    @property
    def element_type(self) -> str:
        return self.type[:-len('_array')] if self.is_array else self.type

    def coerce(self, value):
        """Return a default in the declared type (an int written for a double: a float)."""
        if self.element_type != 'double':
            return list(value) if self.is_array else value

        def conv(v):
            return float(v) if isinstance(v, int) and not isinstance(v, bool) else v
        return [conv(v) for v in value] if self.is_array else conv(value)

    def check(self, value, values: Mapping[str, Any]) -> None:
        """Type, range and validators; ``ValueError`` naming the parameter."""
        self._check_type(value)
        for v in self.validators:        # first: their message is the more specific one
            v(self.name, value, values)
        if self.range is not None:
            lo, hi = self.range
            if not lo <= value <= hi:
                raise ValueError(f'parameter {self.name!r}: must be in [{_num(lo)}, '
                                 f'{_num(hi)}], got {value}')

    def _check_type(self, value) -> None:
        name = self.name
        if self.is_array:
            if isinstance(value, (str, bytes)) or not isinstance(value, (list, tuple)):
                what = {'double': 'numbers', 'int': 'integers', 'bool': 'booleans',
                        'string': 'strings'}[self.element_type]
                raise ValueError(f'parameter {name!r}: expected a list of {what}, '
                                 f'got {value!r}')
            for v in value:
                self._check_element(v, value)
        else:
            self._check_element(value, None)

    def _check_element(self, v, whole) -> None:
        name, t = self.name, self.element_type
        shown = v if whole is None else whole
        if t == 'double':
            if isinstance(v, bool) or not isinstance(v, (int, float)):
                kind = 'a number' if whole is None else 'a list of numbers'
                raise ValueError(f'parameter {name!r}: expected {kind}, got {shown!r}')
            if not math.isfinite(v):
                raise ValueError(f'parameter {name!r}: value {v} is not finite')
        elif t == 'int':
            if isinstance(v, bool) or not isinstance(v, int):
                raise ValueError(f'parameter {name!r}: expected an integer, got {shown!r}')
        elif t == 'bool':
            if not isinstance(v, bool):
                raise ValueError(f'parameter {name!r}: expected true or false, got {shown!r}')
        elif not isinstance(v, str):
            raise ValueError(f'parameter {name!r}: expected a string, got {shown!r}')

    # --- documentation ------------------------------------------------------------------
    def constraints(self) -> str:
        """Return the constraints in words (range and validators), ``''`` if none."""
        parts = []
        if self.range is not None:
            parts.append(f'in [{_num(self.range[0])}, {_num(self.range[1])}]')
        parts += [v.text for v in self.validators]
        return '; '.join(parts)

    def full_description(self) -> str:
        """Return the description with the unit: what the descriptor carries."""
        return f'{self.description} [{self.unit}]' if self.unit else self.description


# --- a node's schema --------------------------------------------------------------------------

class Schema:
    """The parameters of one node, in declaration order.

    Parameters
    ----------
    node : str
        The node's name (its section in a params file).
    params : iterable of Param
        Every parameter; names must be unique.
    """

    def __init__(self, node: str, params: Iterable[Param]):
        self.node = node
        self.params: dict[str, Param] = {}
        for p in params:
            if p.name in self.params:
                raise ValueError(f'{node}: parameter {p.name!r} declared twice')
            self.params[p.name] = p

    def __iter__(self) -> Iterator[Param]:
        return iter(self.params.values())

    def __contains__(self, name) -> bool:
        return name in self.params

    def __getitem__(self, name: str) -> Param:
        return self.params[name]

    def __len__(self) -> int:
        return len(self.params)

    @property
    def names(self) -> list[str]:
        return list(self.params)

    def in_group(self, *groups: str) -> list[str]:
        """Names of the parameters of these groups."""
        return [p.name for p in self if p.group in groups]

    def from_file(self) -> list[str]:
        """Names whose default is the shipped params file's value (deployment data)."""
        return [p.name for p in self if p.default is FROM_FILE]

    def defaults(self, shipped: Mapping[str, Any] | None = None) -> dict[str, Any]:
        """Every parameter with its default, in declaration order.

        ``shipped``: the flat values of the shipped params file for this node (default: read
        ``config/paper.yaml`` with :func:`adaptive_control.config.files.load_params`); a
        :class:`Derived` default gives way to a value there.
        """
        if shipped is None:
            shipped = load_params(None, self.node)
        out: dict[str, Any] = {}
        derived = []
        for p in self:
            if p.default is FROM_FILE:
                if p.name not in shipped:
                    raise ValueError(f'{self.node}: parameter {p.name!r} is deployment data but '
                                     'the shipped params file does not set it')
                out[p.name] = p.coerce(shipped[p.name])
            elif isinstance(p.default, Derived):
                if p.name in shipped:     # deployment data that may be given (q0 of a robot)
                    out[p.name] = p.coerce(shipped[p.name])
                    continue
                out[p.name] = None
                derived.append(p)
            else:
                out[p.name] = p.coerce(p.default)
        for p in derived:
            out[p.name] = p.coerce(p.default.compute(out))
        return out

    def check(self, values: Mapping[str, Any], names: Sequence[str] | None = None) -> None:
        """Run the simple checks of ``names`` (default: all) on the flat ``values``.

        Raises
        ------
        ValueError
            The first problem, naming the parameter (a missing one too).
        """
        for name in (self.names if names is None else names):
            if name not in values:
                raise ValueError(f'parameter {name!r}: missing')
            self.params[name].check(values[name], values)

    def resolve(self, values: Mapping[str, Any], names: Sequence[str]) -> dict[str, Any]:
        """Return ``values`` of ``names``, checked.

        What ``values`` lacks comes from :meth:`defaults` (a size validator may refer to a
        parameter that is not among ``names``).
        """
        full = dict(values)
        if any(n not in full for n in self.params):
            for name, value in self.defaults().items():
                full.setdefault(name, value)
        self.check(full, names)
        return {n: full[n] for n in names}

    def ros_type(self, name: str):
        """Return the rclpy ``Parameter.Type`` of ``name``."""
        from rclpy.parameter import Parameter
        return getattr(Parameter.Type, self.params[name].type.upper().replace('INT', 'INTEGER'))

    def descriptor(self, name: str, *, read_only: bool | None = None):
        """Return the ``rcl_interfaces/ParameterDescriptor`` of ``name``.

        Type, description with the unit, ROS range, additional constraints, read-only.
        """
        from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
        p = self.params[name]
        desc = ParameterDescriptor(
            name=name, type=int(self.ros_type(name).value), description=p.full_description(),
            additional_constraints=p.constraints(),
            read_only=p.read_only if read_only is None else read_only)
        if p.range is not None:
            lo, hi = p.range
            if p.type == 'int':
                desc.integer_range = [IntegerRange(from_value=int(lo), to_value=int(hi), step=0)]
            else:
                desc.floating_point_range = [FloatingPointRange(from_value=float(lo),
                                                                to_value=float(hi), step=0.0)]
        return desc

    def size_source(self, name: str) -> str | None:
        """Return the array parameter whose length ``name`` must have (:func:`size_of`), or None."""
        for v in self.params[name].validators:
            if v.per is not None:
                return v.per
        return None

    def read_only(self) -> 'Schema':
        """Return the same schema with every parameter read-only."""
        return Schema(self.node, [replace(p, read_only=True) for p in self])


# --- documentation ----------------------------------------------------------------------------

def _shown_default(p: Param, defaults: Mapping[str, Any]) -> str:
    value = defaults[p.name]
    if isinstance(p.default, Derived):
        return f'{p.default.text}'
    text = repr(value) if isinstance(value, str) else str(value).replace("'", '')
    text = text.replace('True', 'true').replace('False', 'false')
    return f'{text} (paper.yaml)' if p.default is FROM_FILE else text


def markdown(schemas: Sequence[Schema]) -> str:
    """Return the parameter reference of ``schemas`` (``docs/parameters.md``)."""
    lines = ['# Node parameters', '',
             'Generated from the schemas in `adaptive_control/config/` by',
             '`python -m adaptive_control.config`; do not edit by hand '
             '(`test/test_schema.py` checks it).',
             'A default marked *(paper.yaml)* is deployment data: the value in '
             '`config/paper.yaml`.',
             'Types and ranges are enforced by ROS too (`ros2 param describe` shows them).', '']
    for schema in schemas:
        defaults = schema.defaults()
        ro = all(p.read_only for p in schema)
        lines += [f'## `{schema.node}`', '']
        if ro:
            lines += ['Every parameter is read-only (set at start-up).', '']
        lines += ['| name | type | default | unit | constraints | description |',
                  '|---|---|---|---|---|---|']
        for p in schema:
            cells = [f'`{p.name}`', p.type.replace('_', ' '), _shown_default(p, defaults),
                     p.unit, p.constraints(),
                     p.description + (' (read-only)' if p.read_only and not ro else '')]
            lines.append('| ' + ' | '.join(c.replace('|', '\\|') for c in cells) + ' |')
        lines.append('')
    return '\n'.join(lines)


#: size validators of per-joint and per-parameter arrays
PER_JOINT = size_of('joints', 'one per joint')
PER_PARAMETER = size_of('model.theta', 'one per model parameter')


# --- the shared section (/**) -----------------------------------------------------------------

#: parameters of the ``/**`` section (every node reads them); deployment data
SHARED = (
    Param('robot', 'string', 'the robot: a shipped name (reyes_kelly: the paper\'s two-link arm '
          'in closed form; panda); or set urdf or robot_description instead',
          default='reyes_kelly', read_only=True, group='robot'),
    Param('urdf', 'string', 'path of a URDF file describing the robot (instead of robot)',
          default='', read_only=True, group='robot'),
    Param('robot_description', 'string', 'the URDF text of the robot, as robot_state_publisher '
          'takes it (instead of robot)', default='', read_only=True, group='robot'),
    Param('model.theta', 'double_array',
          'true (nominal) parameters theta, one per base parameter of the model; the paper\'s '
          'arm: [t1 .. t9] (SPEC 2): kg m^2 (t1-t3), N m (t4, t5), N m s/rad (t6, t7), N m '
          '(t8, t9); a URDF robot: those of its URDF (change the URDF, not this)',
          group='gains'),
    Param('model.v_c', 'double',
          'Coulomb sign regularisation: sgn_c(v) = tanh(v / v_c), 0 = exact sign', 'rad/s',
          range=(0.0, 10.0), group='gains'),
    Param('joints', 'string_array', "the robot's joints, in order (ros2_controllers' joints; "
          "default: the model's); joint_names is a deprecated alias of it",
          validators=(unique(),), group='joints'),
    Param('tau_max', 'double_array', 'actuator torque limits, per joint', 'N m',
          validators=(size_of('joints', 'one per joint'), gt(0.0)), group='safety'),
)


def resolve(table: Iterable[Param], values: Mapping[str, Any],
            node: str = 'adaptive_controller', *, defaults: bool = True) -> dict[str, Any]:
    """Return the values of the parameters of ``table``, checked; missing ones take defaults.

    The one way a piece of the configuration (a law's gains, the trajectory, the safety
    limits) reads its parameters: the type, range and validators of each :class:`Param` of
    its table, once. The defaults of a missing value are the table's (deployment data from the
    ``node`` section of the shipped ``config/paper.yaml``); a size validator may refer to a
    parameter of :data:`SHARED` (``joints``, ``model.theta``), which ``values`` or the
    defaults give.
    ``defaults=False``: a missing value is an error instead. A number given for an array
    with a size (one per joint, one per parameter) is repeated to that size; a numpy array (or
    number) is taken as its plain Python values.

    Raises
    ------
    ValueError
        The first problem, naming the parameter.
    """
    table = tuple(table)
    names = [p.name for p in table]
    full = dict(values)
    if not defaults:
        for name in names:
            if name not in full:
                raise ValueError(f'parameter {name!r}: missing')
    # the defaults: for missing values, and for the arrays a size validator refers to
    sizes = [v.per for p in table for v in p.validators if v.per is not None]
    if any(n not in full for n in names + sizes):
        schema = Schema(node, [*SHARED, *(p for p in table if p.name not in SHARED_NAMES)])
        for name, value in schema.defaults().items():
            full.setdefault(name, value)
    for p in table:
        value = full[p.name]
        if callable(getattr(value, 'tolist', None)):   # a numpy array or number: plain values
            value = full[p.name] = value.tolist()
        per = next((v.per for v in p.validators if v.per is not None), None)
        if (p.is_array and per is not None and isinstance(value, (int, float))
                and not isinstance(value, bool) and isinstance(full.get(per), (list, tuple))):
            value = full[p.name] = [value] * len(full[per])
        p.check(value, full)
    return {n: full[n] for n in names}


#: the names of :data:`SHARED`
SHARED_NAMES = frozenset(p.name for p in SHARED)
