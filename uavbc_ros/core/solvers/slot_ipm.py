"""Structured interior-point solver for the SCA steps (compiled C, loaded with ctypes).

The trajectory step (P1.2^q / P2.2^q, :mod:`.trajectory_step`) and the joint step
(:mod:`.joint_step`) are convex QCQPs whose variables come in slots and whose constraints
couple at most two neighbouring slots (the speed limit, eq. 1, and the energy state of the
prefix sums, eqs. 52 / 63).  ``_slot_ipm.c`` solves exactly that class by a primal-dual
interior-point method whose Newton systems are factorised by a block recursion over the
slots (O(N) per iteration, no general sparse factorisation); docs/performance.md compares it
with Clarabel on the same plans (variant rows ``backend=...``).

The problem handed to :func:`solve` (arrays over slots n = 0..N, k variables per slot)::

    min   sum_n 1/2 x_n' P_n x_n + c_n' x_n
    s.t.  sum_{t<2} (qd_nit . x_n + qg_nit . x_{n-1} + qe_nit)^2
              + qa_ni . x_n + qf_ni . x_{n-1} + qb_ni <= 0                  (active_ni)
          (x_{n+1}[0] - x_n[0])^2 + (x_{n+1}[1] - x_n[1])^2 <= step2     (step2 >= 0)
          ee_ne . x_n + ef_ne . x_{n-1} = eh_ne                   (has_eq; e < neq)
          x_n[i] fixed at x0_n[i] where fixed_ni

One equality row per slot has ee, ef of shape (n1, k) and eh of shape (n1,); neq rows have
shapes (n1, neq, k) and (n1, neq).  qg (squares in the previous slot's x) is None in the
steps without an acceleration limit; with one, :func:`.acceleration.with_acceleration`
writes the step with two slots per block, whose second differences couple neighbouring
blocks only (docs/model.md D11), and ``slot_shape`` is the shape of x by slot that
:func:`solve` returns.

The C API is ``slot_ipm.h`` (dims, settings, a workspace laid out once per size,
``slot_qcqp_solve``, a status enum and an info struct); :class:`Dims`, :class:`Problem`,
:class:`Solution`, :class:`Settings` and :class:`Info` mirror its structures, and
:class:`Library` keeps the workspaces, made once per program size and lent to one solve
at a time.  The library is built
with the package (setup.py); when it is missing, :func:`available` is False and the steps
use Clarabel (:mod:`.conic`) instead.
"""

from __future__ import annotations

import collections
import contextlib
import ctypes
import dataclasses
import enum
import importlib.machinery
from pathlib import Path
import threading

import numpy as np

from ..errors import SlotSolveError  # noqa: F401  (defined there, re-exported)

#: Iteration limit and tolerances (on the scaled programs of the step builders).
MAX_ITERATIONS = 80
TOL_FEAS = 1e-8
TOL_GAP = 1e-8
#: Complementarity s lam of a warm start (WarmStart): 1e-4 to 1e-6 take markedly fewer
#: iterations than the cold start on the default plan; 1e-3 and above more often fail to
#: converge (then retried cold).
WARM_MU = 1e-4
#: Program sizes whose idle workspaces are kept: the trajectory and joint steps of the
#: sizes used last (replans shorten the horizon, so sizes keep changing over a mission).
WORKSPACE_SIZES = 8
#: Idle workspaces kept per size: one per planner thread that may solve at once.
IDLE_PER_SIZE = 4


class Status(enum.StrEnum):
    """``slot_qcqp_status`` of slot_ipm.h (same names); the value is the text of reports."""

    SOLVED = 'solved'
    MAX_ITER = 'iteration limit'
    NUMERICAL = 'numerical failure'
    BAD_SIZES = 'bad sizes'
    ALMOST_SOLVED = 'almost solved'

    @property
    def code(self) -> int:
        """Return the C enum value."""
        return _STATUS_ORDER.index(self)


class Start(enum.StrEnum):
    """``slot_qcqp_start`` of slot_ipm.h: how a solve started."""

    COLD = 'cold'
    WARM = 'warm'
    WARM_RETRIED_COLD = 'warm, retried cold'


#: The C enums in the order of their values 0, 1, ...
_STATUS_ORDER = tuple(Status)
_START_ORDER = tuple(Start)
#: Statuses whose x is returned.
CONVERGED = (Status.SOLVED, Status.ALMOST_SOLVED)

_int, _double, _ptr = ctypes.c_int, ctypes.c_double, ctypes.c_void_p


