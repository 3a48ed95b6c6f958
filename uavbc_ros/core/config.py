"""Typed, validated configuration of a UB mission.

One schema (:data:`SCHEMA`) lists every configuration key as a dotted name
(``section.key``) with its type, default, unit, allowed range and description.  The same
names are used by the YAML files (``config/default.yaml``), by ``uavbc ... --set KEY=VALUE``
and by the ROS parameters of the nodes, so a user learns one vocabulary.

The defaults are the values of Sec. V of the paper (Tran et al., arXiv 2011.07955) plus the
modelling decisions of docs/model.md for what the paper leaves open (path-loss exponent 2,
caching coefficient 0.5, demand 2 Mbit, T = 100 s).

Each section of the schema becomes a frozen dataclass with one field per key
(:func:`section_class`): ``cfg.scenario`` is a ``ScenarioSection``, :class:`SolverOptions`
is the ``solver`` section, and :class:`.model.Scenario` is composed of the model sections.

Validation never raises anything but :class:`ConfigError`, whose message names the key and
the allowed range, e.g. ``scenario.altitude_m must be > 0, got -3``.
"""

from __future__ import annotations

import array
import dataclasses
import functools
import keyword
import math
import os
from pathlib import Path
import reprlib
import stat
from typing import Any, ClassVar, Mapping

import yaml

from .errors import ConfigError  # noqa: F401  (defined there, re-exported)

#: Largest configuration file read [bytes].  The pure-Python YAML parser needs about 0.5 s
#: for 64 KiB; config/default.yaml, every key with its comment, is about 5 KB.
MAX_CONFIG_BYTES = 64 * 1024
#: Largest number of YAML values (scalars, lists, mappings) of one document, counted with
#: every alias expanded: a few aliases nested in each other (an "alias bomb") stand for
#: billions of values, and any code that walks or prints the result would not finish.
MAX_YAML_VALUES = 10000
#: Horizontal positions (``xy`` keys) must lie within +-this [m].
XY_LIMIT_M = 1.0e6
#: Largest ``fleet.size``.
MAX_FLEET_SIZE = 16


@dataclasses.dataclass(frozen=True)
class Field:
    """Schema entry of one configuration key.

    ``kind`` is one of ``float``, ``int``, ``bool``, ``str``, ``xy`` (a 2-vector of
    floats), ``xy_list`` (a list of such vectors, possibly empty) or ``float_list`` (a list
    of floats, possibly empty; ``low``/``high`` bound each entry).  ``low``/``high`` bound
    numbers; ``low_open`` and ``high_open`` make the bound strict.  ``choices`` restricts strings.
    """

    kind: str
    default: Any
    description: str
    unit: str = ''
    low: float | None = None
    high: float | None = None
    low_open: bool = False
    high_open: bool = False
    choices: tuple[str, ...] = ()

    def range_text(self) -> str:
        """Human-readable allowed range, used in error messages and docs."""
        if self.choices:
            return 'one of ' + ', '.join(self.choices)
        if self.kind == 'bool':
            return 'true or false'
        parts = []
        if self.low is not None:
            parts.append(('> ' if self.low_open else '>= ') + _num(self.low))
        if self.high is not None:
            parts.append(('< ' if self.high_open else '<= ') + _num(self.high))
        base = {'float': 'a finite number', 'int': 'an integer', 'str': 'a string',
                'xy': 'a list [x, y] of two finite numbers',
                'xy_list': 'a list of points [x, y] of two finite numbers',
                'float_list': 'a list of finite numbers'}[self.kind]
        if self.kind in ('xy', 'xy_list', 'float_list') and parts:
            base += ', each'
        return base + (' ' + ' and '.join(parts) if parts else '')


def _num(value: float) -> str:
    return '{:g}'.format(value)


