"""cvxpy models of the trajectory and joint steps: the readable reference formulations.

The planner's default backend assembles the same programs directly for Clarabel
(:mod:`.conic`); these models are selected with ``solver.backend: cvxpy_clarabel`` or
``cvxpy_ecos``, are built once per horizon with cvxpy parameters (DPP, asserted in a test)
and re-solved with new data, and serve as the cross-check of the direct assembly
(``test/test_direct_steps.py``).  Importing this module imports cvxpy (about 1-2 s), which
is why it is separate.
"""

from __future__ import annotations

import cvxpy as cp
import numpy as np

from ..errors import SubproblemError
from ..model import Scenario
from ..model.acceleration import mode as accel_mode
from ..planning.joint_step import joint_data
from ..planning.trajectory_step import enforce_speed, trajectory_data

SOLVERS = {'cvxpy_clarabel': cp.CLARABEL, 'cvxpy_ecos': cp.ECOS}


class _FlightModel:
    """What both steps share: q, u_s, u_d, the end points and the speed limit.

    The squared distances u_s, u_d (eqs. 3-4), the end points (eq. 2) and the speed limit
    (eq. 1), with the scenario's numbers as cvxpy parameters; with ``accel`` (the
    :func:`.acceleration.mode` of the scenarios it solves) also the acceleration limit of
    docs/model.md D11.
    """

    def __init__(self, num_slots: int, backend: str, accel: int = 0):
        n1 = num_slots + 1
        self.num_slots = num_slots
        self.backend = backend
        self.accel = accel
        self.q = cp.Variable((n1, 2), name='q_xy_m')
        self.u_s = cp.Variable(n1, name='u_s_m2')
        self.u_d = cp.Variable(n1, name='u_d_m2')

    def _scenario_parameters(self) -> tuple[cp.Expression, cp.Expression]:
        """Create the scenario's parameters; the squared horizontal distances to w_s, w_d."""
        self.w_s = cp.Parameter(2, name='w_s')
        self.w_d = cp.Parameter(2, name='w_d')
        self.h2 = cp.Parameter(nonneg=True, name='altitude_sq')
        self.q_start = cp.Parameter(2, name='q_start')
        self.q_end = cp.Parameter(2, name='q_end')
        self.step_m = cp.Parameter(nonneg=True, name='step_m')
        if self.accel:
            self.accel_m = cp.Parameter(nonneg=True, name='accel_step_m')
            self.before = cp.Parameter(2, name='q_before')
        d_s = cp.sum(cp.square(self.q - cp.reshape(self.w_s, (1, 2), order='C')), axis=1)
        d_d = cp.sum(cp.square(self.q - cp.reshape(self.w_d, (1, 2), order='C')), axis=1)
        return d_s, d_d

    def _distance_rows(self, d_s: cp.Expression, d_d: cp.Expression) -> list:
        """u_s, u_d bound the squared 3-D distances from above (the SCA epigraphs)."""
        return [d_s + self.h2 <= self.u_s, d_d + self.h2 <= self.u_d]

    def _flight_rows(self) -> list:
        """End points q_I, q_F (eq. 2) and the speed limit per slot (eq. 1)."""
        n1 = self.num_slots + 1
        rows = [self.q[0] == self.q_start, self.q[n1 - 1] == self.q_end]
        if n1 > 1:
            rows.append(cp.norm(self.q[1:] - self.q[:-1], 2, axis=1) <= self.step_m)
        if self.accel and n1 > 1:
            # docs/model.md D11: |q_{n+1} - 2 q_n + q_{n-1}| <= a_max delta_t^2 for
            # n = 1..N-1, at rest in the last slot and in the first (accel = 1) or with the
            # start velocity of q_{-1} = before (accel = 2)
            q = self.q
            rows.append(q[n1 - 2] == q[n1 - 1])
            if self.accel == 2:
                rows.append(cp.norm(q[1] - 2.0 * q[0] + self.before) <= self.accel_m)
            else:
                rows.append(q[1] == q[0])
            if n1 > 2:
                rows.append(cp.norm(q[2:] - 2.0 * q[1:-1] + q[:-2], 2, axis=1)
                            <= self.accel_m)
        return rows

    def _set_scenario(self, sc: Scenario) -> None:
        """Give the scenario's parameters the values of ``sc``."""
        self.w_s.value = sc.source_xy_m
        self.w_d.value = sc.destination_xy_m
        self.h2.value = sc.altitude_m ** 2
        self.q_start.value = sc.start_xy_m
        self.q_end.value = sc.end_xy_m
        self.step_m.value = sc.step_m
        if self.accel:
            self.accel_m.value = sc.accel_step_m
            self.before.value = (sc.start_xy_m if sc.before_xy_m is None
                                 else np.asarray(sc.before_xy_m, dtype=float))
            if self.accel != accel_mode(sc):
                raise ValueError('this model was built for acceleration mode {}, the scenario '
                                 'has {}'.format(self.accel, accel_mode(sc)))

    def _solve_problem(self, label: str) -> None:
        """Solve; :class:`SubproblemError` unless cvxpy reports an (inaccurate) optimum."""
        try:
            self.problem.solve(solver=SOLVERS[self.backend])
        except cp.error.SolverError as err:
            raise SubproblemError('{} ({}) failed: {}'.format(label, self.backend, err)
                                  ) from None
        if self.problem.status not in (cp.OPTIMAL, cp.OPTIMAL_INACCURATE) \
                or self.q.value is None:
            raise SubproblemError('{} ({}) status {}'.format(
                label, self.backend, self.problem.status))

    def _solved_q(self, sc: Scenario) -> np.ndarray:
        """Return the solution's q with the end points exact."""
        q = np.array(self.q.value)
        q[0] = sc.start_xy_m
        q[-1] = sc.end_xy_m
        return q


