"""Numerical core of uavbc_ros: model, plan evaluation and the BCD planner.

This package never imports rclpy, so that it can be used (and tested) with no ROS
installation at all.  The ROS nodes in :mod:`uavbc_ros.nodes` are thin adapters around it.

Layout (docs/design.md, "Layering"):

* :mod:`.config` (the configuration schema), :mod:`.errors` (every exception of the core)
  and :mod:`.evaluate` (the judge of the true constraints) at the top;
* :mod:`.model`: the scenario and the formulas of the paper, the simulated channel, the
  kinematic vehicle and the acceleration limit;
* :mod:`.planning`: the planner, its BCD runs, starts and steps, and replanning;
* :mod:`.solvers`: the compiled step solver and line search, and the Clarabel programs;
* :mod:`.execution`: what the execution nodes compute (schedule, energy buffer, stamped
  samples, pose gate, autopilot profiles and frames);
* :mod:`.reference`: the cross-checks (IPOPT, cvxpy).
* :mod:`.fleet`: K UBs planned jointly (docs/model.md, "Fleets").

Every module of the former flat layout keeps its import path: ``uavbc_ros.core.planner``
is the module ``uavbc_ros.core.planning.planner`` itself (same object, so attributes set
on one are seen through the other).  :data:`MOVED` lists them; a finder on ``sys.meta_path``
imports the new module when the old name is first imported, so importing this package
loads nothing more.
"""

import importlib
import importlib.machinery
import sys

#: Former module names under ``uavbc_ros.core`` -> the subpackage that holds them now.
MOVED = {
    'acceleration': 'model', 'channel': 'model', 'kinematics': 'model',
    'bcd_run': 'planning', 'cancel': 'planning', 'eta_step': 'planning',
    'joint_step': 'planning', 'planner': 'planning', 'replanning': 'planning',
    'result': 'planning', 'schemes': 'planning', 'starts': 'planning',
    'tau_step': 'planning', 'trajectory_step': 'planning',
    'candidate': 'solvers', 'conic': 'solvers', 'slot_ipm': 'solvers',
    'energy_buffer': 'execution', 'executor_schedule': 'execution', 'frames': 'execution',
    'pose_gate': 'execution', 'stamped': 'execution', 'vehicle_profiles': 'execution',
    'cvxpy_steps': 'reference', 'reference_ipopt': 'reference',
}


def moved_name(old: str) -> str:
    """Return the module name that ``old`` (``uavbc_ros.core.X``, former layout) now has."""
    return '{}.{}.{}'.format(__name__, MOVED[old.rsplit('.', 1)[1]], old.rsplit('.', 1)[1])


class _Alias:
    """Load a former name as the module of its new name (the same object).

    A loader by protocol: importlib.abc is not imported, it costs tens of ms at start-up.
    """

    def create_module(self, spec):
        module = importlib.import_module(moved_name(spec.name))
        self._spec = module.__spec__    # the import system sets __spec__ to the alias's
        return module

    def exec_module(self, module):
        module.__spec__ = self._spec    # executed already, under its new name


class _MovedFinder:
    """Find ``uavbc_ros.core.X`` for every X of :data:`MOVED`."""

    def find_spec(self, fullname, path=None, target=None):
        parent, _, child = fullname.rpartition('.')
        if parent != __name__ or child not in MOVED:
            return None
        return importlib.machinery.ModuleSpec(fullname, _Alias())


if not any(isinstance(finder, _MovedFinder) for finder in sys.meta_path):
    sys.meta_path.append(_MovedFinder())