F = Field
# The schema.  Keys are grouped by section; the section names become attributes of Config.
SCHEMA: dict[str, Field] = {
    # --- geometry and flight (Sec. II, Sec. V) ---
    'scenario.source_xy_m': F('xy', [5.0, 0.0], 'horizontal position w_s of the source',
                              'm', low=-XY_LIMIT_M, high=XY_LIMIT_M),
    'scenario.destination_xy_m': F('xy', [15.0, 0.0],
                                   'horizontal position w_d of the destination', 'm',
                                   low=-XY_LIMIT_M, high=XY_LIMIT_M),
    'scenario.start_xy_m': F('xy', [0.0, 10.0], 'initial UB position q_I (eq. 2)', 'm',
                             low=-XY_LIMIT_M, high=XY_LIMIT_M),
    'scenario.end_xy_m': F('xy', [20.0, 10.0], 'final UB position q_F (eq. 2)', 'm',
                           low=-XY_LIMIT_M, high=XY_LIMIT_M),
    'scenario.altitude_m': F('float', 10.0, 'flight altitude H', 'm', low=0.0, low_open=True,
                             high=10000.0),
    'scenario.duration_s': F('float', 100.0, 'flight time T = N * slot_s', 's', low=0.0,
                             low_open=True, high=1.0e6),
    'scenario.slot_s': F('float', 0.5, 'slot length delta_t', 's', low=0.0, low_open=True,
                         high=3600.0),
    'scenario.max_speed_mps': F('float', 20.0, 'maximum UB speed V_max (eq. 1)', 'm/s',
                                low=0.0, low_open=True, high=1000.0),
    'scenario.max_accel_mps2': F('float', 0.0, 'maximum UB acceleration a_max: '
                                 '|q_{n+1} - 2 q_n + q_{n-1}| <= a_max slot_s^2, at rest at '
                                 'q_I and q_F (docs/model.md D11); 0 = unlimited, as in the '
                                 'paper', 'm/s^2', low=0.0, high=1000.0),
    # --- radio (eqs. 4-6, 14-18, Lemma 1) ---
    'radio.source_power_w': F('float', 5.0, 'source transmit power P_s', 'W', low=0.0,
                              low_open=True, high=1.0e4),
    'radio.ref_gain_db': F('float', -30.0, 'channel power gain omega_0 at 1 m', 'dB',
                           low=-200.0, high=0.0),
    'radio.noise_power_dbw': F('float', -90.0, 'noise power sigma_d^2 at the destination '
                               '(and at the UB when uplink_noise_normalised)', 'dBW',
                               low=-250.0, high=50.0),
    'radio.bandwidth_hz': F('float', 1.0e6, 'system bandwidth B', 'Hz', low=0.0,
                            low_open=True, high=1.0e12),
    'radio.path_loss_exponent': F('float', 2.0, 'path-loss exponent alpha (eq. 5; not '
                                  'given in the paper)', '', low=1.0, high=6.0),
    'radio.uplink_noise_normalised': F('bool', True, 'divide the uplink SNR by the noise '
                                       'power (docs/model.md D1); false takes gamma_u = '
                                       'P_s |h_su|^2 literally', ''),
    # --- backscatter (eqs. 11-14) ---
    'backscatter.eta_max': F('float', 0.5, 'maximum reflection coefficient eta_max (P1:h)',
                             '', low=0.0, high=1.0, low_open=True, high_open=True),
    'backscatter.circuit_power_w': F('float', 1.0e-6, 'backscatter circuit power P_c', 'W',
                                     low=0.0, high=1.0),
    # --- energy harvesting (eq. 7) ---
    'harvest.model': F('str', 'linear', 'energy-harvesting model: linear (eq. 7a) or '
                       'nonlinear sigmoid (eq. 7b)', '', choices=('linear', 'nonlinear')),
    'harvest.efficiency': F('float', 0.9, 'linear EH efficiency mu (eq. 7a)', '', low=0.0,
                            high=1.0, low_open=True),
    'harvest.max_power_w': F('float', 2.8e-3, 'saturation power Xi of the sigmoid model '
                             '(eq. 7b)', 'W', low=0.0, low_open=True, high=1.0e3),
    'harvest.beta': F('float', 1500.0, 'sigmoid steepness beta (eq. 7b)', '1/W', low=0.0,
                      low_open=True, high=1.0e9),
    'harvest.nu': F('float', 0.0022, 'sigmoid turn-on power nu (eq. 7b)', 'W', low=0.0,
                    high=1.0e3),
    # --- caching (Sec. II-C) ---
    'cache.sigma': F('float', 0.5, 'cached fraction sigma of the requested file', '',
                     low=0.0, high=1.0),
    'cache.demand_bits': F('float', 2.0e6, 'demand S of the destination (P1:c)', 'bit',
                           low=0.0, high=1.0e15),
    # --- energy buffer of the UB (execution and replanning) ---
    'buffer.initial_energy_j': F('float', 0.0, 'energy stored at mission start (the paper '
                                 'assumes 0)', 'J', low=0.0, high=1.0e6),
    'buffer.capacity_j': F('float', 1.0, 'capacity of the energy buffer', 'J', low=0.0,
                           low_open=True, high=1.0e6),
    # --- solver (Algorithms 1 and 2) ---
    'solver.tolerance': F('float', 1.0e-4, 'BCD stops when the relative objective change is '
                          'below this (epsilon)', '', low=0.0, low_open=True, high=1.0),
    'solver.patience': F('int', 3, 'stop when the relative change stays below tolerance for '
                         "this many iterations in a row (1 is the paper's rule; SCA can "
                         'plateau briefly)', '', low=1, high=100),
    'solver.converged_tolerance': F('float', 1.0e-6, 'a relative change below this stops the '
                                    'BCD at once, whatever solver.patience (the SCA has '
                                    'converged; 0 disables)', '', low=0.0, high=1.0),
    'solver.replan_patience': F('int', 1, 'solver.patience of a warm-started replan (its '
                                'start is the previous optimum moved to the current state, so '
                                "the paper's rule, 1, suffices)", '', low=1, high=100),
    'solver.replan_method': F('str', 'bcd', 'trajectory block of a warm-started replan: '
                              "bcd (the paper's q step, about a third of the joint step's "
                              'cost and as good from a warm start, CHANGELOG.md performance '
                              'item 16) or joint',
                              '', choices=('bcd', 'joint')),
    'solver.max_iterations': F('int', 50, 'BCD iteration limit', '', low=1, high=10000),
    'solver.tau_method': F('str', 'exact', 'tau step: exact LP optimum of P1^tau/P2^tau, or '
                           'closed_form (Theorem 1 / Proposition 1, eqs. 23 and 56)', '',
                           choices=('exact', 'closed_form')),
    'solver.eta_method': F('str', 'exact', 'eta step: exact convex optimum of P1.1^eta, or '
                           'closed_form (Theorem 2, eq. 45)', '',
                           choices=('exact', 'closed_form')),
    'solver.initial_trajectory': F('str', 'multi_start', 'initial path of the BCD: straight '
                                   '(q_I -> q_F), via_midpoint (to the source-destination '
                                   'midpoint and back), via_source, via_best_rate (to the '
                                   'point of highest backscatter rate), or multi_start (run '
                                   'from all four, keep the best plan)', '',
                                   choices=('straight', 'via_midpoint', 'via_source',
                                            'via_best_rate', 'multi_start')),
    'solver.method': F('str', 'joint', "trajectory block of the BCD: bcd is the paper's "
                       'Algorithm 1/2 (q with tau fixed, P1.2^q / P2.2^q); joint widens it to '
                       '(q, tau) together by SCA (docs/model.md), then the exact tau and eta '
                       'steps follow as in the paper', '', choices=('joint', 'bcd')),
    'solver.backend': F('str', 'slot_ipm', 'solver of the trajectory and joint steps: '
                        'slot_ipm (compiled interior-point method over the slot structure, '
                        'Clarabel when it does not converge or is not built; fastest), '
                        'clarabel (matrices assembled directly), or the cvxpy models '
                        'cvxpy_clarabel / cvxpy_ecos (reference formulations)', '',
                        choices=('slot_ipm', 'clarabel', 'cvxpy_clarabel', 'cvxpy_ecos')),
    'solver.trust_region_m': F('float', 0.0, 'per-iteration bound on how far any waypoint '
                               'may move in one trajectory step; 0 disables it', 'm',
                               low=0.0, high=1.0e6),
    'solver.time_limit_s': F('float', 60.0, 'wall-clock limit of one plan; the best plan so '
                             'far is returned when it is reached', 's', low=0.0,
                             low_open=True, high=1.0e5),
    'solver.threads': F('int', 2, 'threads on which the runs of a multi-start portfolio are '
                        'solved side by side (Clarabel releases the GIL); 1 runs them one '
                        'after another, with the same result', '', low=1, high=64),
    'solver.warm_start': F('bool', True, 'start each joint step of the slot_ipm backend from '
                           "the multipliers of the run's previous one (about 40 % fewer "
                           'interior-point iterations); false starts every step cold', ''),
    # --- benchmark schemes (Table II) ---
    'benchmark.fixed_path': F('str', 'vmax_hover', 'path of the fixed-trajectory benchmark '
                              '(LFTra/NLFTra) via the source-destination midpoint: vmax_hover '
                              '(fly at V_max, hover at the midpoint, fly back) or evenly_spaced '
                              '(evenly spaced positions over (N - 1) / 2 slots per leg, no '
                              'hover, as in the MATLAB code of this research line)', '',
                              choices=('vmax_hover', 'evenly_spaced')),
    # --- simulated channel (channel_sim node) ---
    'channel.fading': F('str', 'none', 'small-scale fading of the simulated channel: none '
                        '(Lemma 1 rates exactly) or rician (eq. 6)', '',
                        choices=('none', 'rician')),
    'channel.rician_k_db': F('float', 10.0, 'Rician factor K of the simulated channel', 'dB',
                             low=-50.0, high=100.0),
    'channel.seed': F('int', 0, 'seed of the simulated fading', '', low=0, high=2**31 - 1),
    # --- fleet of UBs sharing the source and the destination (docs/model.md, Fleets) ---
    'fleet.size': F('int', 1, 'number K of UBs planned jointly (1: the single-UB problem of '
                    'the paper, exactly)', '', low=1, high=MAX_FLEET_SIZE),
    'fleet.start_xy_m': F('xy_list', [], 'initial position q_I of each UB, one [x, y] per UB '
                          '(K entries); empty: UB 0 at scenario.start_xy_m, UB k offset by '
                          'k * 2 * fleet.min_separation_m to the right of the flight '
                          'direction', 'm', low=-XY_LIMIT_M, high=XY_LIMIT_M),
    'fleet.end_xy_m': F('xy_list', [], 'final position q_F of each UB, one [x, y] per UB '
                        '(K entries); empty: from scenario.end_xy_m as fleet.start_xy_m',
                        'm', low=-XY_LIMIT_M, high=XY_LIMIT_M),
    'fleet.min_separation_m': F('float', 2.0, 'minimum horizontal distance d_min between '
                                'any two UBs at every slot start; 0: no separation '
                                'constraint', 'm', low=0.0, high=1.0e4),
    'fleet.cache_sigma': F('float_list', [], 'cached fraction sigma_k of the file held by '
                           'each UB (K entries, distinct parts of the file, sum <= 1); '
                           'empty: cache.sigma / K each', '', low=0.0, high=1.0),
}
del F