class TrajectoryStep(_FlightModel):
    """Re-solvable SOCP of the trajectory step for a horizon of ``num_slots`` slots."""

    def __init__(self, num_slots: int, backend: str = 'cvxpy_clarabel',
                 trust_region: bool = False, capped: bool = False, accel: int = 0):
        super().__init__(num_slots, backend, accel)
        n1 = num_slots + 1
        self.capped = capped
        self.c_s = cp.Parameter(n1, nonneg=True, name='c_s')
        self.c_d = cp.Parameter(n1, nonneg=True, name='c_d')
        self.e_coef = cp.Parameter(n1, nonneg=True, name='energy_coef')
        self.e_rhs = cp.Parameter(n1, name='energy_rhs')
        d_s, d_d = self._scenario_parameters()
        cons = []
        if capped:
            # (P1:b) may bind: maximise min(delivered_lb, uplink_lb + cache budget), both
            # tangent minorants (Theta_2 and Theta_1 of Lemma 2) in the squared distances.
            self.t = cp.Variable(name='capped_bits')
            self.f0 = cp.Parameter(name='delivered_at_prev')
            self.g0 = cp.Parameter(name='uplink_plus_cap_at_prev')
            self.c_u = cp.Parameter(n1, nonneg=True, name='c_u')
            objective = cp.Maximize(self.t)
            cons += [self.t <= self.f0 - self.c_s @ self.u_s - self.c_d @ self.u_d,
                     self.t <= self.g0 - self.c_u @ self.u_s]
        else:
            objective = cp.Minimize(self.c_s @ self.u_s + self.c_d @ self.u_d)
        cons += self._distance_rows(d_s, d_d)
        cons.append(cp.cumsum(cp.multiply(self.e_coef, self.u_s)) <= self.e_rhs)
        cons += self._flight_rows()
        self.radius = None
        self.q_prev = None
        if trust_region:
            self.radius = cp.Parameter(nonneg=True, name='trust_radius_m')
            self.q_prev = cp.Parameter((n1, 2), name='q_prev')
            cons.append(cp.norm(self.q - self.q_prev, 2, axis=1) <= self.radius)
        self.problem = cp.Problem(objective, cons)

    def solve(self, sc: Scenario, q_prev: np.ndarray, tau: np.ndarray, eta: np.ndarray,
              trust_radius_m: float = 0.0) -> np.ndarray:
        """One SCA step from ``q_prev`` for fixed tau and eta; returns q, shape (N + 1, 2).

        Raises :class:`SubproblemError` if the solver reports anything but optimal.
        """
        data = trajectory_data(sc, q_prev, tau, eta, self.capped)
        if self.capped:
            self.f0.value = data.f0
            self.g0.value = data.g0
            self.c_u.value = data.c_u
        self.c_s.value = data.c_s
        self.c_d.value = data.c_d
        self.e_coef.value = data.e_coef
        self.e_rhs.value = data.e_rhs
        u_s0, u_d0 = data.u_s0, data.u_d0
        self._set_scenario(sc)
        if self.radius is not None:
            self.radius.value = max(trust_radius_m, 1e-6)
            self.q_prev.value = q_prev
        self.q.value = q_prev
        self.u_s.value = u_s0
        self.u_d.value = u_d0
        self._solve_problem('trajectory step')
        return enforce_speed(self._solved_q(sc), sc.step_m)


