"""Registry of planning schemes: the proposed BCD and the benchmarks of Table II.

A scheme says what the planner may change: :attr:`Scheme.scenario` transforms the scenario
before planning (``no-cache``: sigma = 0), :attr:`Scheme.fixed_tau` keeps tau_n = 0.5 in
every slot (``fixed-tau``), and :attr:`Scheme.trajectory` fixes the path so that only tau
and eta are optimised on it (``fixed-trajectory``).  The planner reads the registry, so a
new benchmark is one :func:`register_scheme` call and no edit of the planner::

    from uavbc_ros.core.schemes import register_scheme, Scheme
    from uavbc_ros.core.model import straight_line

    register_scheme(Scheme('straight-line', 'tau and eta optimised on the straight line',
                           trajectory=straight_line))

Registered names are accepted by :func:`uavbc_ros.plan_mission`, ``uavbc plan --scheme``
and ``uavbc sweep --scheme`` (of a process that registered them first).  This module only
imports the standard library, so the command line can list the names without loading the
solvers.
"""

from __future__ import annotations

import dataclasses
from typing import Any, Callable


@dataclasses.dataclass(frozen=True)
class Scheme:
    """One planning scheme.

    ``scenario``: Scenario -> Scenario applied before planning (None: unchanged).
    ``fixed_tau``: tau_n = 0.5 in every slot instead of the tau step.  ``trajectory``:
    Scenario -> positions of shape (N + 1, 2) from q_I to q_F, flown as given (None: the
    trajectory is optimised by the BCD); a trajectory function with a ``fixed_path`` keyword
    receives ``benchmark.fixed_path``.  ``label`` is the short name used in plots.
    """

    name: str
    description: str
    scenario: Callable[[Any], Any] | None = None
    fixed_tau: bool = False
    trajectory: Callable[[Any], Any] | None = None
    label: str = ''


def _no_cache(sc):
    """Scenario without caching: sigma = 0 (LNC / NLNC of Table II)."""
    return sc.replace(sigma=0.0, cache_credit_bits=None)


def _midpoint_path(sc, fixed_path: str = 'vmax_hover'):
    """q_I -> source-destination midpoint -> q_F (LFTra / NLFTra).

    ``fixed_path`` is ``benchmark.fixed_path`` (:func:`.model.fixed_trajectory`):
    ``vmax_hover`` flies at V_max and hovers at the midpoint, ``evenly_spaced`` spaces the
    points evenly on both legs.
    """
    from ..model import fixed_trajectory
    return fixed_trajectory(sc, fixed_path)


#: name -> Scheme, in registration order.  ``planner.SCHEMES`` is this same mapping.
SCHEMES: dict[str, Scheme] = {}


def register_scheme(scheme: Scheme, replace: bool = False) -> Scheme:
    """Add ``scheme`` to the registry and return it.

    Raises ValueError for an empty name, or a name already registered unless ``replace``.
    """
    if not isinstance(scheme, Scheme) or not scheme.name or scheme.name != scheme.name.strip():
        raise ValueError('a scheme needs a non-empty name without surrounding spaces')
    if scheme.name in SCHEMES and not replace:
        raise ValueError('scheme {!r} is already registered'.format(scheme.name))
    SCHEMES[scheme.name] = scheme
    return scheme


def unregister_scheme(name: str) -> None:
    """Remove a registered scheme (the four built-in ones cannot be removed)."""
    if name in BUILTIN:
        raise ValueError('scheme {!r} is built in'.format(name))
    SCHEMES.pop(name, None)


def get_scheme(name: str) -> Scheme:
    """Return the registered scheme ``name``; ValueError naming the registered ones if none."""
    try:
        return SCHEMES[name]
    except (KeyError, TypeError):
        raise ValueError('scheme must be one of {}, got {!r}'.format(
            ', '.join(SCHEMES), name)) from None


def scheme_names() -> tuple[str, ...]:
    """Names of every registered scheme, in registration order."""
    return tuple(SCHEMES)


for _scheme in (
        Scheme('proposed', 'BCD over trajectory, tau and eta (Algorithm 1 / 2)',
               label='proposed'),
        Scheme('no-cache', 'no caching, sigma = 0 (LNC / NLNC)', scenario=_no_cache,
               label='no cache'),
        Scheme('fixed-tau', 'tau_n = 0.5, trajectory and eta optimised (LFTau / NLFTau)',
               fixed_tau=True, label='fixed tau'),
        Scheme('fixed-trajectory', 'start -> source-destination midpoint -> end '
               '(benchmark.fixed_path), tau and eta optimised (LFTra / NLFTra)',
               trajectory=_midpoint_path,
               label='fixed trajectory')):
    register_scheme(_scheme)
#: The built-in schemes (Table II of the paper).
BUILTIN = tuple(SCHEMES)