SECTIONS = tuple(dict.fromkeys(key.split('.')[0] for key in SCHEMA))


def default_values() -> dict[str, Any]:
    """Return the flat ``{dotted_key: default}`` mapping of the schema (fresh copies)."""
    return {key: _copy(field.default) for key, field in SCHEMA.items()}


def _copy(value: Any) -> Any:
    return [list(v) if isinstance(v, list) else v for v in value] \
        if isinstance(value, list) else value


_SHORT = reprlib.Repr()
_SHORT.maxlevel, _SHORT.maxlist, _SHORT.maxtuple, _SHORT.maxarray = 2, 4, 4, 4
_SHORT.maxdict, _SHORT.maxset, _SHORT.maxstring, _SHORT.maxother = 4, 4, 60, 40
_SHORT.maxlong = 40
#: Longest repr put into a message [characters].
SHORT_REPR_CHARS = 100


def short_repr(value: Any) -> str:
    """Return the repr of ``value`` cut to a few dozen characters, for one-line error messages.

    The whole repr is never built: a value of a YAML document can be a list nested in
    itself through aliases, whose full repr would not fit in memory (``reprlib`` stops at
    a fixed depth and length).
    """
    try:
        text = _SHORT.repr(value)
    except Exception:  # noqa: BLE001 - any repr failure (e.g. int too long to print)
        return '<{} value>'.format(type(value).__name__)
    return text if len(text) <= SHORT_REPR_CHARS else text[:SHORT_REPR_CHARS - 3] + '...'


