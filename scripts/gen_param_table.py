#!/usr/bin/env python3
"""Generate the ROS parameter tables of docs/interfaces.md and config/uavbc_ros.yaml.

Both are derived from the code, so they cannot drift: the configuration keys from
:data:`uavbc_ros.core.config.SCHEMA`, the node-specific parameters from each node module's
``NODE_PARAMETERS`` (and ``CONFIG_KEYS``, the config keys a node declares).

Usage::

    python scripts/gen_param_table.py           # rewrite both files
    python scripts/gen_param_table.py --check   # exit 1 if either is out of date
"""

from __future__ import annotations

import argparse
import importlib
import math
from pathlib import Path
import sys
from typing import Any

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from uavbc_ros.core.config import Field, SCHEMA  # noqa: E402
from uavbc_ros.nodes.ros_params import DEFAULT_READ_ONLY_KEYS  # noqa: E402
import yaml  # noqa: E402

DOC = REPO / 'docs' / 'interfaces.md'
YAML_FILE = REPO / 'config' / 'uavbc_ros.yaml'
BEGIN = '<!-- BEGIN GENERATED PARAMETERS (scripts/gen_param_table.py) -->'
END = '<!-- END GENERATED PARAMETERS -->'
#: node name -> module with NODE_PARAMETERS (and CONFIG_KEYS; absent = every config key).
NODE_MODULES = {
    'planner': 'uavbc_ros.nodes.planner_node',
    'backscatter_controller': 'uavbc_ros.nodes.backscatter_controller',
    'channel_sim': 'uavbc_ros.nodes.channel_sim',
    'vehicle_sim': 'uavbc_ros.nodes.vehicle_sim',
    'setpoint_bridge': 'uavbc_ros.nodes.setpoint_bridge',
}
ROS_TYPE = {'float': 'double', 'int': 'integer', 'bool': 'bool', 'str': 'string',
            'xy': 'double[2]', 'xy_list': 'list of [x, y] (config only)',
            'float_list': 'list of double (config only)'}


def _value_text(value: Any) -> str:
    if isinstance(value, bool):
        return 'true' if value else 'false'
    if isinstance(value, float):
        return '{:g}'.format(value)
    if isinstance(value, list):
        return '[' + ', '.join(_value_text(v) for v in value) + ']'
    if value == '':
        return "''"
    return str(value)


def _cell(text: str) -> str:
    return text.replace('|', '\\|')


def node_parameter_rows(module) -> list[dict[str, str]]:
    """Rows (name, type, default, unit, range, description) of a node's own parameters."""
    rows = []
    for name, spec in module.NODE_PARAMETERS.items():
        if isinstance(spec, Field):
            rows.append({'name': name, 'type': ROS_TYPE[spec.kind],
                         'default': _value_text(spec.default), 'unit': spec.unit,
                         'range': spec.range_text(), 'description': spec.description,
                         'read_only': 'no' if name in getattr(
                             module, 'WRITABLE_PARAMETERS', ()) else 'yes'})
            continue
        default, desc = spec
        kind = {bool: 'bool', int: 'int', float: 'float', str: 'str'}[type(default)]
        rng = desc.additional_constraints
        if desc.floating_point_range:
            r = desc.floating_point_range[0]
            rng = '[{:g}, {:g}]'.format(r.from_value, r.to_value)
        elif desc.integer_range:
            r = desc.integer_range[0]
            rng = '[{}, {}]'.format(r.from_value, r.to_value)
        text = desc.description
        unit = ''
        if text.endswith(']') and '[' in text:
            text, unit = text[:text.rindex('[')].rstrip(), text[text.rindex('[') + 1:-1]
        rows.append({'name': name, 'type': ROS_TYPE[kind], 'default': _value_text(default),
                     'unit': unit, 'range': rng or 'any', 'description': text,
                     'read_only': 'yes' if desc.read_only else 'no'})
    return rows


def _table(rows: list[dict[str, str]], columns: list[tuple[str, str]]) -> list[str]:
    out = ['| ' + ' | '.join(title for _, title in columns) + ' |',
           '|' + '|'.join('---' for _ in columns) + '|']
    for row in rows:
        out.append('| ' + ' | '.join(_cell(row[key]) if key != 'name' else
                                     '`{}`'.format(row[key]) for key, _ in columns) + ' |')
    return out


