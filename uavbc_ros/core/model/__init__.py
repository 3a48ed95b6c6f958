"""System model of Sec. II: geometry, channel, rates and energy harvesting.

Conventions (see ``docs/model.md``):

* N = T / delta_t slots; positions ``q`` have shape ``(N + 1, 2)`` (q_0 .. q_N), and every
  per-slot quantity has shape ``(N + 1,)``: the sums of the paper run over n = 0..N.
* Slot n is the interval [n delta_t, (n + 1) delta_t) of mission time; the UB is at q_n at
  its start and the model evaluates the slot's channel at q_n.  The last slot (n = N) is a
  hover at q_F, so the executed mission lasts T + delta_t.
* All quantities are SI (W, J, s, m, bit/s, bit).
"""

from __future__ import annotations

import dataclasses
import functools
import math

import numpy as np

from .. import physics
from ..config import (BackscatterSection, BufferSection, CacheSection, Config, HarvestSection,
                      RadioSection, ScenarioSection, SCHEMA, SECTION_CLASSES)

#: Euler-Mascheroni constant E of Lemma 1 / eq. (A5).
EULER_GAMMA = 0.5772156649015329


#: Flat attribute names of :class:`Scenario` that read one configuration key unchanged
#: (``sc.slot_s`` is ``sc.scenario.slot_s``).  A key added to the schema needs no entry:
#: it is read through its section (``sc.harvest.<key>``).
FLAT_KEYS: dict[str, str] = {
    'source_xy_m': 'scenario.source_xy_m', 'destination_xy_m': 'scenario.destination_xy_m',
    'start_xy_m': 'scenario.start_xy_m', 'end_xy_m': 'scenario.end_xy_m',
    'altitude_m': 'scenario.altitude_m', 'slot_s': 'scenario.slot_s',
    'max_speed_mps': 'scenario.max_speed_mps', 'max_accel_mps2': 'scenario.max_accel_mps2',
    'source_power_w': 'radio.source_power_w', 'bandwidth_hz': 'radio.bandwidth_hz',
    'path_loss_exponent': 'radio.path_loss_exponent',
    'eta_max': 'backscatter.eta_max', 'circuit_power_w': 'backscatter.circuit_power_w',
    'harvest_model': 'harvest.model', 'efficiency': 'harvest.efficiency',
    'max_harvest_w': 'harvest.max_power_w', 'beta_per_w': 'harvest.beta',
    'nu_w': 'harvest.nu',
    'sigma': 'cache.sigma', 'demand_bits': 'cache.demand_bits',
    'initial_energy_j': 'buffer.initial_energy_j', 'capacity_j': 'buffer.capacity_j',
}


