"""Direct assembly of the trajectory-step cone programs for Clarabel (no modelling layer).

cvxpy re-canonicalises a problem for every new horizon length, which costs 0.3-3 s: far too
slow for replanning, where the horizon shrinks by one slot every slot.  The subproblems of
:mod:`.trajectory_step` and :mod:`.joint_step` have a fixed, simple structure, so they are
written here straight into Clarabel's standard form

    min 1/2 x' P x + c' x   s.t.   A x + s = b,   s in K = {0}^z x R_+^l x SOC x ... x SOC

with sparse triplets built by numpy.  The cvxpy formulations stay as the readable reference
(``solver.backend = cvxpy_clarabel`` / ``cvxpy_ecos``); a test checks both give the same step.

Layout of x (each block of length n1 = N + 1): q_x, q_y, u_s, u_d, then the step-specific
blocks (energy state z; for the joint step tau and the square epigraph v; t when capped).
The uncapped trajectory step leaves u_d out (its objective term is a quadratic in q).
"""

from __future__ import annotations

import collections
import functools
import threading

import numpy as np

from ..errors import SubproblemError
from ..model import Scenario
from ..model.acceleration import add_acceleration


class ConeProgram:
    """Collects rows of A x + s = b by cone type and solves with Clarabel."""

    def __init__(self, num_vars: int):
        self.num_vars = num_vars
        self._blocks: dict[str, list] = {'zero': [], 'nonneg': [], 'soc': []}

    def add(self, kind: str, rows: np.ndarray, cols: np.ndarray, vals: np.ndarray,
            b: np.ndarray, soc_dim: int = 0) -> None:
        """Add a block of rows (local row indices from 0) with right-hand side ``b``.

        For ``soc`` blocks ``b`` holds consecutive cones of dimension ``soc_dim``.
        """
        self._blocks[kind].append((np.asarray(rows), np.asarray(cols), np.asarray(vals),
                                   np.asarray(b, dtype=float), soc_dim))

    def solve(self, p_matrix, c: np.ndarray, settings: dict | None = None) -> np.ndarray:
        """Assemble and solve; returns x or raises :class:`SubproblemError`.

        Clarabel runs first with :data:`FAST_SETTINGS` (no iterative refinement of its KKT
        solves, no equilibration, no presolve; the measurements are CHANGELOG.md's performance
        items 7 and 13: same iterations, objective to about 1e-7).  That first attempt re-uses a
        solver of an earlier program with the same sparsity pattern (:class:`_SolverPool`):
        Clarabel's data update keeps the symbolic factorisation of the KKT system, and
        without equilibration the answer is bit-identical to a fresh solver's.  Should the
        answer not be ``Solved`` / ``AlmostSolved``, the program is solved again by a fresh
        solver with Clarabel's defaults.
        """
        import scipy.sparse             # here: a plan that needs no cone program loads no scipy

        rows, cols, vals, rhs, layout = [], [], [], [], []
        offset = 0
        for kind in ('zero', 'nonneg', 'soc'):
            for r, cl, v, b, dim in self._blocks[kind]:
                rows.append(r + offset)
                cols.append(cl)
                vals.append(v)
                rhs.append(b)
                layout.append((kind, b.size, dim))
                offset += b.size
        a = scipy.sparse.csc_matrix((np.concatenate(vals), (np.concatenate(rows),
                                                            np.concatenate(cols))),
                                    shape=(offset, self.num_vars))
        if p_matrix is None:
            p_matrix = scipy.sparse.csc_matrix((self.num_vars, self.num_vars))
        p_upper = scipy.sparse.triu(p_matrix, format='csc')
        b = np.concatenate(rhs)
        layout = tuple(layout)
        cones = _cones(layout)
        status = ''
        for attempt, base in enumerate((FAST_SETTINGS, {})):
            merged = {**base, **(settings or {})}
            if attempt == 0:
                sol = SOLVER_POOL.solve((self.num_vars, layout, tuple(sorted(merged.items()))),
                                        p_upper, c, a, b, lambda: _new_solver(
                                            p_upper, c, a, b, cones, merged))
            else:
                sol = _new_solver(p_upper, c, a, b, cones, merged).solve()
            status = str(sol.status)
            if status in ('Solved', 'AlmostSolved'):
                return np.asarray(sol.x)
        raise SubproblemError('Clarabel status ' + status)


