"""The former flat module paths of ``uavbc_ros.core`` still import, as the same modules.

The core is split into subpackages (model, planning, solvers, execution, reference;
docs/design.md, "Layering").  Every module path of the flat layout keeps working: it is
the module of the new path itself, so an attribute set through one (``monkeypatch``, a
plugin) is seen through the other, and importing ``uavbc_ros.core`` loads no submodule.
"""

import importlib
import json
import subprocess
import sys

from package_info import REPO_ROOT
import pytest

#: Every module of the flat layout -> its path now (written out, so that a lost alias fails).
FORMER = {
    'acceleration': 'model.acceleration', 'channel': 'model.channel',
    'kinematics': 'model.kinematics', 'model': 'model',
    'bcd_run': 'planning.bcd_run', 'cancel': 'planning.cancel', 'eta_step': 'planning.eta_step',
    'joint_step': 'planning.joint_step', 'planner': 'planning.planner',
    'replanning': 'planning.replanning', 'result': 'planning.result',
    'schemes': 'planning.schemes', 'starts': 'planning.starts', 'tau_step': 'planning.tau_step',
    'trajectory_step': 'planning.trajectory_step',
    'candidate': 'solvers.candidate', 'conic': 'solvers.conic', 'slot_ipm': 'solvers.slot_ipm',
    'energy_buffer': 'execution.energy_buffer',
    'executor_schedule': 'execution.executor_schedule', 'frames': 'execution.frames',
    'pose_gate': 'execution.pose_gate', 'stamped': 'execution.stamped',
    'vehicle_profiles': 'execution.vehicle_profiles',
    'cvxpy_steps': 'reference.cvxpy_steps', 'reference_ipopt': 'reference.reference_ipopt',
    'config': 'config', 'errors': 'errors', 'evaluate': 'evaluate',
}


@pytest.mark.parametrize('old', sorted(FORMER))
def test_former_path_is_the_new_module(old):
    """``uavbc_ros.core.<old>`` imports and is the module of its new path."""
    if old == 'reference_ipopt':
        pytest.importorskip('casadi')
    new = importlib.import_module('uavbc_ros.core.' + FORMER[old])
    former = importlib.import_module('uavbc_ros.core.' + old)
    assert former is new
    assert former.__name__ == former.__spec__.name == 'uavbc_ros.core.' + FORMER[old]
    core = importlib.import_module('uavbc_ros.core')
    assert getattr(core, old) is new    # ``from uavbc_ros.core import <old>``


def test_former_names_and_attributes(monkeypatch):
    """``from`` imports through the former paths, and attributes set through them."""
    from uavbc_ros.core.model import Scenario
    from uavbc_ros.core.planner import Planner
    from uavbc_ros.core.planning import planner
    assert planner.Planner is Planner
    assert Scenario.__module__ == 'uavbc_ros.core.model'
    monkeypatch.setattr('uavbc_ros.core.bcd_run.scenario_parameters', None)
    from uavbc_ros.core.planning import bcd_run
    assert bcd_run.scenario_parameters is None


def test_unknown_former_name_still_fails():
    """A name that never was a core module is not invented by the alias finder."""
    with pytest.raises(ModuleNotFoundError):
        importlib.import_module('uavbc_ros.core.no_such_module')


def test_core_import_is_cheap():
    """``import uavbc_ros.core`` (and one former path) loads only what it needs."""
    code = ('import json, sys; import uavbc_ros.core; a = sorted(sys.modules); '
            'import uavbc_ros.core.schemes; '
            "print(json.dumps([[m for m in a if m.startswith('uavbc_ros')], "
            "sorted(m for m in sys.modules if m.startswith('uavbc_ros')), "
            "'numpy' in sys.modules]))")
    proc = subprocess.run([sys.executable, '-c', code], cwd=REPO_ROOT, capture_output=True,
                          text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    bare, schemes, numpy = json.loads(proc.stdout)
    assert bare == ['uavbc_ros', 'uavbc_ros.core']
    assert schemes == ['uavbc_ros', 'uavbc_ros.core', 'uavbc_ros.core.planning',
                       'uavbc_ros.core.planning.schemes', 'uavbc_ros.core.schemes']
    assert not numpy    # the command line lists the schemes without numpy


def test_no_module_left_at_a_former_path():
    """No file sits at a former path: the alias would hide it (or it the alias)."""
    from uavbc_ros.core import MOVED
    core = REPO_ROOT / 'uavbc_ros' / 'core'
    assert sorted(MOVED) == sorted(name for name in FORMER if FORMER[name] != name)
    left = sorted(p.name for p in core.iterdir() if p.suffix in ('.py', '.c', '.h')
                  and (p.stem in MOVED or p.stem in ('_slot_ipm', '_plan_candidate',
                                                     'plan_candidate')))
    assert left == []