#: Sequence types accepted for ``xy`` keys; rclpy passes double-array parameters as
#: ``array.array('d', ...)``.
_SEQUENCES = (list, tuple, array.array)


def coerce_value(key: str, value: Any) -> Any:
    """Convert ``value`` to the schema type of ``key`` and check its range.

    Raises
    ------
    ConfigError
        naming the key and the allowed range when the key is unknown or the value invalid.

    """
    if key not in SCHEMA:
        section = key.split('.')[0] if isinstance(key, str) else None
        if section in SECTIONS:
            raise ConfigError('unknown configuration key {} (keys of section {}: {})'.format(
                short_repr(key), section, ', '.join(k.split('.', 1)[1] for k in SCHEMA
                                                    if k.startswith(section + '.'))))
        raise ConfigError('unknown configuration key {} (known sections: {})'.format(
            short_repr(key), ', '.join(SECTIONS)))
    field = SCHEMA[key]

    def bad() -> ConfigError:
        return ConfigError('{} must be {}, got {}'.format(
            key, field.range_text(), short_repr(value)))
    if field.kind == 'bool':
        if isinstance(value, bool):
            return value
        if isinstance(value, str) and value.lower() in ('true', 'false'):
            return value.lower() == 'true'
        raise bad()
    if field.kind == 'str':
        if not isinstance(value, str) or (field.choices and value not in field.choices):
            raise bad()
        return value
    if field.kind == 'int':
        if isinstance(value, bool):
            raise bad()
        if isinstance(value, float) and value.is_integer():
            value = int(value)
        if isinstance(value, str):
            try:
                value = int(value)
            except ValueError:
                raise bad() from None
        if not isinstance(value, int):
            raise bad()
        try:
            _check_range(key, field, float(value), value)
        except OverflowError:
            raise bad() from None
        return value
    if field.kind == 'float':
        number = _to_float(value)
        if number is None:
            raise bad()
        _check_range(key, field, number, value)
        return number
    if field.kind == 'xy':
        if isinstance(value, str):
            value = _parse_list(value)
        if not isinstance(value, _SEQUENCES) or len(value) != 2:
            raise bad()
        pair = [_to_float(v) for v in value]
        if any(v is None for v in pair):
            raise bad()
        for number in pair:
            _check_range(key, field, number, value)
        return pair
    if field.kind in ('xy_list', 'float_list'):
        return _coerce_list(key, field, value, bad)
    raise AssertionError('unhandled kind ' + field.kind)  # pragma: no cover


#: Most entries of an ``xy_list`` / ``float_list`` value.
MAX_LIST_ENTRIES = 1000


def _coerce_list(key: str, field: Field, value: Any, bad) -> list:
    """Return the ``xy_list`` ([[x, y], ...]) or ``float_list`` value, each entry checked."""
    if isinstance(value, str):
        value = _parse_list(value, 20000)
    if not isinstance(value, _SEQUENCES) or len(value) > MAX_LIST_ENTRIES:
        raise bad()
    out = []
    for entry in value:
        if field.kind == 'xy_list':
            if not isinstance(entry, _SEQUENCES) or len(entry) != 2:
                raise bad()
            item = [_to_float(v) for v in entry]
            numbers = item
        else:
            item = _to_float(entry)
            numbers = [item]
        if any(v is None for v in numbers):
            raise bad()
        for number in numbers:
            _check_range(key, field, number, value)
        out.append(item)
    return out