class Dims(ctypes.Structure):
    """``slot_qcqp_dims``: the sizes a workspace is made for."""

    _fields_ = [('n1', _int), ('k', _int), ('m', _int), ('neq', _int),
                ('has_speed', _int), ('ix', _int), ('iy', _int)]


class Problem(ctypes.Structure):
    """``slot_qcqp_problem``: pointers to the arrays of a SlotQcqp, and step2."""

    _fields_ = [(name, _ptr) for name in ('P', 'c', 'qd', 'qe', 'qa', 'qb', 'qf', 'qg',
                                          'active', 'ee', 'ef', 'eh', 'fixed')] + [
        ('step2', _double)]


class Solution(ctypes.Structure):
    """``slot_qcqp_sol``: x (start in, solution out) and the multipliers."""

    _fields_ = [('x', _ptr), ('lam_warm', _ptr), ('lam', _ptr)]


class Settings(ctypes.Structure):
    """``slot_qcqp_settings``."""

    _fields_ = [('max_iter', _int), ('tol_feas', _double), ('tol_gap', _double),
                ('warm_mu', _double), ('verbose', _int)]


class Info(ctypes.Structure):
    """``slot_qcqp_info``: the outcome of one solve."""

    _fields_ = [('status', _int), ('start', _int), ('iterations', _int),
                ('primal_residual', _double), ('dual_residual', _double),
                ('mean_complementarity', _double), ('objective', _double)]


_STRUCTS = (Dims, Problem, Solution, Settings, Info)


class Library:
    """The functions of one build of ``_slot_ipm`` (ctypes), and its workspaces.

    Workspaces (slot_ipm.h) are made once per program size and lent to one solve at a
    time (:meth:`workspace`).
    """

    def __init__(self, path: str | Path):
        """Load the library at ``path``; OSError when it does not load or does not match."""
        self.path = str(path)
        cdll = ctypes.CDLL(self.path)
        sizes = (ctypes.c_size_t * len(_STRUCTS))()
        try:
            cdll.slot_qcqp_struct_sizes.argtypes = [ctypes.c_void_p]
        except AttributeError as err:
            raise OSError('{}: not a slot_qcqp library of this version ({})'
                          .format(self.path, err)) from None
        cdll.slot_qcqp_struct_sizes(sizes)
        mine = [ctypes.sizeof(s) for s in _STRUCTS]
        if list(sizes) != mine:
            raise OSError("{}: structure sizes {} do not match slot_ipm.py's {}"
                          .format(self.path, list(sizes), mine))
        self.memsize = cdll.slot_qcqp_ws_memsize
        self.memsize.argtypes = [ctypes.POINTER(Dims)]
        self.memsize.restype = ctypes.c_size_t
        self.create = cdll.slot_qcqp_ws_create
        self.create.argtypes = [ctypes.POINTER(Dims), _ptr, ctypes.c_size_t]
        self.create.restype = _ptr
        # the GIL is released while a solve runs (CDLL), so the planner's threads overlap
        self.solve = cdll.slot_qcqp_solve
        self.solve.argtypes = [ctypes.POINTER(Problem), ctypes.POINTER(Solution),
                               ctypes.POINTER(Settings), _ptr, ctypes.POINTER(Info)]
        self.solve.restype = _int
        # the greedy and a line-search candidate take microseconds: called with the GIL held
        # (PyDLL), as releasing it would hand the GIL to another planner thread for up to
        # the switch interval
        pydll = ctypes.PyDLL(self.path)
        self.greedy = pydll.tau_greedy_fill
        self.greedy.argtypes = [_int] + [_ptr] * 5
        self.greedy.restype = None
        self.candidate = pydll.plan_candidate
        self.candidate.argtypes = [_int, _int] + [_ptr] * 6
        self.candidate.restype = _int
        self.slot_terms = pydll.plan_candidate_slot_terms
        self.slot_terms.argtypes = [_int, _int] + [_ptr] * 5
        self.slot_terms.restype = _int
        names = pydll.plan_candidate_parameter_names
        names.restype = ctypes.c_char_p
        #: the scenario parameters plan_candidate reads, in its order (_plan_candidate.c)
        self.candidate_parameters = tuple(names().decode().split(','))
        #: idle workspaces: Dims tuple -> [(buffer, workspace pointer)], least recent first
        self._idle: collections.OrderedDict = collections.OrderedDict()
        self._idle_lock = threading.Lock()

    @contextlib.contextmanager
    def workspace(self, dims: Dims):
        """Lend a workspace for ``dims`` for one solve (made when none of that size is idle).

        Idle workspaces are kept per size for the :data:`WORKSPACE_SIZES` sizes used last,
        at most :data:`IDLE_PER_SIZE` of each; a thread takes one for the time of a solve.
        Not per thread: the planner's pool threads live for one portfolio pass, and their
        workspaces would be made again (fresh pages, cold caches) in every pass.
        """
        key = (dims.n1, dims.k, dims.m, dims.neq, dims.has_speed, dims.ix, dims.iy)
        with self._idle_lock:
            idle = self._idle.get(key)
            entry = idle.pop() if idle else None
        if entry is None:
            size = self.memsize(ctypes.byref(dims))
            if size == 0:
                raise SlotSolveError('slot IPM: bad sizes {}'.format(key))
            buf = np.empty(size, dtype=np.uint8)
            ws = self.create(ctypes.byref(dims), buf.ctypes.data, size)
            if not ws:
                raise SlotSolveError('slot IPM: no workspace for sizes {}'.format(key))
            entry = (buf, ws)
        try:
            yield entry[1]
        finally:
            with self._idle_lock:
                idle = self._idle.setdefault(key, [])
                self._idle.move_to_end(key)
                if len(idle) < IDLE_PER_SIZE:
                    idle.append(entry)
                while len(self._idle) > WORKSPACE_SIZES:
                    self._idle.popitem(last=False)


