"""uavbc_ros: planner and node set for a cache-assisted UAV backscatter relay (UB).

The Python API (docs/python_api.md)::

    from uavbc_ros import load_config, plan_mission, evaluate_plan, PlanResult, plot_plan

Its names are loaded on first use (module ``__getattr__``), so ``import uavbc_ros`` stays
cheap: the solver stack is imported by the first ``plan_mission``, matplotlib by the first
``plot_plan``.
"""

from __future__ import annotations

import importlib
from typing import Any

__version__ = '0.1.0'

#: public name -> module that defines it.
_API = {
    'load_config': 'uavbc_ros.core.config',
    'Config': 'uavbc_ros.core.config',
    'ConfigError': 'uavbc_ros.core.config',
    'plan_mission': 'uavbc_ros.core.planning.planner',
    'Planner': 'uavbc_ros.core.planning.planner',
    'CancelToken': 'uavbc_ros.core.planning.cancel',
    'PlanResult': 'uavbc_ros.core.planning.result',
    'PlanStatus': 'uavbc_ros.core.planning.result',
    'Scenario': 'uavbc_ros.core.model',
    'Scheme': 'uavbc_ros.core.planning.schemes',
    'register_scheme': 'uavbc_ros.core.planning.schemes',
    'SCHEMES': 'uavbc_ros.core.planning.schemes',
    'evaluate_plan': 'uavbc_ros.api',
    'plot_plan': 'uavbc_ros.api',
}

__all__ = ['__version__'] + sorted(_API)


def __getattr__(name: str) -> Any:
    """Load a public name from its module on first access (PEP 562)."""
    module = _API.get(name)
    if module is None:
        raise AttributeError('module {!r} has no attribute {!r}'.format(__name__, name))
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    """List the module attributes, including the lazily loaded API."""
    return sorted(set(globals()) | set(_API))