@dataclasses.dataclass(frozen=True, kw_only=True)
class Scenario:
    """Numeric parameters of one planning problem, composed of configuration sections.

    The fields ``scenario``, ``radio``, ``backscatter``, ``harvest``, ``cache`` and
    ``buffer`` are the section dataclasses of :mod:`.config`, generated from its schema
    and holding the values as configured; :meth:`from_config` takes them from a
    :class:`Config`.  The flat names of :data:`FLAT_KEYS` read one key each (``sc.slot_s``
    is ``sc.scenario.slot_s``, ``sc.max_accel_mps2`` is a_max with 0 unlimited as in the
    paper; positions are float arrays of shape (2,)).  The SI values of the model are
    derived: ``ref_gain`` omega_0, ``noise_power_w`` sigma_d^2, ``uplink_noise_w`` the
    noise the uplink SNR is divided by (sigma_d^2, or 1 when the paper is taken literally,
    docs/model.md D1) and ``theta`` Theta = e^{-E} omega_0^2 / sigma_d^2 of Lemma 1.  An
    instance is frozen, so the flat and derived values are computed once, when first read.

    The other fields are the state of the problem rather than configuration:
    ``num_slots`` is the horizon N (default T / delta_t of the ``scenario`` section; a
    replan plans fewer slots), ``cache_credit_bits`` replaces sigma S in (P1:b) when
    replanning mid-mission (None: use sigma S), and ``before_xy_m`` the virtual position
    q_{-1} one slot before q_0 that carries the velocity the UB has at the start (None: at
    rest, q_{-1} = q_0; docs/model.md D11).
    """

    scenario: ScenarioSection = dataclasses.field(default_factory=ScenarioSection)
    radio: RadioSection = dataclasses.field(default_factory=RadioSection)
    backscatter: BackscatterSection = dataclasses.field(default_factory=BackscatterSection)
    harvest: HarvestSection = dataclasses.field(default_factory=HarvestSection)
    cache: CacheSection = dataclasses.field(default_factory=CacheSection)
    buffer: BufferSection = dataclasses.field(default_factory=BufferSection)
    num_slots: int | None = None
    cache_credit_bits: float | None = None
    before_xy_m: np.ndarray | None = None

    def __post_init__(self):
        if self.num_slots is None:
            object.__setattr__(self, 'num_slots', int(round(
                self.scenario.duration_s / self.scenario.slot_s)))

    @classmethod
    def from_config(cls, cfg: Config) -> 'Scenario':
        """Build from a validated configuration."""
        return cls(num_slots=cfg.num_slots, **{
            name: section.from_config(cfg) for name, section in _SECTION_FIELDS.items()})

    def replace(self, **changes) -> 'Scenario':
        """Copy with some fields changed (used for replanning and benchmark schemes).

        ``changes`` may name fields (``num_slots``, ``cache_credit_bits``, a whole section)
        or the flat names of :data:`FLAT_KEYS` (``sigma=0.0``, ``start_xy_m=q``), which
        change the key of their section.
        """
        fields: dict = {}
        sections: dict[str, dict] = {}
        for name, value in changes.items():
            key = FLAT_KEYS.get(name)
            if key is None:
                fields[name] = value
                continue
            section, field = key.split('.', 1)
            if SCHEMA[key].kind == 'xy':
                value = [float(v) for v in value]
            sections.setdefault(section, {})[field] = value
        for section, values in sections.items():
            if section in fields:
                raise TypeError('replace() got the {} section and {}'.format(
                    section, ', '.join(values)))
            fields[section] = dataclasses.replace(getattr(self, section), **values)
        return dataclasses.replace(self, **fields)

    @functools.cached_property
    def ref_gain(self) -> float:
        """Channel power gain omega_0 at 1 m (``radio.ref_gain_db`` as a ratio)."""
        return 10.0 ** (self.radio.ref_gain_db / 10.0)

    @functools.cached_property
    def noise_power_w(self) -> float:
        """Noise power sigma_d^2 at the destination (``radio.noise_power_dbw`` in W)."""
        return 10.0 ** (self.radio.noise_power_dbw / 10.0)

    @functools.cached_property
    def uplink_noise_w(self) -> float:
        """Noise the uplink SNR is divided by: sigma_d^2, or 1 (docs/model.md D1)."""
        return self.noise_power_w if self.radio.uplink_noise_normalised else 1.0

    @property
    def duration_s(self) -> float:
        """T = N delta_t."""
        return self.num_slots * self.slot_s

    @property
    def step_m(self) -> float:
        """delta_d = V_max delta_t, the largest move between consecutive positions (eq. 1)."""
        return self.max_speed_mps * self.slot_s

    @property
    def accel_step_m(self) -> float:
        """a_max delta_t^2, the bound of |q_{n+1} - 2 q_n + q_{n-1}| (0: unlimited, D11)."""
        return self.max_accel_mps2 * self.slot_s ** 2

    @property
    def theta(self) -> float:
        """Theta = e^{-E} omega_0^2 / sigma_d^2 (Lemma 1)."""
        return math.exp(-EULER_GAMMA) * self.ref_gain ** 2 / self.noise_power_w

    @property
    def sigmoid_phi(self) -> float:
        """Sigmoid offset phi = 1 / (1 + exp(beta nu)) of eq. (7b)."""
        return 1.0 / (1.0 + math.exp(self.beta_per_w * self.nu_w))

    @property
    def cached_bits(self) -> float:
        """Bits sigma S of the demand that are already in the UB's cache."""
        return self.sigma * self.demand_bits

    @property
    def cache_budget_bits(self) -> float:
        """Right-hand side term of (P1:b): sigma S, or the replanning credit."""
        return self.cached_bits if self.cache_credit_bits is None else self.cache_credit_bits


#: Scenario fields that are configuration sections, with their classes.
_SECTION_FIELDS = {f.name: SECTION_CLASSES[f.name] for f in dataclasses.fields(Scenario)
                   if f.name in SECTION_CLASSES}