def library_path() -> Path | None:
    """Find the built library next to this module (``_slot_ipm`` + a suffix), or None."""
    here = Path(__file__).resolve().parent
    for suffix in importlib.machinery.EXTENSION_SUFFIXES:
        path = here / ('_slot_ipm' + suffix)
        if path.is_file():
            return path
    return None


def _load() -> Library | None:
    path = library_path()
    if path is None:
        return None
    try:
        return Library(path)
    except (OSError, AttributeError):     # not loadable, or a build without some function
        return None


#: The loaded library, or None when it is not built (tests may swap in another build).
_LIB = _load()
#: The compiled candidate evaluation of this build, or None (kept for reports and checks).
PLAN_CANDIDATE = _LIB.candidate if _LIB is not None else None


def library() -> Library | None:
    """Return the library the solver functions use, or None when it is not built."""
    return _LIB


def _contiguous(a: np.ndarray, dtype) -> np.ndarray:
    """Return ``a`` as a C-contiguous array of ``dtype`` (itself when it already is one).

    The caller keeps the result alive while the library reads its pointer.
    """
    if isinstance(a, np.ndarray) and a.dtype == dtype and a.flags.c_contiguous:
        return a
    return np.ascontiguousarray(a, dtype=dtype)


def available() -> bool:
    """Tell whether the compiled solver was built and loads."""
    return _LIB is not None