def _parse_list(text: str, limit: int = 1000) -> Any:
    if len(text) > limit:   # "[x, y]" of two numbers; anything longer is not one
        return None
    try:
        return yaml.safe_load(text)
    except (yaml.YAMLError, ValueError, RecursionError):
        return None


def _to_float(value: Any) -> float | None:
    if isinstance(value, bool):
        return None
    if isinstance(value, str):
        try:
            value = float(value)
        except ValueError:
            return None
    if not isinstance(value, (int, float)):
        return None
    try:
        number = float(value)
    except OverflowError:
        return None
    return number if math.isfinite(number) else None


def _check_range(key: str, field: Field, number: float, raw: Any) -> None:
    ok = True
    if field.low is not None:
        ok &= number > field.low if field.low_open else number >= field.low
    if field.high is not None:
        ok &= number < field.high if field.high_open else number <= field.high
    if not ok:
        raise ConfigError('{} must be {}, got {}'.format(key, field.range_text(),
                                                         short_repr(raw)))


class Section:
    """Base of the section dataclasses: one frozen dataclass per section of :data:`SCHEMA`.

    :func:`section_class` generates each subclass from the schema: one field per key of the
    section, named as the key without its section (``altitude_m`` for
    ``scenario.altitude_m``), with the schema default and the dotted key in the field's
    ``metadata['key']``.  ``cfg.<section>`` is an instance (``cfg.scenario.altitude_m``),
    :class:`SolverOptions` is the ``solver`` section and the planning problem
    (:class:`.model.Scenario`) is composed of the model sections.  Construction does not
    validate: a :class:`Config` validates its values, and code may build a section with
    values outside the schema (a toy model in a test).
    """

    #: name of the section (``scenario``, ``radio``, ...)
    section: ClassVar[str] = ''

    @classmethod
    def from_config(cls, cfg: 'Config') -> 'Section':
        """Return the values of ``cfg`` for the keys of this section (copies)."""
        return cls(**{f.name: cfg.get(f.metadata['key']) for f in dataclasses.fields(cls)})

    @classmethod
    def keys(cls) -> dict[str, str]:
        """``{field name: dotted configuration key}`` of this section's fields."""
        return {f.name: f.metadata['key'] for f in dataclasses.fields(cls)}

    def __getattr__(self, item: str) -> Any:
        # only reached when the attribute does not exist
        if item.startswith('__'):
            raise AttributeError(item)      # copy / pickle probes
        raise AttributeError('{}.{} is not a configuration key'.format(self.section, item))


#: Python type of the values of each :attr:`Field.kind`.
KIND_TYPES: dict[str, Any] = {'float': float, 'int': int, 'bool': bool, 'str': str,
                              'xy': list[float], 'xy_list': list[list[float]],
                              'float_list': list[float]}
#: Keys of other sections that a section class carries as well: the planner's options
#: (:class:`SolverOptions`, the ``solver`` section) include the path of the
#: fixed-trajectory benchmark, whose key is ``benchmark.fixed_path``.
SECTION_EXTRA_KEYS: dict[str, tuple[str, ...]] = {'solver': ('benchmark.fixed_path',)}
#: Class names other than ``<Section>Section``.
SECTION_CLASS_NAMES: dict[str, str] = {'solver': 'SolverOptions'}


def section_class(section: str) -> type:
    """Generate the frozen dataclass of ``section`` from :data:`SCHEMA`.

    One field per key of the section (in schema order), then the keys of
    :data:`SECTION_EXTRA_KEYS`; each field has the type of its kind (:data:`KIND_TYPES`),
    the schema default (a fresh copy for lists) and ``metadata = {'key': dotted key}``.
    The constructor takes keywords only.

    Raises
    ------
    ValueError
        when the section has no key, or two keys would give the same field name or a name
        that is not a Python identifier (a schema edit that cannot become a dataclass).

    """
    keys = [k for k in SCHEMA if k.split('.', 1)[0] == section]
    if not keys:
        raise ValueError('configuration section {!r} has no key'.format(section))
    keys += SECTION_EXTRA_KEYS.get(section, ())
    fields, lines = [], []
    for key in keys:
        name, entry = key.split('.', 1)[1], SCHEMA[key]
        if not name.isidentifier() or keyword.iskeyword(name) or \
                any(name == f[0] for f in fields):
            raise ValueError('configuration key {} cannot be a field of the {} section '
                             'class'.format(key, section))
        meta = {'key': key}
        if isinstance(entry.default, list):
            spec = dataclasses.field(default_factory=functools.partial(_copy, entry.default),
                                     metadata=meta)
        else:
            spec = dataclasses.field(default=entry.default, metadata=meta)
        fields.append((name, KIND_TYPES.get(entry.kind, Any), spec))
        lines.append('{}{}: {}'.format(name, ' [{}]'.format(entry.unit) if entry.unit else '',
                                       entry.description))
    name = SECTION_CLASS_NAMES.get(section,
                                   ''.join(p.title() for p in section.split('_')) + 'Section')
    doc = 'The ``{}`` keys of the configuration (generated from the schema).\n\n{}'.format(
        section, '\n'.join(lines))
    # keyword-only: a key added to the schema would shift positional arguments
    cls = dataclasses.make_dataclass(name, fields, bases=(Section,), frozen=True,
                                     kw_only=True,
                                     namespace={'section': section, '__doc__': doc})
    cls.__module__ = __name__       # picklable: the class is a global of this module
    return cls