def _flat_attribute(name: str, key: str) -> functools.cached_property:
    """Attribute ``name`` of Scenario reading configuration key ``key`` (kept once read)."""
    section, field = key.split('.', 1)
    if SCHEMA[key].kind == 'xy':
        def value(self: Scenario) -> np.ndarray:
            return np.asarray(getattr(getattr(self, section), field), dtype=float)
        value.__doc__ = '``{}`` as a float array of shape (2,).'.format(key)
    else:
        def value(self: Scenario):
            return getattr(getattr(self, section), field)
        value.__doc__ = '``{}``.'.format(key)
    attribute = functools.cached_property(value)
    attribute.__set_name__(Scenario, name)
    return attribute


for _name, _key in FLAT_KEYS.items():
    setattr(Scenario, _name, _flat_attribute(_name, _key))
del _name, _key


# --- geometry (eq. 3) and large-scale fading (eq. 5) -------------------------------------
# The formulas are those of :mod:`uavbc_ros.core.physics`; these functions apply them to a
# trajectory and keep the names the rest of the package (and its users) call.
squared_distance_m2 = physics.squared_distance_m2


class SlotDistances(tuple):
    """(d_su^2, d_ud^2) of one trajectory, with the per-slot terms derived from them kept.

    A plain pair for the ``d2s`` / ``d2d`` keywords of the functions below; the tau step,
    the eta step and :func:`uavbc_ros.core.evaluate.evaluate_plan` of one candidate path
    (the planner's line search) all need the uplink rate, the harvested power and the path
    loss product, which :meth:`uplink_rate_bps`, :meth:`harvest_power_w` and
    :meth:`downlink_snr` compute once, with the operations of the module functions (the
    same bits).
    """

    def __new__(cls, sc: 'Scenario', d2s: np.ndarray, d2d: np.ndarray) -> 'SlotDistances':
        self = super().__new__(cls, (d2s, d2d))
        self._sc = sc
        self._memo: dict[str, np.ndarray] = {}
        return self

    def _get(self, key: str, make) -> np.ndarray:
        value = self._memo.get(key)
        if value is None:
            value = self._memo[key] = make()
        return value

    def uplink_rate_bps(self) -> np.ndarray:
        """:func:`uplink_rate_bps` at these distances."""
        return self._get('uplink', lambda: uplink_rate_bps(self._sc, None, self[0]))

    def harvest_power_w(self) -> np.ndarray:
        """:func:`harvest_power_w` at these distances."""
        return self._get('harvest', lambda: harvest_power_w(self._sc, None, self[0]))

    def downlink_snr(self, eta: np.ndarray | float) -> np.ndarray:
        """:func:`downlink_snr` at these distances."""
        den = self._get('path', lambda: _path_product(self._sc, self[0], self[1]))
        return _snr_from_path(self._sc, eta, den)


def uplink_rate_at(sc: 'Scenario', q_xy_m: np.ndarray, d2: tuple | None) -> np.ndarray:
    """:func:`uplink_rate_bps`, from the kept terms when ``d2`` is a SlotDistances."""
    if isinstance(d2, SlotDistances):
        return d2.uplink_rate_bps()
    return uplink_rate_bps(sc, q_xy_m, d2[0] if d2 is not None else None)


def harvest_power_at(sc: 'Scenario', q_xy_m: np.ndarray, d2: tuple | None) -> np.ndarray:
    """:func:`harvest_power_w`, from the kept terms when ``d2`` is a SlotDistances."""
    if isinstance(d2, SlotDistances):
        return d2.harvest_power_w()
    return harvest_power_w(sc, q_xy_m, d2[0] if d2 is not None else None)


def downlink_snr_at(sc: 'Scenario', q_xy_m: np.ndarray, eta: np.ndarray | float,
                    d2: tuple | None) -> np.ndarray:
    """:func:`downlink_snr`, from the kept terms when ``d2`` is a SlotDistances."""
    if isinstance(d2, SlotDistances):
        return d2.downlink_snr(eta)
    d2s, d2d = d2 if d2 is not None else (None, None)
    return downlink_snr(sc, q_xy_m, eta, d2s, d2d)