def describe_backend(backend: str) -> str:
    """One line on the step solver that ``solver.backend`` selects here, for reports."""
    if backend != 'slot_ipm':
        return backend
    if available():
        return 'slot_ipm (compiled, Clarabel as its fallback)'
    return ('slot_ipm requested, but core/solvers/_slot_ipm is not built (no C compiler '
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
    ee: np.ndarray         # (n1, k), or (n1, neq, k) for neq equality rows per slot
    ef: np.ndarray         # (n1, k) or (n1, neq, k): terms in the previous slot's x
    eh: np.ndarray         # (n1,) or (n1, neq)
    fixed: np.ndarray      # (n1, k) bool
    x0: np.ndarray         # (n1, k)
    step2: float = -1.0
    has_eq: bool = True
    qg: np.ndarray | None = None          # (n1, m, 2, k): squares' terms in x_{n-1}
    slot_shape: tuple[int, int] | None = None   # x by slot when a block holds several

    @property
    def neq(self) -> int:
        """Equality rows per slot (0 without ``has_eq``)."""
        if not self.has_eq:
            return 0
        return 1 if np.ndim(self.eh) == 1 else int(np.shape(self.eh)[1])

    @classmethod
    def empty(cls, n1: int, k: int, m: int, neq: int | None = None) -> 'SlotQcqp':
        """All-zero data with every constraint inactive and nothing fixed.

        ``neq`` None: one equality row per slot, ee / ef / eh of shapes (n1, k) and (n1,);
        else ``neq`` rows, shapes (n1, neq, k) and (n1, neq).
        """
        z = np.zeros
        rows = () if neq is None else (neq,)
        return cls(P=z((n1, k, k)), c=z((n1, k)), qd=z((n1, m, 2, k)), qe=z((n1, m, 2)),
                   qa=z((n1, m, k)), qb=z((n1, m)), qf=z((n1, m, k)),
                   active=np.zeros((n1, m), bool), ee=z((n1,) + rows + (k,)),
                   ef=z((n1,) + rows + (k,)), eh=z((n1,) + rows),
                   fixed=np.zeros((n1, k), bool), x0=z((n1, k)))


def solve(prob: SlotQcqp, max_iterations: int | None = None, verbose: bool = False,
          warm: WarmStart | None = None) -> tuple[np.ndarray, dict]:
    """Solve ``prob``; returns (x of shape (n1, k), info) or raises SlotSolveError.

    x has the shape ``prob.slot_shape`` instead when that is set (blocks of several slots).

    ``max_iterations`` defaults to :data:`MAX_ITERATIONS`; ``verbose`` prints one line per
    iteration to stderr (residuals, step length and the constraint that limited it).
    Status ``almost solved``: the tight tolerances were not met but the best iterate meets
    1e-6 (relative residuals).  ``warm``: start from its multipliers when it has some of
    this program's size (a warm start that does not converge is retried cold), and keep
    the final ones in it.
    """
    if max_iterations is None:
        max_iterations = MAX_ITERATIONS
    lib = _LIB
    if lib is None:
        raise SlotSolveError('the compiled solver _slot_ipm is not built')
    n1, k = prob.x0.shape
    m = prob.qb.shape[1]
    step2 = float(prob.step2)
    dims = Dims(n1, k, m, prob.neq, int(step2 >= 0.0), 0, 1)
    x = np.array(prob.x0, dtype=np.float64, order='C')
    ncon = n1 * m + (n1 - 1 if step2 >= 0.0 and n1 > 1 else 0)
    lam_in = lam_out = None
    if warm is not None:
        warm.solves += 1
        if warm.lam is not None and warm.lam.shape == (ncon,):
            lam_in = warm.lam
            warm.warm += 1
        lam_out = np.empty(ncon)
    keep = [_contiguous(a, np.float64)
            for a in (prob.P, prob.c, prob.qd, prob.qe, prob.qa, prob.qb, prob.qf)]
    keep.append(None if prob.qg is None else _contiguous(prob.qg, np.float64))
    keep.append(_contiguous(prob.active, np.uint8))
    keep += [_contiguous(a, np.float64) for a in (prob.ee, prob.ef, prob.eh)]
    keep.append(_contiguous(prob.fixed, np.uint8))
    problem = Problem(*[None if a is None else a.ctypes.data for a in keep], step2)
    sol = Solution(x.ctypes.data, lam_in.ctypes.data if lam_in is not None else None,
                   lam_out.ctypes.data if lam_out is not None else None)
    settings = Settings(int(max_iterations), TOL_FEAS, TOL_GAP, WARM_MU, int(verbose))
    info = Info()
    with lib.workspace(dims) as ws:
        lib.solve(ctypes.byref(problem), ctypes.byref(sol), ctypes.byref(settings), ws,
                  ctypes.byref(info))
    status = _STATUS_ORDER[info.status]
    start = _START_ORDER[info.start]
    if warm is not None:
        warm.lam = lam_out if status in CONVERGED else None
        warm.retried += int(start is Start.WARM_RETRIED_COLD)
    out = {'status': status, 'iterations': info.iterations,
           'primal_residual': info.primal_residual, 'dual_residual': info.dual_residual,
           'mean_complementarity': info.mean_complementarity, 'objective': info.objective,
           'start': start}
    if status not in CONVERGED:
        raise SlotSolveError('slot IPM: {} after {} iterations (primal residual {:.2e}, '
                             'dual residual {:.2e})'.format(status.value, info.iterations,
                                                            info.primal_residual,
                                                            info.dual_residual))
    if prob.slot_shape is not None:
        slots, width = prob.slot_shape
        x = x.reshape(-1, width)[:slots]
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
    lib = _LIB
    if lib is None:
        return None
    tau = np.zeros(r.size)
    r = _contiguous(r, np.float64)
    w = _contiguous(w, np.float64)
    order = _contiguous(order, np.int64)
    if not (slack.flags.c_contiguous and slack.dtype == np.float64):
        raise ValueError('slack must be a C-contiguous float64 array (updated in place)')
    lib.greedy(r.size, r.ctypes.data, w.ctypes.data, order.ctypes.data, slack.ctypes.data,
               tau.ctypes.data)
    return tau