def _check_defaults() -> None:
    """Every schema default is a valid value of its key, of the type validation returns."""
    for key, entry in SCHEMA.items():
        value = coerce_value(key, entry.default)
        if value != entry.default or type(value) is not type(entry.default):
            raise ValueError('schema default of {} is {!r}, validated it is {!r}'.format(
                key, entry.default, value))


_check_defaults()
#: ``{section: its dataclass}`` for every section of :data:`SCHEMA`; each class is also a
#: global of this module under its name (``ScenarioSection``, ``RadioSection``, ...).
SECTION_CLASSES: dict[str, type] = {section: section_class(section) for section in SECTIONS}
globals().update({cls.__name__: cls for cls in SECTION_CLASSES.values()})
#: Options of the planner: the ``solver`` section, plus ``fixed_path``
#: (``benchmark.fixed_path``).  Its defaults are the schema's, so ``Planner().plan(sc)``
#: runs the same algorithm as ``uavbc plan`` on the default configuration.
SolverOptions = SECTION_CLASSES['solver']


class Config:
    """A complete, validated configuration (every key of :data:`SCHEMA` present).

    Build with :func:`load_config` or :meth:`Config.from_flat`.  ``cfg.<section>`` is the
    section's dataclass (:data:`SECTION_CLASSES`) holding a copy of its values:
    ``cfg.scenario.altitude_m``.  Instances are immutable; :meth:`replace` returns a copy.
    """

    __slots__ = ('_flat',)

    def __init__(self, flat: Mapping[str, Any]):
        object.__setattr__(self, '_flat', dict(flat))

    def __setattr__(self, key: str, value: Any) -> None:
        raise AttributeError('Config is immutable; use replace()')

    def __getattr__(self, section: str) -> Section:
        cls = SECTION_CLASSES.get(section)
        if cls is None:
            raise AttributeError(section)
        return cls.from_config(self)

    def __eq__(self, other: object) -> bool:
        return isinstance(other, Config) and self._flat == other._flat

    def __hash__(self) -> int:
        return hash(repr(sorted(self._flat.items())))

    def __reduce__(self):
        # The default protocol restores __slots__ with setattr, which Config forbids.
        return (Config, (self._flat,))

    def __repr__(self) -> str:
        return 'Config({!r})'.format(self._flat)

    @classmethod
    def from_flat(cls, overrides: Mapping[str, Any] | None = None) -> 'Config':
        """Defaults updated by validated ``{dotted_key: value}`` overrides."""
        flat = default_values()
        for key, value in (overrides or {}).items():
            flat[key] = coerce_value(key, value)
        cfg = cls(flat)
        cfg.validate()
        return cfg

    def get(self, key: str) -> Any:
        """Value of a dotted key."""
        if key not in self._flat:
            raise ConfigError('unknown configuration key {}'.format(short_repr(key)))
        return _copy(self._flat[key])

    def flat(self) -> dict[str, Any]:
        """All values as ``{dotted_key: value}``."""
        return {k: _copy(v) for k, v in self._flat.items()}

    def nested(self) -> dict[str, dict[str, Any]]:
        """All values nested by section, as written to YAML and JSON."""
        out: dict[str, dict[str, Any]] = {s: {} for s in SECTIONS}
        for key, value in self._flat.items():
            section, name = key.split('.', 1)
            out[section][name] = _copy(value)
        return out

    def replace(self, **overrides: Any) -> 'Config':
        """Copy with overrides given as ``section__key=value`` or a dict via from_flat."""
        flat = self.flat()
        for key, value in overrides.items():
            dotted = key.replace('__', '.', 1)
            flat[dotted] = coerce_value(dotted, value)
        cfg = Config(flat)
        cfg.validate()
        return cfg

    def updated(self, overrides: Mapping[str, Any]) -> 'Config':
        """Copy with ``{dotted_key: value}`` overrides, validated."""
        flat = self.flat()
        for key, value in overrides.items():
            flat[key] = coerce_value(key, value)
        cfg = Config(flat)
        cfg.validate()
        return cfg

    # --- derived quantities -------------------------------------------------------------
    @property
    def num_slots(self) -> int:
        """N = T / delta_t (validated to be a whole number)."""
        return int(round(self._flat['scenario.duration_s'] / self._flat['scenario.slot_s']))

    def validate(self) -> None:
        """Cross-key checks that single-key ranges cannot express."""
        duration = self._flat['scenario.duration_s']
        slot = self._flat['scenario.slot_s']
        ratio = duration / slot
        if abs(ratio - round(ratio)) > 1e-9 * max(1.0, ratio) or round(ratio) < 1:
            raise ConfigError(
                'scenario.duration_s must be a whole number (>= 1) of scenario.slot_s slots, '
                'got duration_s={:g} and slot_s={:g} ({:g} slots)'.format(duration, slot,
                                                                          ratio))
        if round(ratio) > 200000:
            raise ConfigError('scenario.duration_s / scenario.slot_s must be <= 200000 slots, '
                              'got {:g}'.format(ratio))
        initial = self._flat['buffer.initial_energy_j']
        capacity = self._flat['buffer.capacity_j']
        if initial > capacity:
            raise ConfigError('buffer.initial_energy_j must be <= buffer.capacity_j = {:g} J, '
                              'got {:g}'.format(capacity, initial))