#: Clarabel settings of the first attempt (see :meth:`ConeProgram.solve`).  Equilibration
#: stays off so that a re-used solver gives exactly the answer of a fresh one (Clarabel
#: keeps the scaling of the data it was built with); the programs are scaled by their
#: builders (:mod:`.trajectory_step`, :mod:`.joint_step`).
FAST_SETTINGS = {'iterative_refinement_enable': False, 'equilibrate_enable': False,
                 'presolve_enable': False}


def _new_solver(p_upper, c, a, b, cones, values: dict):
    """Build a Clarabel solver with the settings ``values`` (quiet)."""
    import clarabel                     # here, as scipy.sparse in ConeProgram.solve

    s = clarabel.DefaultSettings()
    s.verbose = False
    for key, value in values.items():
        setattr(s, key, value)
    return clarabel.DefaultSolver(p_upper, c, a, b, cones, s)


class _SolverPool:
    """Clarabel solvers kept for re-use by programs with the same layout and pattern.

    A solver is taken out while it solves (so threads never share one) and put back
    afterwards with the pattern it was built for; at most ``size`` are kept, the least
    recently used dropped first (a replanning node meets a new horizon length every slot).
    """

    def __init__(self, size: int):
        self.size = size
        self._lock = threading.Lock()
        self._free: collections.OrderedDict = collections.OrderedDict()

    @staticmethod
    def pattern(p_upper, a) -> tuple:
        """Sparsity pattern of a program (copies: the caller's arrays may change)."""
        return (a.indptr.copy(), a.indices.copy(), p_upper.indptr.copy(),
                p_upper.indices.copy())

    @staticmethod
    def _matches(pattern: tuple, p_upper, a) -> bool:
        return all(np.array_equal(mine, theirs) for mine, theirs in zip(
            pattern, (a.indptr, a.indices, p_upper.indptr, p_upper.indices)))

    def take(self, key, p_upper, a):
        """Take out a free (solver, pattern) for this key and sparsity pattern, or None."""
        with self._lock:
            for ident, (solver, pattern) in self._free.items():
                if ident[0] == key and self._matches(pattern, p_upper, a):
                    del self._free[ident]
                    return solver, pattern
        return None

    def give(self, key, solver, pattern: tuple) -> None:
        """Put a solver (and the pattern it was built for) back, or offer a new one."""
        with self._lock:
            self._free[(key, id(solver))] = (solver, pattern)
            while len(self._free) > self.size:
                self._free.popitem(last=False)

    def solve(self, key, p_upper, c, a, b, build):
        """Solve with a kept solver after a data update, or with ``build()``; keep it."""
        found = self.take(key, p_upper, a)
        if found is None:
            solver, pattern = build(), self.pattern(p_upper, a)
        else:
            solver, pattern = found
            solver.update(P=p_upper, q=c, A=a, b=b)
        try:
            return solver.solve()
        finally:
            self.give(key, solver, pattern)

    def clear(self) -> None:
        """Drop every kept solver."""
        with self._lock:
            self._free.clear()


#: Solvers kept by :class:`_SolverPool` (two threads x a few program kinds and horizons).
POOL_SIZE = 12
SOLVER_POOL = _SolverPool(POOL_SIZE)