def generated_doc_section() -> str:
    """Markdown of every parameter table (the text between BEGIN and END)."""
    lines = [BEGIN, '', '### Configuration keys (every node declares the ones it uses)', '',
             'Same names, units and ranges as `config/default.yaml` and `uavbc ... --set`. '
             'ROS type `double[2]` is a DOUBLE_ARRAY of length 2 (x, y in m, ENU). Integers '
             'are accepted for double parameters. In the planner and channel_sim every key '
             'can be changed at run time (`{}` are read-only: they fix N); the other nodes '
             'declare their keys read-only.'.format('`, `'.join(sorted(
                 DEFAULT_READ_ONLY_KEYS))), '']
    rows = []
    for key, field in SCHEMA.items():
        rows.append({'name': key, 'type': ROS_TYPE[field.kind],
                     'default': _value_text(field.default), 'unit': field.unit,
                     'range': field.range_text(), 'description': field.description})
    lines += _table(rows, [('name', 'parameter'), ('type', 'type'), ('default', 'default'),
                           ('unit', 'unit'), ('range', 'allowed'),
                           ('description', 'description')])
    for node, module_name in NODE_MODULES.items():
        module = importlib.import_module(module_name)
        keys = getattr(module, 'CONFIG_KEYS', None)
        lines += ['', '### `{}`'.format(node), '',
                  'Configuration keys: {}.'.format(
                      'all' if keys is None else ', '.join('`{}`'.format(k) for k in keys)),
                  '']
        lines += _table(node_parameter_rows(module), [
            ('name', 'parameter'), ('type', 'type'), ('default', 'default'), ('unit', 'unit'),
            ('range', 'allowed'), ('read_only', 'read-only'), ('description', 'description')])
    lines += ['', END]
    return '\n'.join(lines)


def _yaml_scalar(value: Any) -> str:
    text = yaml.safe_dump(value, default_flow_style=True).strip()
    if text.endswith('...'):
        text = text[:-3].strip()
    if isinstance(value, float) and math.isfinite(value) and '.' not in text and \
            'e' not in text:
        text += '.0'
    return text


def generated_yaml() -> str:
    """Content of config/uavbc_ros.yaml."""
    lines = [
        '# ROS 2 parameters of the uavbc_ros nodes, for --ros-args --params-file (or a launch',
        '# file).  GENERATED by scripts/gen_param_table.py from the configuration schema and',
        "# the nodes' NODE_PARAMETERS: edit those and re-run the script, not this file.",
        '# The values are the defaults (config/default.yaml).  Add `use_sim_time: true` to run',
        '# on /clock.  Config keys are shared by every node (`/**`); each node declares the',
        '# ones it uses and ignores the others.',
        '/**:',
        '  ros__parameters:',
    ]
    section = None
    for key, field in SCHEMA.items():
        if field.kind in ('xy_list', 'float_list'):
            continue    # not ROS parameters (nodes/ros_params.NOT_ROS_KINDS)
        head = key.split('.')[0]
        if head != section:
            section = head
            lines.append('    # --- {} ---'.format(section))
        unit = ' [{}]'.format(field.unit) if field.unit else ''
        value = _yaml_scalar(field.default)
        lines.append('    {}: {}  # {}{}'.format(key, value, field.description, unit))
    for node, module_name in NODE_MODULES.items():
        module = importlib.import_module(module_name)
        lines += ['/**/{}:'.format(node), '  ros__parameters:']
        for name, spec in module.NODE_PARAMETERS.items():
            if isinstance(spec, Field):
                default, text = spec.default, spec.description + (
                    ' [{}]'.format(spec.unit) if spec.unit else '')
            else:
                default, text = spec[0], spec[1].description
            lines.append('    {}: {}  # {}'.format(name, _yaml_scalar(default), text))
    return '\n'.join(lines) + '\n'


def updated_doc(text: str) -> str:
    """``text`` (docs/interfaces.md) with the generated section replaced."""
    if BEGIN not in text or END not in text:
        raise SystemExit('{} has no generated-parameters markers'.format(DOC))
    head = text[:text.index(BEGIN)]
    tail = text[text.index(END) + len(END):]
    return head + generated_doc_section() + tail


def main(argv: list[str] | None = None) -> int:
    """Rewrite (or with --check, verify) docs/interfaces.md and config/uavbc_ros.yaml."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--check', action='store_true',
                        help='exit 1 if a generated file is out of date')
    args = parser.parse_args(argv)
    wanted = {DOC: updated_doc(DOC.read_text()), YAML_FILE: generated_yaml()}
    stale = [path for path, text in wanted.items()
             if not path.exists() or path.read_text() != text]
    if args.check:
        for path in stale:
            print('{} is out of date: run scripts/gen_param_table.py'.format(
                path.relative_to(REPO)), file=sys.stderr)
        return 1 if stale else 0
    for path in stale:
        path.write_text(wanted[path])
        print('wrote {}'.format(path.relative_to(REPO)))
    return 0


if __name__ == '__main__':
    sys.exit(main())
