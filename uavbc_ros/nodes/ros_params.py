"""ROS parameters of the uavbc_ros nodes, declared from the configuration schema.

Every node declares the keys of :data:`uavbc_ros.core.config.SCHEMA` as ROS parameters with
the same dotted names (``scenario.altitude_m``), a :class:`ParameterDescriptor` carrying the
description, the unit and the allowed range (``FloatingPointRange`` / ``IntegerRange``), and
reads them back into one validated :class:`~uavbc_ros.core.config.Config`.

Type mapping (schema kind -> ROS parameter type): ``float`` -> DOUBLE, ``int`` -> INTEGER,
``bool`` -> BOOL, ``str`` -> STRING, ``xy`` -> DOUBLE_ARRAY of length 2.  Integers given for
float keys (``duration_s: 20`` in a YAML file or ``-p scenario.duration_s:=20``) are accepted
and converted, so users need not write ``20.0``.

Typical use in a node::

    declare_config_parameters(node)
    cfg = config_from_node(node)              # raises ConfigError with the reason
    install_config_validator(node, on_change)  # rejects bad sets, reason from ConfigError

A rejected set (out of range, wrong type, cross-key check such as a duration that is not a
whole number of slots) returns ``SetParametersResult(successful=False, reason=...)`` and
leaves every parameter as it was.
"""

from __future__ import annotations

import math
from typing import Any, Callable, Iterable, Sequence

from rcl_interfaces.msg import (FloatingPointRange, IntegerRange, ParameterDescriptor,
                                ParameterType, SetParametersResult)
from rclpy.exceptions import InvalidParameterTypeException, InvalidParameterValueException
from rclpy.node import Node
from rclpy.parameter import Parameter

from ..core.config import coerce_value, Config, ConfigError, Field, SCHEMA

#: Schema kinds that are not declared as ROS parameters (the fleet lists, issue 21: the
#: nodes plan and fly one UB; an empty list has no ROS array type).
NOT_ROS_KINDS = frozenset({'xy_list', 'float_list'})
#: Keys that cannot change while a node runs: they fix N, the length of every plan array.
DEFAULT_READ_ONLY_KEYS = frozenset({'scenario.duration_s', 'scenario.slot_s'})

_ROS_TYPES = {
    'float': ParameterType.PARAMETER_DOUBLE,
    'int': ParameterType.PARAMETER_INTEGER,
    'bool': ParameterType.PARAMETER_BOOL,
    'str': ParameterType.PARAMETER_STRING,
    'xy': ParameterType.PARAMETER_DOUBLE_ARRAY,
}


def ros_parameter_type(field: Field) -> int:
    """ROS ``ParameterType`` constant of a schema field."""
    return _ROS_TYPES[field.kind]


def parameter_descriptor(key: str, field: Field | None = None,
                         read_only: bool = False) -> ParameterDescriptor:
    """Descriptor of config key ``key``: type, description with unit, range, read-only flag."""
    field = field if field is not None else SCHEMA[key]
    unit = ' [{}]'.format(field.unit) if field.unit else ''
    desc = ParameterDescriptor(
        name=key,
        type=ros_parameter_type(field),
        description=field.description + unit,
        additional_constraints=field.range_text(),
        read_only=read_only,
    )
    if field.kind == 'float' and (field.low is not None or field.high is not None):
        desc.floating_point_range = [FloatingPointRange(
            from_value=float(field.low) if field.low is not None else -math.inf,
            to_value=float(field.high) if field.high is not None else math.inf,
            step=0.0)]
    elif field.kind == 'int' and (field.low is not None or field.high is not None):
        desc.integer_range = [IntegerRange(
            from_value=int(field.low) if field.low is not None else -2 ** 63,
            to_value=int(field.high) if field.high is not None else 2 ** 63 - 1,
            step=1)]
    return desc


def to_ros_value(key: str, value: Any) -> Any:
    """Config value -> the Python value of its ROS parameter type (xy -> list of 2 floats)."""
    field = SCHEMA[key]
    if field.kind == 'xy':
        return [float(v) for v in value]
    if field.kind == 'float':
        return float(value)
    return value


def _converted_override(field: Field, value: Any) -> Any:
    """Integer -> float for DOUBLE keys (and int lists for xy), whole floats for INTEGER keys."""
    if field.kind == 'float' and isinstance(value, int) and not isinstance(value, bool):
        return float(value)
    if field.kind == 'xy' and isinstance(value, (list, tuple)) and all(
            isinstance(v, (int, float)) and not isinstance(v, bool) for v in value):
        return [float(v) for v in value]
    if field.kind == 'int' and isinstance(value, float) and value.is_integer():
        return int(value)
    return value


def declare_config_parameters(node: Node, keys: Iterable[str] | None = None,
                              read_only_keys: Iterable[str] = DEFAULT_READ_ONLY_KEYS,
                              defaults: Config | None = None) -> None:
    """Declare every config key (or ``keys``) as a ROS parameter of ``node``.

    Values come from the node's parameter overrides (``--ros-args -p``/``--params-file``),
    else from ``defaults`` (a Config), else from the schema default.

    Raises
    ------
    ConfigError
        when an override has the wrong type or is out of range; the message names the key.

    """
    read_only = frozenset(read_only_keys)
    base = defaults.flat() if defaults is not None else None
    overrides = parameter_overrides(node)
    for key in (keys if keys is not None else SCHEMA):
        field = SCHEMA[key]
        if field.kind in NOT_ROS_KINDS:
            continue
        default = to_ros_value(key, base[key] if base is not None else field.default)
        desc = parameter_descriptor(key, field, read_only=key in read_only)
        value = default
        if key in overrides:
            value = _converted_override(field, overrides[key])
        try:
            node.declare_parameter(key, value, desc, ignore_override=True)
        except InvalidParameterTypeException:
            raise ConfigError('{} must be {}, got {!r}'.format(
                key, field.range_text(), value)) from None
        except InvalidParameterValueException:
            raise ConfigError('{} must be {}, got {!r}'.format(
                key, field.range_text(), value)) from None