def squared_distances(sc: Scenario, q_xy_m: np.ndarray) -> SlotDistances:
    """(d_su^2, d_ud^2) of eq. 3 at every waypoint, computed once for the functions below.

    The rate and harvest functions take them as ``d2s`` / ``d2d`` keywords (the planner's
    line search evaluates several of them at each candidate path); without them they
    compute the distances from ``q_xy_m``, with the same operations, so the results are the
    same bits either way.  The pair also keeps the terms derived from it (SlotDistances).
    """
    return SlotDistances(sc, squared_distance_m2(q_xy_m, sc.source_xy_m, sc.altitude_m),
                         squared_distance_m2(q_xy_m, sc.destination_xy_m, sc.altitude_m))


def path_gain(sc: Scenario, q_xy_m: np.ndarray, w_xy_m: np.ndarray) -> np.ndarray:
    """Large-scale power gain psi = omega_0 d^-alpha (eq. 5)."""
    d2 = squared_distance_m2(q_xy_m, w_xy_m, sc.altitude_m)
    return _gain(sc, d2)


def _gain(sc: Scenario, d2: np.ndarray) -> np.ndarray:
    return physics.path_gain(sc, d2)


def _d2s(sc: Scenario, q_xy_m: np.ndarray, d2s: np.ndarray | None) -> np.ndarray:
    return squared_distance_m2(q_xy_m, sc.source_xy_m, sc.altitude_m) if d2s is None else d2s


def received_power_w(sc: Scenario, q_xy_m: np.ndarray, d2s: np.ndarray | None = None
                     ) -> np.ndarray:
    """RF power at the UB, P_s E[|h_su|^2] = P_s omega_0 d_su^-alpha (eq. 9)."""
    return physics.received_power_w(sc, _d2s(sc, q_xy_m, d2s))


# --- rates (Lemma 1) ----------------------------------------------------------------------
def uplink_snr(sc: Scenario, q_xy_m: np.ndarray, d2s: np.ndarray | None = None
               ) -> np.ndarray:
    """SNR of the source-UB link inside R_u of Lemma 1 (eq. Lemma1_1).

    omega_0 P_s / d_su^alpha, divided by sigma_d^2 when ``radio.uplink_noise_normalised``
    (docs/model.md D1) and taken literally otherwise.
    """
    return physics.uplink_snr(sc, _d2s(sc, q_xy_m, d2s))


def downlink_snr(sc: Scenario, q_xy_m: np.ndarray, eta: np.ndarray | float,
                 d2s: np.ndarray | None = None, d2d: np.ndarray | None = None) -> np.ndarray:
    """Theta eta P_s / (d_su^alpha d_ud^alpha), the SNR inside R_d of Lemma 1."""
    d2s = _d2s(sc, q_xy_m, d2s)
    if d2d is None:
        d2d = squared_distance_m2(q_xy_m, sc.destination_xy_m, sc.altitude_m)
    return _snr_from_path(sc, eta, _path_product(sc, d2s, d2d))


def _path_product(sc: Scenario, d2s: np.ndarray, d2d: np.ndarray) -> np.ndarray:
    """d_su^alpha d_ud^alpha from the squared distances."""
    return physics.path_loss_product(sc, d2s, d2d)


def _snr_from_path(sc: Scenario, eta: np.ndarray | float, path: np.ndarray) -> np.ndarray:
    return physics.downlink_snr(sc, eta, path)


def uplink_rate_bps(sc: Scenario, q_xy_m: np.ndarray, d2s: np.ndarray | None = None
                    ) -> np.ndarray:
    """R_u^n = B log2(1 + omega_0 P_s / d_su^alpha [/ sigma_d^2]) (Lemma 1)."""
    return physics.rate_bps(sc, uplink_snr(sc, q_xy_m, d2s))


def downlink_rate_bps(sc: Scenario, q_xy_m: np.ndarray, eta: np.ndarray | float,
                      d2s: np.ndarray | None = None, d2d: np.ndarray | None = None
                      ) -> np.ndarray:
    """R_d^n = B log2(1 + Theta eta P_s / (d_su^alpha d_ud^alpha)) (Lemma 1)."""
    return physics.rate_bps(sc, downlink_snr(sc, q_xy_m, eta, d2s, d2d))


