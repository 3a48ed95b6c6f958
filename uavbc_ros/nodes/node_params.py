"""Node-specific ROS parameters (``rate_hz``, ``pose_qos``, ``vehicle.wind_mps`` ...).

The configuration keys of :data:`uavbc_ros.core.config.SCHEMA` are declared by
:mod:`uavbc_ros.nodes.ros_params`; the few parameters that only one node has are described
here with the same :class:`~uavbc_ros.core.config.Field` type, so they get the same
``ParameterDescriptor`` (description, unit, range) and the same error messages.  They are
declared read-only: they fix a node's timers and subscriptions, which are set up once.
"""

from __future__ import annotations

import math
import numbers
from typing import Any, Collection, Mapping

from rclpy.exceptions import InvalidParameterTypeException, InvalidParameterValueException
from rclpy.node import Node

from .ros_params import parameter_descriptor
from ..core.config import ConfigError, Field


def _is_number(value: Any) -> bool:
    return isinstance(value, numbers.Real) and not isinstance(value, bool)


def _check(name: str, field: Field, value: Any) -> Any:
    bad = ConfigError('{} must be {}, got {!r}'.format(name, field.range_text(), value))
    if field.kind == 'str':
        if not isinstance(value, str) or (field.choices and value not in field.choices):
            raise bad
        return value
    if field.kind == 'xy':
        # rclpy gives double arrays as array.array('d'); a scalar or a string is a wrong type
        if isinstance(value, (str, bytes)) or not hasattr(value, '__len__') or \
                len(value) != 2 or not all(_is_number(v) for v in value):
            raise bad
        xy = [float(v) for v in value]
        if not all(math.isfinite(v) for v in xy):
            raise bad
        return xy
    if field.kind == 'bool':
        if not isinstance(value, bool):
            raise bad
        return value
    if not _is_number(value):
        raise bad
    number = float(value)
    ok = True
    if field.low is not None:
        ok &= number > field.low if field.low_open else number >= field.low
    if field.high is not None:
        ok &= number < field.high if field.high_open else number <= field.high
    if not ok or number != number:
        raise bad
    return int(value) if field.kind == 'int' else number


def check_field_value(name: str, field: Field, value: Any) -> Any:
    """Return ``value`` checked against ``field`` (integers accepted for floats).

    Raises
    ------
    ConfigError
        one line naming the parameter and the allowed values, for a wrong type or range.

    """
    return _check(name, field, value)


def declare_node_parameters(node: Node, fields: Mapping[str, Field],
                            writable: Collection[str] = ()) -> dict[str, Any]:
    """Declare ``fields`` (name -> Field) on ``node``; return the checked values.

    Read-only, except the names in ``writable`` (which the node re-reads when it uses
    them; rclpy checks their type and range on every change).  Integers given for float
    parameters are accepted.

    Raises
    ------
    ConfigError
        naming the parameter when a value has the wrong type or is out of range.

    """
    overrides = {name: p.value for name, p in
                 (getattr(node, '_parameter_overrides', {}) or {}).items()}
    values = {}
    for name, field in fields.items():
        value = overrides.get(name, field.default)
        if field.kind == 'float' and isinstance(value, int) and not isinstance(value, bool):
            value = float(value)
        if field.kind == 'xy' and isinstance(value, (list, tuple)):
            value = [float(v) if isinstance(v, int) and not isinstance(v, bool) else v
                     for v in value]
        try:
            node.declare_parameter(
                name, value, parameter_descriptor(name, field, name not in writable),
                ignore_override=True)
        except (InvalidParameterTypeException, InvalidParameterValueException, TypeError):
            raise ConfigError('{} must be {}, got {!r}'.format(
                name, field.range_text(), value)) from None
        values[name] = _check(name, field, node.get_parameter(name).value)
    return values


def now_s(node: Node) -> float:
    """Return the ROS time of ``node`` in seconds (sim time with ``use_sim_time``)."""
    return node.get_clock().now().nanoseconds * 1e-9