class JointStep(_FlightModel):
    """Re-solvable joint SCA subproblem in (q, tau) for a horizon of ``num_slots`` slots."""

    def __init__(self, num_slots: int, backend: str = 'cvxpy_clarabel', accel: int = 0):
        super().__init__(num_slots, backend, accel)
        n1 = num_slots + 1
        self.tau = cp.Variable(n1, name='tau')
        self.v = cp.Variable(n1, name='energy_square')
        p = {name: cp.Parameter(n1, name=name) for name in (
            'obj_tau', 'obj_us', 'obj_ud', 'sq_a', 'sq_c', 'sq_us', 'sq_ud',
            'en_tau', 'en_us', 'en_b', 'en_c', 'en_hb', 'en_rhs')}
        self.p = p
        d_s, d_d = self._scenario_parameters()
        # objective minorant: linear part minus (a tau - y / a)^2 / 4 per slot
        square_arg = (cp.multiply(p['sq_a'], self.tau) + p['sq_c']
                      + cp.multiply(p['sq_us'], self.u_s) + cp.multiply(p['sq_ud'], self.u_d))
        objective = cp.Maximize(p['obj_tau'] @ self.tau + p['obj_us'] @ self.u_s
                                + p['obj_ud'] @ self.u_d - 0.25 * cp.sum_squares(square_arg))
        energy_arg = (cp.multiply(p['en_b'], self.tau) + p['en_c']
                      + cp.multiply(p['en_hb'], self.u_s))
        cons = self._distance_rows(d_s, d_d) + [
            cp.square(energy_arg) <= self.v,
            cp.cumsum(cp.multiply(p['en_tau'], self.tau) + cp.multiply(p['en_us'], self.u_s)
                      - 0.25 * self.v) >= p['en_rhs'],
            self.tau >= 0.0,
            self.tau <= 1.0,
        ] + self._flight_rows()
        self.problem = cp.Problem(objective, cons)

    def solve(self, sc: Scenario, q_prev: np.ndarray, tau_prev: np.ndarray,
              eta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """One joint SCA step from (q_prev, tau_prev) at fixed eta; returns (q, tau)."""
        data = joint_data(sc, q_prev, tau_prev, eta)
        for name, param in self.p.items():
            param.value = getattr(data, name)
        self._set_scenario(sc)
        self._solve_problem('joint step')
        return self._solved_q(sc), np.clip(np.array(self.tau.value), 0.0, 1.0)