def parameter_overrides(node: Node) -> dict[str, Any]:
    """Return the values given on the command line / params file, by name.

    rclpy keeps them in ``Node._parameter_overrides`` (no public accessor in Jazzy); reading
    them lets integer values for float keys be converted instead of rejected.
    """
    raw = getattr(node, '_parameter_overrides', {}) or {}
    return {name: param.value for name, param in raw.items()}


def config_from_node(node: Node, base: Config | None = None) -> Config:
    """Read the declared config parameters of ``node`` into a validated :class:`Config`.

    Keys the node has not declared keep their value from ``base`` (or the schema default).

    Raises
    ------
    ConfigError
        with the reason when a value or a cross-key check is invalid.

    """
    flat = base.flat() if base is not None else {}
    for key in SCHEMA:
        if node.has_parameter(key):
            flat[key] = node.get_parameter(key).value
    return Config.from_flat(flat)


def config_with_parameters(current: Config, parameters: Sequence[Parameter]) -> Config:
    """Return ``current`` with the config keys among ``parameters`` changed, validated.

    Non-config parameters are ignored.

    Raises
    ------
    ConfigError
        with the reason when a new value or a cross-key check is invalid.

    """
    changes = {}
    for param in parameters:
        if param.name not in SCHEMA:
            continue
        if param.type_ == Parameter.Type.NOT_SET:
            raise ConfigError('{} cannot be undeclared'.format(param.name))
        changes[param.name] = coerce_value(param.name, param.value)
    return current.updated(changes)


def install_config_validator(
        node: Node,
        on_accepted: Callable[[Config, list[str]], None] | None = None,
        extra_validator: Callable[[Sequence[Parameter]], str | None] | None = None,
        base: Config | None = None) -> None:
    """Register an on-set-parameters callback that validates changes through :class:`Config`.

    The callback builds the candidate configuration (current parameter values with the
    requested changes) and rejects the whole set with the :class:`ConfigError` reason when
    it is invalid, so a rejected change leaves everything as it was.  ``extra_validator``
    may check node-specific parameters and return a reason string to reject (or None).
    After an accepted set, ``on_accepted(new_config, changed_keys)`` is called from a
    post-set callback (the parameters are then in place).  Call this after
    :func:`declare_config_parameters`.
    """
    convert = _make_pre_set_converter(node)
    node.add_pre_set_parameters_callback(convert)

    def validate(parameters: list[Parameter]) -> SetParametersResult:
        if extra_validator is not None:
            reason = extra_validator(parameters)
            if reason:
                return SetParametersResult(successful=False, reason=reason)
        if not any(p.name in SCHEMA for p in parameters):
            return SetParametersResult(successful=True)
        try:
            config_with_parameters(config_from_node(node, base), parameters)
        except ConfigError as err:
            return SetParametersResult(successful=False, reason=str(err))
        return SetParametersResult(successful=True)

    node.add_on_set_parameters_callback(validate)
    if on_accepted is not None:
        def after(parameters: list[Parameter]) -> None:
            changed = [p.name for p in parameters if p.name in SCHEMA]
            if changed:
                on_accepted(config_from_node(node, base), changed)
        node.add_post_set_parameters_callback(after)


def _make_pre_set_converter(node: Node | None = None
                            ) -> Callable[[list[Parameter]], list[Parameter]]:
    """Pre-set callback converting integers for DOUBLE keys (ints in xy lists) to floats.

    With ``node``, integers for the node's own DOUBLE parameters are converted too
    (``ros2 param set /planner replan.deviation_m 3``).
    """
    def convert(parameters: list[Parameter]) -> list[Parameter]:
        out = []
        for param in parameters:
            field = SCHEMA.get(param.name)
            if field is not None and param.type_ != Parameter.Type.NOT_SET:
                value = _converted_override(field, param.value)
                if value is not param.value:
                    param = Parameter(param.name, value=value)
            elif (node is not None and param.type_ == Parameter.Type.INTEGER
                  and node.has_parameter(param.name) and node.get_parameter(
                      param.name).type_ == Parameter.Type.DOUBLE):
                param = Parameter(param.name, value=float(param.value))
            out.append(param)
        return out
    return convert


def config_to_ros_yaml_dict(cfg: Config, node_pattern: str = '/**',
                            extra: dict[str, Any] | None = None) -> dict[str, Any]:
    """``{node_pattern: {'ros__parameters': {...}}}`` for a ``--params-file`` YAML.

    Dotted keys are written flat (``scenario.altitude_m: 10.0``), which rcl accepts; floats
    stay floats so the DOUBLE parameters get DOUBLE values.  The keys of
    :data:`NOT_ROS_KINDS` (the fleet lists) are left out: they are no ROS parameters, and
    rcl cannot parse a list of [x, y] lists in a params file.
    """
    params = {key: to_ros_value(key, value) for key, value in cfg.flat().items()
              if SCHEMA[key].kind not in NOT_ROS_KINDS}
    params.update(extra or {})
    return {node_pattern: {'ros__parameters': params}}
