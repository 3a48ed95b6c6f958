"""Unknown parameter overrides: rejected at start, naming the key and the closest valid name.

rclpy keeps every ``--ros-args -p NAME:=VALUE`` and ``--params-file`` value that a node did
not declare in ``Node._parameter_overrides`` and ignores it, so a misspelt
``-p scenario.altitud_m:=12.0`` used to be silently without effect.  After a node is built,
:func:`check_parameter_overrides` compares the overrides it received with what it declared:

* a name that no uavbc_ros node has (:func:`known_parameter_names`: the configuration keys
  and every node's own parameters) is an error, from the command line or from a
  parameters file;
* a name that another uavbc_ros node has is accepted: the files of ``uavbc mission``, the
  launch file and ``config/uavbc_ros.yaml`` give every node one shared ``/**`` section,
  scripts pass one set of ``-p`` to several nodes, and each node declares only the keys it
  uses.  Given with ``-p`` on the node's own command line it is logged as ignored;
* ROS's own parameters (``use_sim_time``, ``start_type_description_service``,
  ``qos_overrides.*``) are always accepted.

The error names the key and the closest valid name (:func:`closest_name`, difflib: among
the node's own parameters for a ``-p`` name, among every node's otherwise), and
:func:`uavbc_ros.nodes.node_main.run_node` turns it into one line on stderr and exit 2.
"""

from __future__ import annotations

import difflib
import functools
import importlib
from typing import Any, Iterable, Sequence

from ..core.config import SCHEMA
from ..core.errors import UnknownParameterError  # noqa: F401  (defined there, re-exported)

#: Parameters rclpy / rcl define for every node.
STANDARD_PARAMETERS = frozenset({'use_sim_time', 'start_type_description_service'})
#: Prefixes of parameters rclpy declares itself (QoS overrides of publishers/subscriptions).
STANDARD_PREFIXES = ('qos_overrides.',)
#: Modules whose ``NODE_PARAMETERS`` (name -> Field or (default, descriptor)) a node declares
#: (the recorder lists its names in ``PARAMETER_NAMES``).
NODE_PARAMETER_MODULES = (
    'uavbc_ros.nodes.planner_node',
    'uavbc_ros.nodes.backscatter_controller',
    'uavbc_ros.nodes.channel_sim',
    'uavbc_ros.nodes.vehicle_sim',
    'uavbc_ros.nodes.setpoint_bridge',
    'uavbc_ros.nodes.px4_bridge',
    'uavbc_ros.nodes.recorder_node',
)
#: Parameters declared outside ``NODE_PARAMETERS`` (pose_input, lockstep).
SHARED_NODE_PARAMETERS = ('pose_frame_id', 'lockstep')


def is_standard_parameter(name: str) -> bool:
    """Return True for ROS's own parameters (``use_sim_time``, ``qos_overrides.*``)."""
    return name in STANDARD_PARAMETERS or name.startswith(STANDARD_PREFIXES)


def node_parameter_definitions() -> dict[str, list[Any]]:
    """Return name -> definitions (Field or (default, descriptor)) over every node module."""
    found: dict[str, list[Any]] = {}
    for module_name in NODE_PARAMETER_MODULES:
        module = importlib.import_module(module_name)
        for name, spec in getattr(module, 'NODE_PARAMETERS', {}).items():
            found.setdefault(name, []).append(spec)
        for name in getattr(module, 'PARAMETER_NAMES', ()):
            found.setdefault(name, [])
    return found


@functools.lru_cache(maxsize=1)
def known_parameter_names() -> frozenset[str]:
    """Return every parameter name a uavbc_ros node declares (config keys, node parameters)."""
    return frozenset(SCHEMA) | frozenset(node_parameter_definitions()) | frozenset(
        SHARED_NODE_PARAMETERS) | STANDARD_PARAMETERS


def closest_name(name: str, candidates: Iterable[str]) -> str | None:
    """Return the candidate most like ``name`` (difflib, ratio >= 0.6), or None."""
    matches = difflib.get_close_matches(name, sorted(set(candidates)), n=1, cutoff=0.6)
    return matches[0] if matches else None


def unknown_parameter_text(name: str, candidates: Iterable[str], where: str) -> str:
    """One line: ``unknown parameter NAME (WHERE); did you mean CLOSEST?``."""
    suggestion = closest_name(name, candidates)
    hint = '; did you mean {}?'.format(suggestion) if suggestion else \
        '; see docs/interfaces.md for the parameters'
    return 'unknown parameter {} ({}){}'.format(name, where, hint)


def command_line_parameter_names(args: Sequence[str] | None) -> set[str]:
    """Names given with ``-p`` / ``--param NAME:=VALUE`` inside ``--ros-args`` of ``args``.

    A node-qualified ``-p planner:NAME:=VALUE`` counts as ``NAME``.
    """
    names: set[str] = set()
    in_ros_args = False
    tokens = list(args or [])
    k = 0
    while k < len(tokens):
        token = tokens[k]
        if token == '--ros-args':
            in_ros_args = True
        elif token == '--':
            in_ros_args = False
        elif in_ros_args and token in ('-p', '--param') and k + 1 < len(tokens):
            k += 1
            rule = tokens[k].split(':=', 1)[0]
            names.add(rule.rsplit(':', 1)[-1])
        k += 1
    return names


def check_parameter_overrides(node, args: Sequence[str] | None) -> list[str]:
    """Raise :class:`UnknownParameterError` for an override that no uavbc_ros node has.

    ``args`` are the command-line arguments the node's context was initialised with.
    Returns the names given with ``-p`` that the node does not use (logged as ignored).
    """
    overrides = getattr(node, '_parameter_overrides', {}) or {}
    declared = set(getattr(node, '_parameters', {}) or {})
    on_command_line = command_line_parameter_names(args)
    ignored = []
    for name in sorted(overrides):
        if name in declared or is_standard_parameter(name):
            continue
        if name not in known_parameter_names():
            if name in on_command_line:
                where = 'not a parameter of node {}'.format(node.get_fully_qualified_name())
                candidates = declared
            else:
                where, candidates = 'no uavbc_ros node has it', known_parameter_names()
            if closest_name(name, candidates) is None:
                candidates = set(candidates) | known_parameter_names()
            raise UnknownParameterError(unknown_parameter_text(name, candidates, where))
        if name in on_command_line and name not in SCHEMA:
            ignored.append(name)
    if ignored:
        node.get_logger().warning('parameter{} {} not used by node {}: ignored'.format(
            's' if len(ignored) > 1 else '', ', '.join(ignored),
            node.get_fully_qualified_name()))
    return ignored
