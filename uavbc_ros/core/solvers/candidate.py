"""Exact tau and eta steps and the true-constraint check of one candidate path, compiled.

The planner's line search (and its transit-slot snapping) evaluates every candidate
trajectory q the same way: the exact tau step (P1^tau / P2^tau, eqs. 19-22, by the
polymatroid greedy of :func:`.tau_step.tau_greedy`), the exact eta step (P1^eta, eqs.
33-35, :func:`.eta_step.eta_exact`), one or two rounds as :meth:`.planner.Planner.polish`
decides, then :func:`.evaluate.evaluate_plan`.  ``_plan_candidate.c`` does all of it in one
call with the operations of that Python code (test_candidate.py holds it against them with
tolerances), about 60 instead of 250 microseconds per candidate at N = 200.  Its API is
``plan_candidate.h``; the scenario parameters are one named array whose layout is
defined once, in :mod:`.physics.kernel_layout` (the header's part is generated from it,
and the names the library reports are checked against it).

It covers the planner's default case only: (P1:b) implied (:func:`.trajectory_step.
caching_implied`), ``solver.tau_method`` and ``solver.eta_method`` both ``exact``, tau
free (not the fixed-tau benchmark), a harvest model the kernel implements (one whose
:class:`.physics.HarvestModel` has a ``kernel_code``, :data:`KERNEL_HARVEST_MODELS`).
:func:`scenario_parameters` returns None otherwise (with a RuntimeWarning naming a harvest
model the kernel lacks), and :func:`evaluate_candidate` returns None when the compiled
greedy's tau breaks (P1:b) (the LP is then needed); the caller then runs the Python code.
"""

from __future__ import annotations

import warnings

import numpy as np

from . import slot_ipm
from ..errors import CandidateKernelError  # noqa: F401  (defined there, re-exported)
from ..evaluate import plan_verdicts, PlanEvaluation, PlanNumbers
from ..model import Scenario
from ..model.acceleration import excess_m
from ..physics import kernel_layout
from ..planning.trajectory_step import caching_implied

#: Harvest models (``harvest.model``) the kernel implements, and their codes there
#: (PLAN_CANDIDATE_HARVEST_* of plan_candidate.h): linear eq. 7a, sigmoid eq. 7b.  Each is
#: a HarvestModel with a kernel_code (physics/harvest.py); this is a snapshot at import.
KERNEL_HARVEST_MODELS = kernel_layout.kernel_models()
#: Return codes of plan_candidate (plan_candidate.h).
_OK, _DECLINED, _NO_MEMORY, _BAD_PARAMETERS = 0, 1, 2, 3


def _parameter_values(sc: Scenario) -> dict[str, float]:
    """Return the scalars the kernel may read, by name (physics/kernel_layout.py)."""
    return kernel_layout.parameter_values(sc)


def kernel_parameters(sc: Scenario, lib: slot_ipm.Library) -> np.ndarray:
    """Return the parameter array of ``lib``'s kernel for ``sc``, in its order.

    CandidateKernelError when the kernel's parameters are not those of
    :data:`.physics.kernel_layout.CANDIDATE_PARAMETERS` (a library of another revision).
    """
    try:
        return kernel_layout.parameter_array(sc, lib.candidate_parameters)
    except ValueError as err:
        raise CandidateKernelError('{}: {}'.format(lib.path, err)) from None


def scenario_parameters(sc: Scenario, tau_method: str = 'exact', eta_method: str = 'exact',
                        fixed_tau: bool = False) -> np.ndarray | None:
    """Return the scalars ``_plan_candidate.c`` reads (plan_candidate.h), or None.

    None when the compiled evaluation does not apply (see the module docstring); for a
    harvest model the kernel does not implement also a RuntimeWarning naming it, as the
    candidates then take the slower numpy path.
    """
    lib = slot_ipm.library()
    if (lib is None or fixed_tau or tau_method != 'exact' or eta_method != 'exact'
            or not caching_implied(sc)):
        return None
    supported = kernel_layout.kernel_models()
    if sc.harvest_model not in supported:
        warnings.warn('harvest.model {!r}: the compiled candidate kernel implements only {}; '
                      'line-search candidates are evaluated in numpy'
                      .format(sc.harvest_model, ', '.join(supported)),
                      RuntimeWarning, stacklevel=2)
        return None
    return kernel_parameters(sc, lib)