@functools.lru_cache(maxsize=64)
def _cones(layout: tuple[tuple[str, int, int], ...]) -> list:
    """Clarabel cone list of a block layout ((kind, rows, soc_dim), ...), built once."""
    import clarabel

    cones = []
    for kind, m, dim in layout:
        if kind == 'zero':
            cones.append(clarabel.ZeroConeT(m))
        elif kind == 'nonneg':
            cones.append(clarabel.NonnegativeConeT(m))
        else:
            cones.extend(clarabel.SecondOrderConeT(dim) for _ in range(m // dim))
    return cones


def add_geometry(prog: ConeProgram, sc: Scenario, n1: int, u_d_includes_altitude: bool,
                 trust_radius_m: float = 0.0, q_prev: np.ndarray | None = None,
                 with_u_d: bool = True) -> None:
    """End points (eq. 2), speed (eq. 1), u_s >= H^2 + |q - w_s|^2, u_d >= ... (SOC form).

    With ``sc.max_accel_mps2`` > 0 also the acceleration limit (docs/model.md D11).

    Variable blocks: q_x [0, n1), q_y [n1, 2 n1), u_s [2 n1, 3 n1), u_d [3 n1, 4 n1) (left
    out with ``with_u_d=False``).
    ``u >= h + |q - w|^2`` is the rotated cone |(2 (q - w), u - h - 1)| <= u - h + 1.
    """
    ix = np.arange(n1)
    qx, qy, us, ud = ix, n1 + ix, 2 * n1 + ix, 3 * n1 + ix
    # end points: q_0 = q_I, q_N = q_F
    prog.add('zero', np.arange(4), np.array([qx[0], qy[0], qx[-1], qy[-1]]), np.ones(4),
             np.array([sc.start_xy_m[0], sc.start_xy_m[1], sc.end_xy_m[0], sc.end_xy_m[1]]))
    h2 = sc.altitude_m ** 2
    epigraphs = [(us, sc.source_xy_m, h2)]
    if with_u_d:
        epigraphs.append((ud, sc.destination_xy_m, h2 if u_d_includes_altitude else 0.0))
    for ublock, w, h in epigraphs:
        base = 4 * ix
        rows = np.concatenate([base, base + 1, base + 2, base + 3])
        cols = np.concatenate([ublock, qx, qy, ublock])
        vals = np.concatenate([-np.ones(n1), -2.0 * np.ones(n1), -2.0 * np.ones(n1),
                               -np.ones(n1)])
        b = np.empty(4 * n1)
        b[0::4] = 1.0 - h
        b[1::4] = -2.0 * w[0]
        b[2::4] = -2.0 * w[1]
        b[3::4] = -h - 1.0
        order = np.argsort(rows, kind='stable')
        prog.add('soc', rows[order], cols[order], vals[order], b, soc_dim=4)
    if n1 > 1:
        m = n1 - 1
        k = np.arange(m)
        base = 3 * k
        rows = np.concatenate([base + 1, base + 1, base + 2, base + 2])
        cols = np.concatenate([qx[1:], qx[:-1], qy[1:], qy[:-1]])
        vals = np.concatenate([-np.ones(m), np.ones(m), -np.ones(m), np.ones(m)])
        b = np.zeros(3 * m)
        b[0::3] = sc.step_m
        prog.add('soc', rows, cols, vals, b, soc_dim=3)
    if sc.accel_step_m > 0.0:
        # |q_{n+1} - 2 q_n + q_{n-1}| <= a_max delta_t^2, at rest at the ends (D11)
        add_acceleration(prog, sc, n1, 0, n1, sc.accel_step_m)
    if trust_radius_m > 0.0 and q_prev is not None:
        base = 3 * ix
        rows = np.concatenate([base + 1, base + 2])
        cols = np.concatenate([qx, qy])
        vals = -np.ones(2 * n1)
        b = np.zeros(3 * n1)
        b[0::3] = trust_radius_m
        b[1::3] = -q_prev[:, 0]
        b[2::3] = -q_prev[:, 1]
        prog.add('soc', rows, cols, vals, b, soc_dim=3)


def add_prefix_sums(prog: ConeProgram, n1: int, z0: int, terms: list[tuple[int, np.ndarray]],
                    upper: np.ndarray | None = None, lower: np.ndarray | None = None) -> None:
    """Energy state z_n = sum_{i<=n} sum_blocks coef_i x_block_i, with z <= upper / >= lower.

    ``terms`` lists (first column of a variable block, coefficients of length n1); the
    state occupies columns [z0, z0 + n1).  Two nonzeros per row for the recursion instead of
    a dense lower-triangular matrix (keeps the programs O(N)).
    """
    ix = np.arange(n1)
    rows = [ix, ix[1:]]
    cols = [z0 + ix, z0 + ix[:-1]]
    vals = [np.ones(n1), -np.ones(n1 - 1)]
    for start, coef in terms:
        rows.append(ix)
        cols.append(start + ix)
        vals.append(-np.asarray(coef, dtype=float))
    prog.add('zero', np.concatenate(rows), np.concatenate(cols), np.concatenate(vals),
             np.zeros(n1))
    if upper is not None:        # z + s = upper, s >= 0
        prog.add('nonneg', ix, z0 + ix, np.ones(n1), upper)
    if lower is not None:        # -z + s = -lower
        prog.add('nonneg', ix, z0 + ix, -np.ones(n1), -np.asarray(lower))
