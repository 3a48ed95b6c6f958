"""``uavbc sweep``: plan a grid of configuration values for several schemes.

Every combination of the ``--key``/``--values`` pairs is planned with every ``--scheme``
(default: all registered schemes).  The plans run on ``--jobs`` processes, or on an
existing dask.distributed cluster (``--dask ADDRESS``), with the resumable cache of the
reproduction runner (``DIR/.cache``: a rerun only plans what is missing).  Output in DIR:

* ``sweep.csv``: one row per point and scheme; units in the column names.
* ``sweep.png``: served bits against the first key, and the gain of the reference scheme
  (``proposed`` when swept) over each other scheme.
* ``sweep.json``: every value used: the specs, the values, the base configuration and the
  complete configuration and result of each point.

SPEC is a comma list (``8,10,12``), a range ``start:stop:step`` (stop included when it is
on the grid) or a YAML list (``'[[5, 0], [7, 0]]'``, for list-valued keys).  Invalid keys,
specs or values exit with status 2 and one line naming them; infeasible points are kept
(their ``status`` says so) and do not fail the sweep.
"""

from __future__ import annotations

import argparse
import csv
import itertools
import json
import math
from pathlib import Path
import sys
from typing import Any

from uavbc_ros.commands.common import add_config_arguments, ConfigError, fail
from uavbc_ros.core.errors import SpecError  # noqa: F401  (defined there, re-exported)
from uavbc_ros.core.planning.schemes import SCHEMES