def _status(status: int, lib: slot_ipm.Library, params: np.ndarray | None = None) -> None:
    if status == _BAD_PARAMETERS:
        code = 'unknown'
        if params is not None and params.size == len(kernel_layout.PARAMETER_NAMES):
            code = params[kernel_layout.PARAMETER_NAMES.index('harvest_model')]
        models = {c: n for n, c in kernel_layout.kernel_models().items()}
        raise CandidateKernelError('{}: the candidate kernel refused its parameters (count {} '
                                   'of {}, or harvest model code {} ({}) that it does not '
                                   'implement)'.format(lib.path, getattr(params, 'size', '?'),
                                                       len(lib.candidate_parameters), code,
                                                       models.get(code, 'no model')))
    if status == _NO_MEMORY:
        raise MemoryError('the candidate kernel could not allocate its buffers')


def slot_terms(sc: Scenario, params: np.ndarray, q: np.ndarray
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Evaluate the kernel's own physics on ``q``: R_u (bit/s), P_h (W), d_su^a d_ud^a.

    As :func:`.model.uplink_rate_bps`, :func:`.model.harvest_power_w` and the path-loss
    product of :func:`.model.downlink_snr` (eq. 3, Lemma 1, eq. 7); for the tests.
    """
    lib = slot_ipm.library()
    q = slot_ipm._contiguous(q, np.float64)
    n1 = q.shape[0]
    if q.shape != (n1, 2):
        raise ValueError('q must have shape (n, 2); got {}'.format(q.shape))
    ru, ph, path = np.empty(n1), np.empty(n1), np.empty(n1)
    params = slot_ipm._contiguous(params, np.float64)
    _status(lib.slot_terms(n1, params.size, params.ctypes.data, q.ctypes.data,
                           ru.ctypes.data, ph.ctypes.data, path.ctypes.data), lib, params)
    return ru, ph, path


def evaluate_candidate(sc: Scenario, params: np.ndarray, q: np.ndarray, eta: np.ndarray
                       ) -> tuple[np.ndarray, np.ndarray, PlanEvaluation] | None:
    """Exact (tau, eta) on path ``q`` from the run's coefficients ``eta``, and their verdicts.

    Equal to ``Planner.polish`` followed by ``evaluate_plan(..., check_demand=False)``;
    None when the Python code must decide (see the module docstring).  ``params`` from
    :func:`scenario_parameters`; ``q`` shape (N + 1, 2), ``eta`` shape (N + 1,).
    """
    lib = slot_ipm.library()
    n1 = sc.num_slots + 1
    q = slot_ipm._contiguous(q, np.float64)
    eta = slot_ipm._contiguous(eta, np.float64)
    if q.shape != (n1, 2) or eta.shape != (n1,):
        raise ValueError('candidate shapes must be q ({0}, 2), eta ({0},); got {1}, {2}'
                         .format(n1, q.shape, eta.shape))
    tau_out = np.empty(n1)
    eta_out = np.empty(n1)
    out = np.empty(8)
    status = lib.candidate(n1, params.size, params.ctypes.data, q.ctypes.data,
                           eta.ctypes.data, tau_out.ctypes.data, eta_out.ctypes.data,
                           out.ctypes.data)
    if status == _DECLINED:
        return None
    _status(status, lib, params)
    numbers = PlanNumbers(*out.tolist())
    if sc.max_accel_mps2 > 0.0:      # the kernel has no acceleration term (D11): numpy
        numbers = numbers._replace(acceleration_m=excess_m(sc, q))
    return tau_out, eta_out, plan_verdicts(sc, numbers, False)