def _check_section_names() -> None:
    """No section is named as an attribute of Config (``cfg.<section>`` would not reach it)."""
    shadowed = [section for section in SECTIONS if hasattr(Config, section)]
    if shadowed:
        raise ValueError('configuration sections named as attributes of Config: {}'.format(
            ', '.join(shadowed)))


_check_section_names()


def _flatten(data: Any, source: str) -> dict[str, Any]:
    """Turn nested ``{section: {key: value}}`` (or dotted keys) into a flat dict."""
    if data is None:
        return {}
    if not isinstance(data, dict):
        raise ConfigError('{}: expected a mapping of sections, got {}'.format(
            source, type(data).__name__))
    flat: dict[str, Any] = {}
    for section, body in data.items():
        if not isinstance(section, str):
            raise ConfigError('{}: section names must be strings, got {}'.format(
                source, short_repr(section)))
        if '.' in section:
            flat[section] = body
            continue
        if section not in SECTIONS:
            raise ConfigError('{}: unknown configuration section {} (known: {})'.format(
                source, short_repr(section), ', '.join(SECTIONS)))
        if body is None:
            continue  # a section whose keys are all commented out
        if not isinstance(body, dict):
            raise ConfigError('{}: section {!r} must be a mapping of keys, got {}'.format(
                source, section, short_repr(body)))
        for name, value in body.items():
            flat['{}.{}'.format(section, name)] = value
    return flat


class _ConfigLoader(yaml.SafeLoader):
    """yaml.SafeLoader (no tags beyond the YAML core schema, nothing is run).

    :func:`load_yaml_document` composes the document with it, checks the node graph
    (:func:`_check_nodes`) and only then constructs Python objects.
    """


class _YamlLimit(Exception):
    """A YAML document breaks a limit of :func:`_check_nodes`; the message says which."""


_MERGE_TAG = 'tag:yaml.org,2002:merge'


def _check_nodes(root: yaml.Node) -> None:
    """Refuse duplicate mapping keys and documents that expand to too many values.

    Counts every node as often as aliases make it appear (a node reached through k aliases
    counts k times) and stops at :data:`MAX_YAML_VALUES`; a node that contains itself
    (``&a [*a]``) is refused.  A key given twice in one mapping is named with its dotted
    path and both lines (PyYAML would keep the last one silently; a duplicated section
    would drop the first one's keys).
    """
    sizes: dict[int, int] = {}
    active: set[int] = set()

    def size(node: yaml.Node, path: str) -> int:
        ident = id(node)
        if ident in sizes:
            return sizes[ident]
        if ident in active:
            raise _YamlLimit('an alias refers to a value that contains it')
        active.add(ident)
        total = 1
        if isinstance(node, yaml.SequenceNode):
            for item in node.value:
                total += size(item, path)
                if total > MAX_YAML_VALUES:
                    break
        elif isinstance(node, yaml.MappingNode):
            seen: dict[str, int] = {}
            for key_node, value_node in node.value:
                name = None
                if isinstance(key_node, yaml.ScalarNode) and key_node.tag != _MERGE_TAG:
                    name = key_node.value
                    line = key_node.start_mark.line + 1
                    if name in seen:
                        what = 'section' if not path else 'key'
                        raise _YamlLimit('{} {} is given twice (lines {} and {})'.format(
                            what, short_repr(path + name), seen[name], line))
                    seen[name] = line
                child = path + (name + '.' if name is not None else '?.')
                total += size(key_node, child) + size(value_node, child)
                if total > MAX_YAML_VALUES:
                    break
        active.discard(ident)
        if total > MAX_YAML_VALUES:
            raise _YamlLimit('more than {} values with its aliases expanded'.format(
                MAX_YAML_VALUES))
        sizes[ident] = total
        return total

    size(root, '')