# --- energy harvesting (eq. 7) ------------------------------------------------------------
def harvest_power_from_input_w(sc: Scenario, input_power_w: np.ndarray) -> np.ndarray:
    """DC power harvested from RF input power by the model of ``harvest.model`` (eq. 7).

    Linear: mu P_in (eq. 7a, :class:`.physics.LinearHarvest`).  Non-linear:
    Xi / (1 - phi) (1 / (1 + exp(-beta P_in + beta nu)) - phi), which is 0 at P_in = 0 and
    tends to Xi (eq. 7b, :class:`.physics.SigmoidHarvest`).  Any other registered
    :class:`.physics.HarvestModel` likewise.
    """
    return physics.harvest_model(sc.harvest_model).power_w(sc, input_power_w)


def harvest_power_w(sc: Scenario, q_xy_m: np.ndarray, d2s: np.ndarray | None = None
                    ) -> np.ndarray:
    """Harvested power while harvesting at position q (per unit time of eq. 7)."""
    return harvest_power_from_input_w(sc, received_power_w(sc, q_xy_m, d2s))


def harvested_energy_j(sc: Scenario, q_xy_m: np.ndarray, tau: np.ndarray,
                       d2s: np.ndarray | None = None, power_w: np.ndarray | None = None
                       ) -> np.ndarray:
    """E_h^n = (1 - tau_n) delta_t P_h(q_n), eq. (7); shape (N + 1,).

    ``power_w``: :func:`harvest_power_w` at q when the caller has it.
    """
    power = harvest_power_w(sc, q_xy_m, d2s) if power_w is None else power_w
    return (1.0 - np.asarray(tau, dtype=float)) * sc.slot_s * power


def consumed_energy_j(sc: Scenario, tau: np.ndarray) -> np.ndarray:
    """Backscatter circuit energy tau_n delta_t P_c per slot (eq. 8)."""
    return np.asarray(tau, dtype=float) * sc.slot_s * sc.circuit_power_w


def energy_margin_j(sc: Scenario, q_xy_m: np.ndarray, tau: np.ndarray,
                    d2s: np.ndarray | None = None, power_w: np.ndarray | None = None
                    ) -> np.ndarray:
    """Per-slot energy-causality margin of eq. (8) / (P1:d), as decided in docs/model.md D3.

    margin_n = E_0 + sum_{i<=n} E_h^i - sum_{i<=n} tau_i delta_t P_c >= 0 for every n.
    Within a slot the UB harvests first and backscatters second, so the constraint for slot n
    includes the energy harvested in slot n.  ``E_0`` is ``buffer.initial_energy_j`` (0 in the
    paper).
    """
    return sc.initial_energy_j + (harvested_energy_j(sc, q_xy_m, tau, d2s, power_w)
                                  - consumed_energy_j(sc, tau)).cumsum()


# --- small-scale fading (eq. 6), for simulation -------------------------------------------
def rician_power_gain(k_linear: float, size, rng: np.random.Generator) -> np.ndarray:
    """Sample |h~|^2 for Rician fading with factor K and E[|h~|^2] = 1 (eq. 6).

    h~ = sqrt(K / (1 + K)) h_bar + sqrt(1 / (1 + K)) h_hat with |h_bar| = 1 (LoS phase
    irrelevant to the power) and h_hat ~ CN(0, 1).
    """
    los = math.sqrt(k_linear / (1.0 + k_linear))
    nlos = math.sqrt(1.0 / (1.0 + k_linear))
    h_hat = (rng.standard_normal(size) + 1j * rng.standard_normal(size)) / math.sqrt(2.0)
    return np.abs(los + nlos * h_hat) ** 2


def straight_line(sc: Scenario) -> np.ndarray:
    """Positions q_0..q_N evenly spaced on the segment q_I -> q_F; shape (N + 1, 2)."""
    s = np.linspace(0.0, 1.0, sc.num_slots + 1)[:, None]
    return (1.0 - s) * sc.start_xy_m + s * sc.end_xy_m


