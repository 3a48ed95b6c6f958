"""Structured interior-point solver for the SCA steps (compiled C, loaded with ctypes).

The trajectory step (P1.2^q / P2.2^q, :mod:`.trajectory_step`) and the joint step
(:mod:`.joint_step`) are convex QCQPs whose variables come in slots and whose constraints
couple at most two neighbouring slots (the speed limit, eq. 1, and the energy state of the
prefix sums, eqs. 52 / 63).  ``_slot_ipm.c`` solves exactly that class by a primal-dual
interior-point method whose Newton systems are factorised by a block recursion over the
slots (O(N) per iteration, no general sparse factorisation); docs/performance.md has the
measurements against Clarabel on the same programs.

The problem handed to :func:`solve` (arrays over slots n = 0..N, k variables per slot)::

    min   sum_n 1/2 x_n' P_n x_n + c_n' x_n
    s.t.  sum_{t<2} (qd_nit . x_n + qe_nit)^2 + qa_ni . x_n + qf_ni . x_{n-1} + qb_ni <= 0
                                                                            (active_ni)
          (x_{n+1}[0] - x_n[0])^2 + (x_{n+1}[1] - x_n[1])^2 <= step2     (step2 >= 0)
          ee_n . x_n + ef_n . x_{n-1} = eh_n                                (has_eq)
          x_n[i] fixed at x0_n[i] where fixed_ni

The library is built with the package (setup.py); when it is missing, :func:`available`
is False and the steps use Clarabel (:mod:`.conic`) instead.
"""

from __future__ import annotations

import ctypes
import dataclasses
import importlib.machinery
from pathlib import Path

import numpy as np

#: Iteration limit and tolerances (on the scaled programs of the step builders).
MAX_ITERATIONS = 80
TOL_FEAS = 1e-8
TOL_GAP = 1e-8
#: Complementarity s lam of a warm start (WarmStart): measured on the default plan, 1e-4 to
#: 1e-6 all took about 40 % fewer iterations than the cold start; 1e-3 and above more
#: often failed to converge (then retried cold), docs/performance.md item 29.
WARM_MU = 1e-4

_STATUS = {0: 'solved', 1: 'iteration limit', 2: 'numerical failure', 3: 'bad sizes',
           4: 'almost solved'}


def _load():
    here = Path(__file__).resolve().parent
    for suffix in importlib.machinery.EXTENSION_SUFFIXES:
        path = here / ('_slot_ipm' + suffix)
        if path.is_file():
            try:
                lib = ctypes.CDLL(str(path))
            except OSError:
                return None, None, None
            # raw pointers (c_void_p, from _pointer) rather than ndpointer argtypes: the
            # checks of ndpointer cost about 3 us per array, a few ms per default plan
            fn = lib.slot_qcqp_solve
            ptr = ctypes.c_void_p
            fn.argtypes = ([ctypes.c_int] * 6 + [ctypes.c_double] + [ptr] * 13
                           + [ctypes.c_int, ctypes.c_double, ctypes.c_double, ctypes.c_int, ptr]
                           + [ptr, ctypes.c_double, ptr])
            fn.restype = ctypes.c_int
            # the greedy takes microseconds: called with the GIL held (PyDLL), as releasing
            # it would hand the GIL to another planner thread for up to the switch interval
            greedy = ctypes.PyDLL(str(path)).tau_greedy_fill
            greedy.argtypes = [ctypes.c_int] + [ptr] * 5
            greedy.restype = None
            # one line-search candidate (_plan_candidate.c, tens of microseconds): GIL held;
            # a library built before it existed lacks it (numpy then evaluates candidates)
            try:
                candidate = ctypes.PyDLL(str(path)).plan_candidate
            except AttributeError:
                return fn, greedy, None
            candidate.argtypes = [ctypes.c_int] + [ptr] * 6
            candidate.restype = ctypes.c_int
            return fn, greedy, candidate
    return None, None, None


_SOLVE, _GREEDY, PLAN_CANDIDATE = _load()


def _contiguous(a: np.ndarray, dtype) -> np.ndarray:
    """Return ``a`` as a C-contiguous array of ``dtype`` (itself when it already is one).

    The caller keeps the result alive while the library reads its pointer.
    """
    if isinstance(a, np.ndarray) and a.dtype == dtype and a.flags.c_contiguous:
        return a
    return np.ascontiguousarray(a, dtype=dtype)


def available() -> bool:
    """Tell whether the compiled solver was built and loads."""
    return _SOLVE is not None


def describe_backend(backend: str) -> str:
    """One line on the step solver that ``solver.backend`` selects here, for reports."""
    if backend != 'slot_ipm':
        return backend
    if available():
        return 'slot_ipm (compiled, Clarabel as its fallback)'
    return ('slot_ipm requested, but uavbc_ros/core/_slot_ipm is not built (no C compiler '
            'at install time?): Clarabel, about 3x slower')


class WarmStart:
    """Multipliers kept from one solve to start the next similar one (one SCA run).

    The steps of consecutive BCD iterations of a run differ little, so the multipliers of
    the last solve are a good start for the next one (:data:`WARM_MU`).  One object per run
    and step kind, used by one thread at a time; a program of another size starts cold.
    ``solves`` / ``warm`` / ``retried`` count the solves, the warm-started ones and those
    whose warm start did not converge and were solved again from the cold start.
    """

    def __init__(self):
        self.lam: np.ndarray | None = None
        self.solves = self.warm = self.retried = 0


class SlotSolveError(RuntimeError):
    """The structured solver did not reach its tolerances (status in the message)."""