EXIT_OK, EXIT_FAILED, EXIT_USAGE = 0, 1, 2
#: Version of the layout of sweep.json.
SCHEMA_VERSION = 1
#: Largest number of values of one key, and of plans in one sweep.
MAX_VALUES = 10000
MAX_PLANS = 100000
CSV_NAME, PNG_NAME, JSON_NAME = 'sweep.csv', 'sweep.png', 'sweep.json'


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Register the options of ``uavbc sweep``."""
    parser.add_argument('--key', dest='keys', action='append', default=[], metavar='KEY',
                        help='dotted configuration key to sweep, e.g. scenario.altitude_m '
                             '(repeatable: one --values per --key, the grid is their '
                             'product)')
    parser.add_argument('--values', dest='specs', action='append', default=[],
                        metavar='SPEC',
                        help='values of the preceding --key: a comma list (8,10,12), '
                             'start:stop:step (stop included when on the grid) or a YAML '
                             'list')
    parser.add_argument('--scheme', dest='schemes', action='append', choices=SCHEMES,
                        help='scheme to plan (repeatable; default: every scheme); the gain '
                             'panel compares proposed (or the first) with the others')
    add_config_arguments(parser)
    parser.add_argument('--out', metavar='DIR', required=True,
                        help='output directory (sweep.csv, sweep.png, sweep.json, .cache/)')
    parser.add_argument('--jobs', type=int, default=None,
                        help='worker processes (default: the usable cores)')
    parser.add_argument('--dask', metavar='ADDRESS',
                        help='run the plans on the dask.distributed scheduler at ADDRESS '
                             '(e.g. tcp://10.0.0.5:8786) instead of local processes')
    parser.add_argument('--no-cache', action='store_true',
                        help='plan every point again (default: reuse DIR/.cache)')
    parser.add_argument('--no-progress', action='store_true', help='no progress bar')


# --- SPEC ----------------------------------------------------------------------------------
def parse_values(key: str, spec: str) -> list[Any]:
    """Values of ``key`` described by ``spec``, each checked against the key's schema.

    Raises SpecError (one line naming the key or the spec).
    """
    import yaml

    from uavbc_ros.core.config import coerce_value, SCHEMA

    if key not in SCHEMA:
        try:
            coerce_value(key, None)
        except ConfigError as err:
            raise SpecError('--key {}: {}'.format(key, err)) from None
    kind = SCHEMA[key].kind
    text = spec.strip()
    where = '--values {!r} for {}'.format(spec, key)
    if not text:
        raise SpecError(where + ': no values')
    if text.startswith('['):
        try:
            items = yaml.safe_load(text)
        except yaml.YAMLError:
            items = None
        if not isinstance(items, list) or not items:
            raise SpecError(where + ': not a non-empty YAML list')
    elif text.count(':') == 2 and kind in ('float', 'int'):
        items = _range(where, text, kind)
    elif ':' in text and kind in ('float', 'int'):
        raise SpecError(where + ': a range is start:stop:step')
    else:
        items = [t.strip() for t in text.split(',')]
        if any(not t for t in items):
            raise SpecError(where + ': empty item in the comma list')
    if len(items) > MAX_VALUES:
        raise SpecError('{}: {} values, at most {}'.format(where, len(items), MAX_VALUES))
    values = []
    for item in items:
        try:
            value = coerce_value(key, item)
        except ConfigError as err:
            raise SpecError('{}: {}'.format(where, err)) from None
        if value not in values:
            values.append(value)
    return values


def _range(where: str, text: str, kind: str) -> list[float]:
    """start, start + step, ... up to stop (included when on the grid, to 1e-9 steps)."""
    try:
        start, stop, step = (float(part) for part in text.split(':'))
    except ValueError:
        raise SpecError(where + ': start:stop:step must be three numbers') from None
    if not all(math.isfinite(v) for v in (start, stop, step)):
        raise SpecError(where + ': start, stop and step must be finite')
    if step == 0.0:
        raise SpecError(where + ': step must not be 0')
    count = math.floor((stop - start) / step + 1e-9) + 1
    if count < 1:
        raise SpecError(where + ': the range is empty (step has the wrong sign?)')
    if count > MAX_VALUES:
        raise SpecError('{}: {} values, at most {}'.format(where, count, MAX_VALUES))
    values = [float('{:.12g}'.format(start + i * step)) for i in range(count)]
    if kind == 'int':
        if not all(v.is_integer() for v in values):
            raise SpecError(where + ': an integer key needs integer start and step')
        return [int(v) for v in values]
    return values


def sweep_grid(keys: list[str], specs: list[str]) -> dict[str, list[Any]]:
    """``{key: values}`` of the --key/--values pairs; SpecError when they do not pair up."""
    if not keys:
        raise SpecError('--key: at least one --key KEY --values SPEC pair is needed')
    if len(keys) != len(specs):
        raise SpecError('--key and --values must come in pairs, got {} --key and {} '
                        '--values'.format(len(keys), len(specs)))
    grid: dict[str, list[Any]] = {}
    for key, spec in zip(keys, specs):
        if key in grid:
            raise SpecError('--key {} is given twice'.format(key))
        grid[key] = parse_values(key, spec)
    return grid


# --- the sweep -----------------------------------------------------------------------------
def run(args: argparse.Namespace) -> int:
    """Plan the grid, write the CSV, PNG and JSON; return the exit status."""
    from uavbc_ros.core.config import load_config, parse_set_options

    try:
        grid = sweep_grid(args.keys, args.specs)
        base = load_config(args.config, args.sets)
        overridden = sorted(set(parse_set_options(args.sets)) & set(grid))
    except (SpecError, ConfigError) as err:
        return fail(err, EXIT_USAGE)
    schemes = list(dict.fromkeys(args.schemes or list(SCHEMES)))
    if args.jobs is not None and args.jobs < 1:
        return fail('--jobs must be >= 1, got {}'.format(args.jobs), EXIT_USAGE)
    combos = list(itertools.product(*grid.values()))
    if len(combos) * len(schemes) > MAX_PLANS:
        return fail('the sweep has {} plans, at most {}'.format(
            len(combos) * len(schemes), MAX_PLANS), EXIT_USAGE)
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        return fail('--out: {} is not a directory'.format(out), EXIT_USAGE)
    for key in overridden:
        print('uavbc sweep: warning: --set {} is overridden by the swept --key {}'.format(
            key, key), file=sys.stderr)
    configs = []
    for combo in combos:
        point = dict(zip(grid, combo))
        try:
            configs.append(base.updated(point))
        except ConfigError as err:
            return fail('sweep point {}: {}'.format(
                ', '.join('{}={}'.format(k, v) for k, v in point.items()), err), EXIT_USAGE)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        return fail('--out: cannot create {}: {}'.format(out, err.strerror), EXIT_USAGE)
    try:
        summaries, computed = _plan_all(args, configs, schemes, out)
    except _DaskError as err:
        return fail(err, EXIT_USAGE)
    rows = sweep_rows(grid, combos, schemes, summaries)
    write_csv(out / CSV_NAME, list(grid), rows)
    write_json(out / JSON_NAME, args, grid, schemes, base, configs, rows)
    plot_sweep(out / PNG_NAME, grid, schemes, rows)
    total = len(combos) * len(schemes)
    print('uavbc sweep: {} points x {} schemes = {} plans ({} computed, {} cached)'.format(
        len(combos), len(schemes), total, computed, total - computed))
    infeasible = sum(1 for r in rows if not r['feasible'])
    if infeasible:
        print('  {} plans infeasible (status in {})'.format(infeasible, CSV_NAME))
    for name in (CSV_NAME, PNG_NAME, JSON_NAME):
        print('  wrote {}'.format(out / name))
    return EXIT_OK


class _DaskError(Exception):
    """--dask cannot be used (not installed, or no scheduler at the address)."""


def _plan_all(args: argparse.Namespace, configs: list, schemes: list[str], out: Path
              ) -> tuple[dict, int]:
    """Summaries of every (config, scheme) as ``{(index, scheme): summary}``; plans run."""
    from uavbc_ros.reproduction.runner import (code_version, default_jobs, PointCache,
                                               PointTask, run_points)

    tasks = {(i, s): PointTask.make(cfg, s) for i, cfg in enumerate(configs) for s in schemes}
    cache = None if args.no_cache else PointCache(out / '.cache', code_version())
    cached = 0 if cache is None else sum(1 for t in set(tasks.values())
                                         if cache.load(t) is not None)
    client = None
    executor = None
    if args.dask:
        client = _dask_client(args.dask)
        executor = client.get_executor()
    try:
        done = run_points(tasks.values(), cache, args.jobs or default_jobs(),
                          progress=not args.no_progress, label='sweep', executor=executor)
    finally:
        if client is not None:
            client.close()
    return {k: done[t] for k, t in tasks.items()}, len(set(tasks.values())) - cached


def _dask_client(address: str):
    """Connect a dask.distributed client to ``address`` (the cluster is not ours)."""
    try:
        from dask.distributed import Client
    except ImportError:
        raise _DaskError("--dask needs dask.distributed: pip install 'uavbc_ros[dask]' "
                         '(or dask[distributed])') from None
    try:
        return Client(address, timeout=10, set_as_default=False)
    except (OSError, TimeoutError, ValueError) as err:
        raise _DaskError('--dask {}: cannot connect to a scheduler there: {}'.format(
            address, err)) from None


def sweep_rows(grid: dict[str, list[Any]], combos: list[tuple], schemes: list[str],
               summaries: dict) -> list[dict[str, Any]]:
    """One row per point and scheme, with the gain of the reference scheme over it.

    The reference is ``proposed`` when it is swept, else the first scheme; ``gain_percent``
    is 100 (served_ref - served) / served, None on the reference's rows and when served is
    0.  An infeasible plan (the demand cannot be met) still has the best value found; its
    row says ``feasible`` False.
    """
    ref = reference_scheme(schemes)
    rows = []
    for i, combo in enumerate(combos):
        ref_sum = summaries[(i, ref)]
        for scheme in schemes:
            s = summaries[(i, scheme)]
            gain = None
            if scheme != ref and s['planner_served_bits'] > 0.0:
                gain = 100.0 * (ref_sum['planner_served_bits'] - s['planner_served_bits']) \
                    / s['planner_served_bits']
            rows.append(dict(zip(grid, combo), scheme=scheme, status=s['status'],
                             feasible=bool(s['feasible']),
                             delivered_bits=s['delivered_bits'],
                             served_bits=s['planner_served_bits'], gain_percent=gain,
                             iterations=s['iterations'], solve_time_s=s['solve_time_s'],
                             message=s['message']))
    return rows


def reference_scheme(schemes: list[str]) -> str:
    """Return the scheme the gains are measured from: proposed, or the first one."""
    return 'proposed' if 'proposed' in schemes else schemes[0]


#: Columns of sweep.csv after the swept keys (whose dotted names carry their units).
CSV_COLUMNS = ('scheme', 'status', 'feasible', 'delivered_bits', 'served_bits',
               'gain_percent', 'iterations', 'solve_time_s', 'message')


def write_csv(path: Path, keys: list[str], rows: list[dict[str, Any]]) -> None:
    """sweep.csv: the swept keys, then CSV_COLUMNS (empty cell: no gain)."""
    with path.open('w', newline='') as stream:
        writer = csv.writer(stream)
        writer.writerow(list(keys) + list(CSV_COLUMNS))
        for row in rows:
            cells = []
            for name in list(keys) + list(CSV_COLUMNS):
                value = row[name]
                if value is None:
                    value = ''
                elif isinstance(value, list):
                    value = json.dumps(value)
                elif isinstance(value, float):
                    value = repr(value)
                cells.append(value)
            writer.writerow(cells)


def write_json(path: Path, args: argparse.Namespace, grid: dict[str, list[Any]],
               schemes: list[str], base, configs: list, rows: list[dict[str, Any]]) -> None:
    """sweep.json: every value the sweep used, and every result."""
    from uavbc_ros.core.config import SCHEMA

    per_point = len(schemes)
    data = {
        'schema_version': SCHEMA_VERSION,
        'keys': [{'key': k, 'spec': spec, 'unit': SCHEMA[k].unit, 'values': grid[k]}
                 for k, spec in zip(grid, args.specs)],
        'schemes': schemes,
        'reference_scheme': reference_scheme(schemes),
        'config_file': args.config,
        'sets': list(args.sets),
        'base_config': base.nested(),
        'points': [dict(row, config=configs[i // per_point].flat())
                   for i, row in enumerate(rows)],
    }
    path.write_text(json.dumps(data, indent=1) + '\n')


def plot_sweep(path: Path, grid: dict[str, list[Any]], schemes: list[str],
               rows: list[dict[str, Any]]) -> None:
    """sweep.png: served bits against the first key; gain over each benchmark beside it.

    One curve per scheme and per combination of the other keys' values; points whose plan
    is infeasible (best value found, demand not met) are crossed out.
    """
    import matplotlib
    matplotlib.use('Agg')
    from matplotlib.figure import Figure

    from uavbc_ros.core.config import SCHEMA

    keys = list(grid)
    first = keys[0]
    xs = grid[first]
    numeric = all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in xs)
    position = {v if not isinstance(v, list) else json.dumps(v): (v if numeric else i)
                for i, v in enumerate(xs)}
    ref = reference_scheme(schemes)
    others = [s for s in schemes if s != ref]
    fig = Figure(figsize=(11.0, 4.2) if others else (6.0, 4.2))
    axes = fig.subplots(1, 2 if others else 1, squeeze=False)[0]
    rest = list(itertools.product(*(grid[k] for k in keys[1:])))
    markers = 'osD^v<>ph*'
    infeasible_seen = False
    for j, scheme in enumerate(schemes):
        label_s = getattr(SCHEMES.get(scheme), 'label', '') or scheme
        for combo in rest:
            pick = [r for r in rows if r['scheme'] == scheme
                    and all(r[k] == v for k, v in zip(keys[1:], combo))]
            suffix = ''.join(', {}={}'.format(k.split('.')[-1], v)
                             for k, v in zip(keys[1:], combo))
            x = [position[r[first] if not isinstance(r[first], list) else
                          json.dumps(r[first])] for r in pick]
            served = [r['served_bits'] / 1e6 for r in pick]
            bad = [i for i, r in enumerate(pick) if not r['feasible']]
            axes[0].plot(x, served, marker=markers[j % len(markers)],
                         label=label_s + suffix)
            axes[0].plot([x[i] for i in bad], [served[i] for i in bad], 'kx', markersize=9,
                         label='_infeasible')
            if scheme != ref:
                gains = [math.nan if r['gain_percent'] is None else r['gain_percent']
                         for r in pick]
                axes[1].plot(x, gains, marker=markers[j % len(markers)],
                             label='over ' + label_s + suffix)
                axes[1].plot([x[i] for i in bad], [gains[i] for i in bad], 'kx',
                             markersize=9, label='_infeasible')
            infeasible_seen = infeasible_seen or bool(bad)
    unit = SCHEMA[first].unit
    xlabel = first + (' [{}]'.format(unit) if unit else '')
    if infeasible_seen:
        axes[0].plot([], [], 'kx', label='infeasible (demand not met)')
    axes[0].set_ylabel('served bits [Mbit]')
    axes[0].set_title('served bits (delivered + cached)')
    if others:
        axes[1].set_ylabel('gain of {} [%]'.format(ref))
        axes[1].set_title('gain of {} over each benchmark'.format(ref))
        axes[1].axhline(0.0, color='0.6', linewidth=0.8)
    for ax in axes:
        ax.set_xlabel(xlabel)
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize='small')
        if not numeric:
            ax.set_xticks(range(len(xs)))
            ax.set_xticklabels([str(v) for v in xs])
    fig.tight_layout()
    fig.savefig(path, dpi=110)
