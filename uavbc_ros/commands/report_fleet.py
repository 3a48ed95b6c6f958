"""``uavbc report BAG --out DIR`` for a bag of several UB namespaces (a fleet mission).

Every UB is reported as ``uavbc report --namespace ub<k>`` would (its summary in
``summary.json`` under ``fleet.ubs``, its four plots in ``DIR/ub<k>/``), and the fleet is
drawn together in ``DIR/fleet_trajectory.png`` and ``DIR/fleet_schedule.png``
(:mod:`uavbc_ros.analysis.fleet`).  The summary's ``planned_bits`` and ``delivered_bits``
are the fleet's sums; ``fleet`` adds ``size``, ``namespaces``, ``max_tau_sum`` (time
sharing of the final schedules) and ``min_separation_flown_m``.  UB k's model is the
configuration with UB k's q_I, q_F and cache share (``fleet.*`` of the configuration when
it has K UBs, else the end points of UB k's final plan).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

import numpy as np

from ..analysis.bag import BagError
from ..analysis.fleet import (closest_flown_m, plot_fleet_schedule, plot_fleet_trajectory,
                              pose_track)
from ..analysis.mission import (config_from_bag, format_table, load_mission, MissionData,
                                planned_curves, scenario_for, summarize)
from ..commands.common import collected_warnings
from ..core.config import Config, ConfigError, load_config
from ..core.fleet.scenario import FleetScenario


def ub_config(cfg: Config, k: int, size: int, data: MissionData) -> Config:
    """Return the single-UB configuration of UB k (module docstring)."""
    changes: dict[str, Any] = {'fleet.size': 1, 'fleet.start_xy_m': [], 'fleet.end_xy_m': [],
                               'fleet.cache_sigma': []}
    ub = None
    if int(cfg.fleet.size) == size:
        try:
            ub = FleetScenario.from_config(cfg).ubs[k]
        except ConfigError:
            ub = None
    if ub is not None:
        changes.update({'scenario.start_xy_m': [float(v) for v in ub.start_xy_m],
                        'scenario.end_xy_m': [float(v) for v in ub.end_xy_m],
                        'cache.sigma': float(ub.sigma)})
    elif data.final_plan is not None:
        xyz = data.final_plan.xyz_m
        changes.update({'scenario.start_xy_m': [float(v) for v in xyz[0, :2]],
                        'scenario.end_xy_m': [float(v) for v in xyz[-1, :2]]})
    return cfg.updated(changes)


def run_fleet(args: argparse.Namespace, namespaces: list[str], error) -> int:
    """Report every namespace of the bag and the fleet; returns the exit status."""
    try:
        datas = [load_mission(args.bag, ns or '/') for ns in namespaces]
    except BagError as err:
        return error(str(err))
    try:
        if args.config is not None or args.set:
            cfg = load_config(args.config, args.set)
            source = 'command line ({})'.format(args.config or '--set on defaults')
        else:
            cfg = config_from_bag(datas[0].info)
            source = 'bag custom_data'
            if cfg is None:
                cfg = load_config()
                source = 'defaults (config/default.yaml)'
        cfgs = [ub_config(cfg, k, len(datas), d) for k, d in enumerate(datas)]
    except (ConfigError, BagError) as err:
        return error(str(err))
    out = Path(args.out)
    with collected_warnings() as numeric_warnings:
        ubs = [summarize(d, c, source) for d, c in zip(datas, cfgs)]
        scenarios = [scenario_for(d, c)[0] for d, c in zip(datas, cfgs)]
        try:
            out.mkdir(parents=True, exist_ok=True)
            plots = []
            if not args.no_plots:
                from ..analysis.plots import write_plots
                for data, sc, one in zip(datas, scenarios, ubs):
                    sub = out / (data.namespace.strip('/').replace('/', '_') or 'root')
                    paths = write_plots(data, sc, planned_curves(data, sc),
                                        scenario_for(data, cfgs[0])[1], sub)
                    one['plots'] = [str(p.relative_to(out)) for p in paths]
                plots = [plot_fleet_trajectory(datas, scenarios, out / 'fleet_trajectory.png'),
                         plot_fleet_schedule(datas, out / 'fleet_schedule.png',
                                             eta_max=scenarios[0].eta_max)]
        except OSError as err:
            return error('cannot write to {}: {}'.format(out, err.strerror or err))
    summary = fleet_summary(datas, ubs)
    summary['config_source'] = source
    summary['plots'] = [p.name for p in plots]
    summary['warnings'] = [w for one in ubs for w in one.get('warnings', [])] + \
        list(numeric_warnings)
    try:
        (out / 'summary.json').write_text(json.dumps(summary, indent=2) + '\n')
    except OSError as err:
        return error('cannot write to {}: {}'.format(out, err.strerror or err))
    for one in ubs:
        print(format_table(one))
    print('fleet of {} UBs: planned {} bit, delivered {} bit, closest flown {} m, max sum '
          'tau {}'.format(len(ubs), _num(summary['planned_bits']),
                          _num(summary['delivered_bits']),
                          _num(summary['fleet']['min_separation_flown_m']),
                          _num(summary['fleet']['max_tau_sum'])))
    print('wrote {}'.format(out / 'summary.json'))
    return 0


def _num(value: Any) -> str:
    return '{:.6g}'.format(value) if isinstance(value, (int, float)) else 'n/a'


def fleet_summary(datas: list[MissionData], ubs: list[dict[str, Any]]) -> dict[str, Any]:
    """Return the fleet summary: sums over the UBs, time sharing, closest approach flown."""
    def total(key: str):
        values = [u.get(key) for u in ubs]
        return float(sum(values)) if all(isinstance(v, (int, float)) for v in values) \
            else None
    taus = [np.asarray(d.final_schedule.tau, dtype=float) for d in datas
            if d.final_schedule is not None]
    max_tau_sum = float(np.max(np.sum(taus, axis=0))) \
        if len(taus) == len(datas) and len({t.shape for t in taus}) == 1 else None
    fleet = {'size': len(datas), 'namespaces': [d.namespace for d in datas],
             'planned_bits': total('planned_bits'), 'delivered_bits': total('delivered_bits'),
             'max_tau_sum': max_tau_sum,
             'min_separation_flown_m': closest_flown_m([pose_track(d) for d in datas]),
             'ubs': ubs}
    return {'bag': str(datas[0].bag), 'namespace': None,
            'planned_bits': fleet['planned_bits'], 'delivered_bits': fleet['delivered_bits'],
            'fleet': fleet}