@dataclasses.dataclass
class SlotQcqp:
    """Data of one slot-structured QCQP (see the module docstring); shapes by slot."""

    P: np.ndarray          # (n1, k, k)
    c: np.ndarray          # (n1, k)
    qd: np.ndarray         # (n1, m, 2, k)
    qe: np.ndarray         # (n1, m, 2)
    qa: np.ndarray         # (n1, m, k)
    qb: np.ndarray         # (n1, m)
    qf: np.ndarray         # (n1, m, k): terms in the previous slot's x (row 0 unused)
    active: np.ndarray     # (n1, m) bool
    ee: np.ndarray         # (n1, k)
    ef: np.ndarray         # (n1, k)
    eh: np.ndarray         # (n1,)
    fixed: np.ndarray      # (n1, k) bool
    x0: np.ndarray         # (n1, k)
    step2: float = -1.0
    has_eq: bool = True

    @classmethod
    def empty(cls, n1: int, k: int, m: int) -> 'SlotQcqp':
        """All-zero data with every constraint inactive and nothing fixed."""
        z = np.zeros
        return cls(P=z((n1, k, k)), c=z((n1, k)), qd=z((n1, m, 2, k)), qe=z((n1, m, 2)),
                   qa=z((n1, m, k)), qb=z((n1, m)), qf=z((n1, m, k)),
                   active=np.zeros((n1, m), bool),
                   ee=z((n1, k)), ef=z((n1, k)), eh=z(n1), fixed=np.zeros((n1, k), bool),
                   x0=z((n1, k)))


def solve(prob: SlotQcqp, max_iterations: int | None = None, verbose: bool = False,
          warm: WarmStart | None = None) -> tuple[np.ndarray, dict]:
    """Solve ``prob``; returns (x of shape (n1, k), info) or raises SlotSolveError.

    ``max_iterations`` defaults to :data:`MAX_ITERATIONS`; ``verbose`` prints one line per
    iteration to stderr (residuals, step length and the constraint that limited it).
    Status ``almost solved``: the tight tolerances were not met but the best iterate meets
    1e-6 (relative residuals).  ``warm``: start from its multipliers when it has some of
    this program's size (a warm start that does not converge is retried cold), and keep
    the final ones in it.
    """
    if max_iterations is None:
        max_iterations = MAX_ITERATIONS
    if _SOLVE is None:
        raise SlotSolveError('the compiled solver _slot_ipm is not built')
    n1, k = prob.x0.shape
    m = prob.qb.shape[1]
    x = np.array(prob.x0, dtype=np.float64, order='C')
    info = np.zeros(6)
    ncon = n1 * m + (n1 - 1 if prob.step2 >= 0.0 and n1 > 1 else 0)
    lam_in = lam_out = None
    if warm is not None:
        warm.solves += 1
        if warm.lam is not None and warm.lam.shape == (ncon,):
            lam_in = warm.lam
            warm.warm += 1
        lam_out = np.empty(ncon)
    keep = [_contiguous(a, np.float64)
            for a in (prob.P, prob.c, prob.qd, prob.qe, prob.qa, prob.qb, prob.qf)]
    keep.append(_contiguous(prob.active, np.uint8))
    keep += [_contiguous(a, np.float64) for a in (prob.ee, prob.ef, prob.eh)]
    keep.append(_contiguous(prob.fixed, np.uint8))
    status = _SOLVE(n1, k, m, int(prob.has_eq), 0, 1, float(prob.step2),
                    *[a.ctypes.data for a in keep], x.ctypes.data, int(max_iterations),
                    TOL_FEAS, TOL_GAP, int(verbose), info.ctypes.data,
                    lam_in.ctypes.data if lam_in is not None else None, WARM_MU,
                    lam_out.ctypes.data if lam_out is not None else None)
    if warm is not None:
        warm.lam = lam_out if status in (0, 4) else None
        warm.retried += int(info[5] == 2.0)
    out = {'status': _STATUS.get(status, str(status)), 'iterations': int(info[0]),
           'primal_residual': float(info[1]), 'dual_residual': float(info[2]),
           'mean_complementarity': float(info[3]), 'objective': float(info[4]),
           'start': {0.0: 'cold', 1.0: 'warm', 2.0: 'warm, retried cold'}[float(info[5])]}
    if status not in (0, 4):
        raise SlotSolveError('slot IPM: {} after {} iterations (primal residual {:.2e}, '
                             'dual residual {:.2e})'.format(out['status'], out['iterations'],
                                                            out['primal_residual'],
                                                            out['dual_residual']))
    return x, out


def solve_x(prob: SlotQcqp, warm: WarmStart | None = None) -> np.ndarray | None:
    """Solve ``prob``; its x (shape (n1, k)), or None when the solver did not converge.

    The caller then solves the same program with Clarabel.  The GIL is released while the
    compiled solver runs.  ``warm`` as for :func:`solve`.
    """
    try:
        return solve(prob, warm=warm)[0]
    except SlotSolveError:
        return None


def tau_greedy_fill(r: np.ndarray, w: np.ndarray, order: np.ndarray, slack: np.ndarray
                    ) -> np.ndarray | None:
    """Compiled loop of :func:`uavbc_ros.core.tau_step.tau_greedy`, or None if not built.

    ``slack`` (E_0 + prefix sums of the harvest) is updated in place; returns tau before
    clipping.  Same operations in the same order as the Python loop (test_slot_ipm).
    """
    if _GREEDY is None:
        return None
    tau = np.zeros(r.size)
    r = _contiguous(r, np.float64)
    w = _contiguous(w, np.float64)
    order = _contiguous(order, np.int64)
    if not (slack.flags.c_contiguous and slack.dtype == np.float64):
        raise ValueError('slack must be a C-contiguous float64 array (updated in place)')
    _GREEDY(r.size, r.ctypes.data, w.ctypes.data, order.ctypes.data, slack.ctypes.data,
            tau.ctypes.data)
    return tau
