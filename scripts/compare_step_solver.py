#!/usr/bin/env python3
"""Compare the compiled solver of this tree with that of another revision, in one run.

Builds both libraries with setup.py's compiler flags into a temporary directory (each next
to its own copy of the ``uavbc_ros`` package: the other revision's from ``git archive``,
this tree's as it is on disk), and prints

* the compile time of each C source, per revision (CPU and wall seconds of the compiler);
* the default plan's solve time (``solve_time_s`` of ``plan_mission`` as ``uavbc bench``
  measures it: one building call, then ``--repeats`` calls) and the process CPU time of
  each call (all threads; less sensitive to the load of a shared machine), the two
  revisions alternating in ``--rounds`` child processes each so that a change of machine
  load hits both;
* the step programs of two default plans (LEH, NLEH) solved by both libraries in one
  process: how many solutions are bit-identical, and the CPU time of a pass over them;
* with ``--plans``, the largest relative difference of the plans (objective, q, tau and
  eta) over the 33 reference scenarios of test/test_bcd_vs_ipopt.py, and how many are
  bit-identical.

Usage: ``python scripts/compare_step_solver.py [--ref main] [--plans]``.  Exit status 0,
1 when a build or a child failed, 2 for invalid arguments.
"""

from __future__ import annotations

import argparse
import io
import json
import os
from pathlib import Path
import shutil
import statistics
import subprocess
import sys
import tarfile
import tempfile

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / 'test'))

from c_build import build_library  # noqa: E402  (test/c_build.py)

# The child runs in both revisions: the module paths of the flat core, which both have.
CHILD = r"""
import json, sys, time
import numpy as np
from uavbc_ros.core import slot_ipm
from uavbc_ros.core.config import Config
from uavbc_ros.core.planner import plan_mission, Planner
task, arg = sys.argv[1], sys.argv[2]
assert slot_ipm.available(), 'library not loaded'
if task == 'solver':
    # the step programs of two default plans (LEH, NLEH), solved by both libraries here
    import copy, importlib, importlib.util, pathlib
    # the other revision's slot_ipm.py, as a module of its package (relative imports) under
    # another top-level name: ref_uavbc_ros.core.slot_ipm, or .core.solvers.slot_ipm
    path = pathlib.Path(arg).resolve()
    top = next(p for p in path.parents if p.name == 'uavbc_ros')
    spec = importlib.util.spec_from_file_location('ref_uavbc_ros', top / '__init__.py',
                                                  submodule_search_locations=[str(top)])
    sys.modules['ref_uavbc_ros'] = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(sys.modules['ref_uavbc_ros'])
    ref = importlib.import_module('.'.join(('ref_uavbc_ros',)
                                           + path.relative_to(top).with_suffix('').parts))
    assert ref.available(), 'reference library not loaded'
    progs, real = [], slot_ipm.solve

    def recording(prob, max_iterations=None, verbose=False, warm=None):
        progs.append(copy.deepcopy(prob))
        return real(prob, max_iterations, verbose, warm)
    slot_ipm.solve = recording
    for flat in ({}, {'harvest.model': 'nonlinear'}):
        plan_mission(Config.from_flat(flat), planner=Planner())
    slot_ipm.solve = real

    def solve_all(mod):
        out = []
        for p in progs:
            if mod is ref:
                p = ref.SlotQcqp(**{f: getattr(p, f) for f in p.__dataclass_fields__})
            try:
                out.append(mod.solve(p)[0])
            except Exception as err:   # a failed solve is compared as its message
                out.append(type(err).__name__)
        return out
    same = sum(np.array_equal(a, b) if isinstance(a, np.ndarray) else a == b
               for a, b in zip(solve_all(ref), solve_all(slot_ipm)))
    cpu = {'ref': [], 'tree': []}
    for _ in range(int(sys.argv[3])):
        for name, mod in (('ref', ref), ('tree', slot_ipm)):
            start = time.process_time()
            solve_all(mod)
            cpu[name].append(time.process_time() - start)
    print(json.dumps({'programs': len(progs), 'bit_identical': int(same), 'cpu': cpu}))
elif task == 'time':
    cfg = Config.from_flat({})
    planner = Planner()
    plan_mission(cfg, planner=planner)
    times = []
    for _ in range(int(arg)):
        cpu = time.process_time()
        wall = plan_mission(cfg, planner=planner).solve_time_s
        times.append((wall, time.process_time() - cpu))
    print(json.dumps(times))
else:
    import importlib, importlib.abc, importlib.machinery, importlib.util, types
    if importlib.util.find_spec('uavbc_ros.core.planning') is None:
        # a revision before the core's subpackages: the test module's imports of
        # uavbc_ros.core.planning.planner etc. are given the flat modules
        class Flat(importlib.abc.MetaPathFinder, importlib.abc.Loader):
            SUBS = ('planning', 'solvers', 'execution', 'reference')

            def find_spec(self, name, path=None, target=None):
                parts = name.split('.')
                if parts[:2] == ['uavbc_ros', 'core'] and parts[2:3] in ([s] for s in self.SUBS):
                    return importlib.machinery.ModuleSpec(name, self, is_package=len(parts) == 3)
                return None

            def create_module(self, spec):
                parts = spec.name.split('.')
                if len(parts) == 3:
                    return types.ModuleType(spec.name)
                return importlib.import_module('uavbc_ros.core.' + parts[3])

            def exec_module(self, module):
                pass
        sys.meta_path.append(Flat())
    sys.path.insert(0, sys.argv[3])
    from test_bcd_vs_ipopt import CASES
    out = {}
    for name, flat in CASES.items():
        plan = plan_mission(Config.from_flat(flat), planner=Planner())
        out[name + '/q'] = plan.q_xy_m
        out[name + '/tau'] = plan.tau
        out[name + '/eta'] = plan.eta
        out[name + '/objective'] = np.array([plan.objective_bits])
    np.savez(arg, **out)
    print(json.dumps(len(CASES)))
"""