def via_point(sc: Scenario, point_xy_m: np.ndarray) -> np.ndarray:
    """Fly at V_max from q_I to ``point``, hover, and fly back to q_F in time.

    When the detour cannot be flown in T, the point is pulled towards the straight line
    until it can.  Shape (N + 1, 2).  Used by the fixed-trajectory benchmark (LFTra/NLFTra:
    start -> source-destination midpoint -> end) and as the ``via_midpoint`` initial path.
    """
    n = sc.num_slots
    step = sc.step_m
    point = np.asarray(point_xy_m, dtype=float)
    line_mid = 0.5 * (sc.start_xy_m + sc.end_xy_m)
    for shrink in np.linspace(1.0, 0.0, 101):
        target = line_mid + shrink * (point - line_mid)
        k_out = int(math.ceil(np.linalg.norm(target - sc.start_xy_m) / step - 1e-12))
        k_back = int(math.ceil(np.linalg.norm(sc.end_xy_m - target) / step - 1e-12))
        if k_out + k_back <= n:
            break
    else:  # pragma: no cover - shrink = 0 is the straight-line midpoint, always checked
        return straight_line(sc)
    q = np.empty((n + 1, 2))
    out = np.linspace(0.0, 1.0, k_out + 1)[:, None] if k_out > 0 else np.zeros((1, 1))
    q[:k_out + 1] = sc.start_xy_m + out * (target - sc.start_xy_m)
    q[k_out + 1:n - k_back + 1] = target
    back = np.linspace(0.0, 1.0, k_back + 1)[:, None] if k_back > 0 else np.zeros((1, 1))
    q[n - k_back:] = target + back * (sc.end_xy_m - target)
    return q


#: choices of ``benchmark.fixed_path``, the path of the fixed-trajectory benchmark.
FIXED_PATHS = ('vmax_hover', 'evenly_spaced')


def evenly_spaced_via_point(sc: Scenario, point_xy_m: np.ndarray) -> np.ndarray:
    """Evenly spaced positions q_I -> ``point`` -> q_F with no hover; shape (N + 1, 2).

    The construction of the initial trajectory in the public MATLAB code of this research
    line (td2510/Optimization-for-Multiple-UAV-Networks-Block-coordinate-descent-versus-
    Genetic-algorithm-, ``DrawT-Traj-GA/Main_UB.m``): each leg is cut into steps of
    1 / N_seg of its length with N_seg = (N - 1) / 2.  Position n <= m = ceil(N / 2) is
    q_I + min(n / N_seg, 1) (point - q_I), position m + k is
    point + min(k / N_seg, 1) (q_F - point).  For even N (the MATLAB case) the last step of
    each leg is a half step; for odd N the UB spends one slot at ``point``.

    When a step would exceed V_max delta_t (eq. 1), i.e. T is too short for this pace, the
    V_max-and-hover path of :func:`via_point` is returned instead, which always respects it.
    """
    n = sc.num_slots
    point = np.asarray(point_xy_m, dtype=float)
    if n < 2:
        return via_point(sc, point)
    n_seg = 0.5 * (n - 1)
    m = (n + 1) // 2
    legs = (np.linalg.norm(point - sc.start_xy_m), np.linalg.norm(sc.end_xy_m - point))
    if max(legs) / n_seg > sc.step_m * (1.0 + 1e-12):
        return via_point(sc, point)
    q = np.empty((n + 1, 2))
    out = np.minimum(np.arange(m + 1) / n_seg, 1.0)[:, None]
    q[:m + 1] = sc.start_xy_m + out * (point - sc.start_xy_m)
    back = np.minimum(np.arange(1, n - m + 1) / n_seg, 1.0)[:, None]
    q[m + 1:] = point + back * (sc.end_xy_m - point)
    q[0], q[-1] = sc.start_xy_m, sc.end_xy_m
    return q


def fixed_trajectory(sc: Scenario, fixed_path: str = 'vmax_hover') -> np.ndarray:
    """Path of the fixed-trajectory benchmark (LFTra/NLFTra, Table II): q_I -> midpoint -> q_F.

    ``fixed_path`` is ``benchmark.fixed_path``: ``vmax_hover`` (:func:`via_point`: V_max
    out, hover at the source-destination midpoint, V_max back) or ``evenly_spaced``
    (:func:`evenly_spaced_via_point`, no hover).
    """
    if fixed_path == 'vmax_hover':
        return via_point(sc, midpoint(sc))
    if fixed_path == 'evenly_spaced':
        return evenly_spaced_via_point(sc, midpoint(sc))
    raise ValueError('fixed_path must be one of {}, got {!r}'.format(', '.join(FIXED_PATHS),
                                                                     fixed_path))


def midpoint(sc: Scenario) -> np.ndarray:
    """Horizontal midpoint of source and destination."""
    return 0.5 * (sc.source_xy_m + sc.destination_xy_m)