def load_yaml_document(text: str, source: str) -> Any:
    """Parse one YAML document of a configuration (safe schema, bounded, no duplicates).

    Raises
    ------
    ConfigError
        naming ``source`` (and the line, the duplicate key or the limit) when the text is
        not valid YAML, repeats a key, or expands beyond :data:`MAX_YAML_VALUES` values.

    """
    loader = _ConfigLoader(text)
    try:
        node = loader.get_single_node()
        if node is None:
            return None
        _check_nodes(node)
        return loader.construct_document(node)
    except yaml.YAMLError as err:
        mark = getattr(err, 'problem_mark', None)
        where = ' at line {}'.format(mark.line + 1) if mark is not None else ''
        raise ConfigError('{} is not valid YAML{}'.format(source, where)) from None
    except _YamlLimit as err:
        raise ConfigError('{}: {}'.format(source, err)) from None
    except RecursionError:
        raise ConfigError('{}: values nested too deeply'.format(source)) from None
    except ValueError as err:       # e.g. an integer of more than 4300 digits
        raise ConfigError('{}: {}'.format(source, short_repr(str(err))[1:-1])) from None
    finally:
        loader.dispose()


def _read_bounded(path: Path) -> bytes:
    """Content of the regular file ``path``, at most :data:`MAX_CONFIG_BYTES` bytes.

    Opened non-blocking, so a FIFO cannot hang the open; devices (``/dev/zero``,
    ``/dev/urandom``), directories and other non-regular files are refused before a
    byte is read.
    """
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK | getattr(os, 'O_CLOEXEC', 0))
    except FileNotFoundError:
        raise ConfigError('config file {} does not exist'.format(path)) from None
    except OSError as err:
        raise ConfigError('cannot read config file {}: {}'.format(
            path, err.strerror or err)) from None
    try:
        info = os.fstat(fd)
        if not stat.S_ISREG(info.st_mode):
            kind = 'a directory' if stat.S_ISDIR(info.st_mode) else 'not a regular file'
            raise ConfigError('cannot read config file {}: {} (a config file must be a '
                              'regular file of at most {} bytes)'.format(
                                  path, kind, MAX_CONFIG_BYTES))
        if info.st_size > MAX_CONFIG_BYTES:
            raise ConfigError('cannot read config file {}: {} bytes, at most {} are '
                              'allowed'.format(path, info.st_size, MAX_CONFIG_BYTES))
        chunks, left = [], MAX_CONFIG_BYTES + 1
        while left > 0:
            chunk = os.read(fd, left)
            if not chunk:
                break
            chunks.append(chunk)
            left -= len(chunk)
    except OSError as err:
        raise ConfigError('cannot read config file {}: {}'.format(
            path, err.strerror or err)) from None
    finally:
        os.close(fd)
    data = b''.join(chunks)
    if len(data) > MAX_CONFIG_BYTES:     # the file grew while it was read
        raise ConfigError('cannot read config file {}: more than {} bytes, at most {} are '
                          'allowed'.format(path, MAX_CONFIG_BYTES, MAX_CONFIG_BYTES))
    return data


def read_config_file(path: str | Path) -> dict[str, Any]:
    """Read a YAML config file (any subset of keys) into a flat dict, not yet validated.

    The file must be a regular file of at most :data:`MAX_CONFIG_BYTES` bytes of UTF-8
    (other files are refused before they are read); the YAML must not repeat a key and
    must not expand beyond :data:`MAX_YAML_VALUES` values.
    """
    path = Path(path)
    raw = _read_bounded(path)
    try:
        text = raw.decode('utf-8')
    except UnicodeDecodeError as err:
        raise ConfigError('cannot read config file {}: not UTF-8 text ({})'.format(
            path, err.reason)) from None
    data = load_yaml_document(text, 'config file {}'.format(path))
    return _flatten(data, str(path))


def parse_set_options(items: list[str] | None) -> dict[str, Any]:
    """Parse ``--set KEY=VALUE`` strings; values are YAML scalars or lists."""
    flat: dict[str, Any] = {}
    for item in items or []:
        if '=' not in item:
            raise ConfigError('--set expects KEY=VALUE, got {}'.format(short_repr(item)))
        key, text = item.split('=', 1)
        key = key.strip()
        try:
            value = yaml.safe_load(text) if text.strip() else text
        except yaml.YAMLError:
            value = text
        flat[key] = value
    return flat


def load_config(path: str | Path | None = None, sets: list[str] | None = None,
                overrides: Mapping[str, Any] | None = None) -> Config:
    """Defaults, then the YAML file at ``path``, then ``--set`` strings, then ``overrides``."""
    flat: dict[str, Any] = {}
    if path is not None:
        flat.update(read_config_file(path))
    flat.update(parse_set_options(sets))
    flat.update(overrides or {})
    return Config.from_flat(flat)


def default_yaml_text() -> str:
    """Return the defaults as a YAML document nested by section (as in config/default.yaml)."""
    return yaml.safe_dump(Config.from_flat().nested(), sort_keys=False,
                          default_flow_style=None)