def _export_ref(ref: str, dest: Path) -> None:
    data = subprocess.run(['git', '-C', str(REPO), 'archive', '--format=tar', ref,
                           'uavbc_ros', 'setup.py'], check=True, capture_output=True).stdout
    with tarfile.open(fileobj=io.BytesIO(data)) as tar:
        tar.extractall(dest, filter='data')


def _export_tree(dest: Path) -> None:
    shutil.copytree(REPO / 'uavbc_ros', dest / 'uavbc_ros',
                    ignore=shutil.ignore_patterns('*.so', '__pycache__', '*.o'))
    shutil.copy2(REPO / 'setup.py', dest / 'setup.py')


def _solver_dir(root: Path) -> Path:
    """Return the directory of slot_ipm.py in ``root`` (core/ before the subpackages)."""
    core = root / 'uavbc_ros' / 'core'
    return core / 'solvers' if (core / 'solvers' / 'slot_ipm.py').is_file() else core


def _child(root: Path, *args: str) -> object:
    env = dict(os.environ, PYTHONPATH=str(root), PYTHONDONTWRITEBYTECODE='1')
    out = subprocess.run([sys.executable, '-c', CHILD, *args], cwd=root, env=env,
                         check=True, capture_output=True, text=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def _relative(a, b) -> float:
    import numpy as np
    scale = max(float(np.max(np.abs(a))), 1e-300)
    return float(np.max(np.abs(a - b))) / scale


def compare_plans(old_npz: Path, new_npz: Path) -> dict:
    """Largest relative difference per quantity and the bit-identical scenario count."""
    import numpy as np
    old, new = np.load(old_npz), np.load(new_npz)
    names = sorted({key.split('/')[0] for key in old.files})
    worst = {'objective': 0.0, 'q': 0.0, 'tau': 0.0, 'eta': 0.0}
    identical = 0
    for name in names:
        same = True
        for part in worst:
            a, b = old[name + '/' + part], new[name + '/' + part]
            worst[part] = max(worst[part], _relative(a, b))
            same = same and np.array_equal(a, b)
        identical += same
    return {'scenarios': len(names), 'bit_identical': identical, 'max_relative': worst}


def main(argv=None) -> int:
    """Build, time and compare; print the figures."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--ref', default='main', help='the other revision (default main)')
    parser.add_argument('--repeats', type=int, default=5, help='plans per child (default 5)')
    parser.add_argument('--rounds', type=int, default=3,
                        help='child processes per revision, alternating (default 3)')
    parser.add_argument('--plans', action='store_true',
                        help='also compare the plans of the 33 reference scenarios')
    args = parser.parse_args(argv)
    if args.repeats < 1 or args.rounds < 1:
        print('compare_step_solver: --repeats and --rounds must be >= 1', file=sys.stderr)
        return 2
    with tempfile.TemporaryDirectory(prefix='uavbc-compare-') as tmp:
        roots = {args.ref: Path(tmp) / 'ref', 'this tree': Path(tmp) / 'tree'}
        try:
            _export_ref(args.ref, roots[args.ref])
            _export_tree(roots['this tree'])
            for label, root in roots.items():
                _, seconds = build_library(_solver_dir(root), root)
                for src, (wall, cpu) in seconds.items():
                    print('compile {:<12} {:<34} {:7.1f} s CPU {:7.1f} s wall'.format(
                        label, src, cpu, wall), flush=True)
            times = {label: [] for label in roots}
            for _ in range(args.rounds):
                for label, root in roots.items():
                    times[label] += _child(root, 'time', str(args.repeats))
            medians = {}
            for label in roots:
                wall = [t[0] for t in times[label]]
                cpu = [t[1] for t in times[label]]
                medians[label] = (statistics.median(wall), statistics.median(cpu))
                print('default plan {:<12} median {:.4f} s (min {:.4f}), CPU median {:.4f} s '
                      '(min {:.4f}), {} plans'.format(label, medians[label][0], min(wall),
                                                      medians[label][1], min(cpu), len(wall)),
                      flush=True)
            print('plan time ratio this tree / {}: {:.3f} (CPU {:.3f})'.format(
                args.ref, medians['this tree'][0] / medians[args.ref][0],
                medians['this tree'][1] / medians[args.ref][1]), flush=True)
            result = _child(roots['this tree'], 'solver',
                            str(_solver_dir(roots[args.ref]) / 'slot_ipm.py'),
                            str(args.repeats))
            ref_cpu = statistics.median(result['cpu']['ref'])
            tree_cpu = statistics.median(result['cpu']['tree'])
            print('step programs of two default plans: {} of {} solutions bit-identical; '
                  'CPU per pass median {} {:.4f} s, this tree {:.4f} s, ratio {:.3f}'.format(
                      result['bit_identical'], result['programs'], args.ref, ref_cpu,
                      tree_cpu, tree_cpu / ref_cpu), flush=True)
            if args.plans:
                files = {label: Path(tmp) / (root.name + '.npz') for label, root in roots.items()}
                for label, root in roots.items():
                    _child(root, 'plans', str(files[label]), str(REPO / 'test'))
                result = compare_plans(files[args.ref], files['this tree'])
                print('plans: {scenarios} scenarios, {bit_identical} bit-identical; largest '
                      'relative difference {max_relative}'.format(**result))
        except subprocess.CalledProcessError as err:
            print('compare_step_solver: {} failed:\n{}'.format(
                ' '.join(map(str, err.cmd[:3])), err.stderr), file=sys.stderr)
            return 1
    return 0


if __name__ == '__main__':
    sys.exit(main())
