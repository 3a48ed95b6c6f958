"""The scalars of the compiled candidate kernel, defined once, by name.

``_plan_candidate.c`` (the planner's line-search candidates, :mod:`..candidate`) evaluates
the path loss, the rates and the harvest models of :mod:`.channel` and :mod:`.harvest`
itself, from one array of doubles.  :data:`CANDIDATE_PARAMETERS` is that array's layout:
its C index name, its name and how it is computed from the Scenario.  The C side of it,
the X-macro ``PLAN_CANDIDATE_PARAMETERS`` and the harvest model codes of
``plan_candidate.h``, is generated from this module (``scripts/gen_kernel_layout.py``;
test_candidate.py checks that the header is up to date, and the library reports its names
at load time, which :func:`parameter_array` checks).

Each value uses the Python expression the numpy code evaluates, so that the compiled
arithmetic starts from the same bits.
"""

from __future__ import annotations

from typing import Callable, NamedTuple

import numpy as np

from .harvest import harvest_model, HARVEST_MODELS


class Parameter(NamedTuple):
    """One scalar of the kernel: C index name, name, value from a Scenario."""

    c_id: str
    name: str
    value: Callable


def _harvest(key: str) -> Callable:
    return lambda sc: harvest_model(sc.harvest_model).kernel_values(sc).get(key, 0.0)


#: The kernel's parameter array, in order.
CANDIDATE_PARAMETERS = (
    Parameter('P_ALT2', 'altitude_m2', lambda sc: sc.altitude_m ** 2),
    Parameter('P_SX', 'source_x_m', lambda sc: sc.source_xy_m[0]),
    Parameter('P_SY', 'source_y_m', lambda sc: sc.source_xy_m[1]),
    Parameter('P_DX', 'destination_x_m', lambda sc: sc.destination_xy_m[0]),
    Parameter('P_DY', 'destination_y_m', lambda sc: sc.destination_xy_m[1]),
    Parameter('P_HALF_ALPHA', 'half_alpha', lambda sc: sc.path_loss_exponent / 2.0),
    Parameter('P_NEG_HALF_ALPHA', 'neg_half_alpha', lambda sc: -sc.path_loss_exponent / 2.0),
    Parameter('P_REF_GAIN', 'ref_gain', lambda sc: sc.ref_gain),
    Parameter('P_SOURCE_POWER', 'source_power_w', lambda sc: sc.source_power_w),
    Parameter('P_UPLINK_NOISE', 'uplink_noise_w', lambda sc: sc.uplink_noise_w),
    Parameter('P_BANDWIDTH', 'bandwidth_hz', lambda sc: sc.bandwidth_hz),
    Parameter('P_SLOT', 'slot_s', lambda sc: sc.slot_s),
    Parameter('P_SLOT_B', 'slot_bandwidth', lambda sc: sc.slot_s * sc.bandwidth_hz),
    Parameter('P_HARVEST_MODEL', 'harvest_model',
              lambda sc: harvest_model(sc.harvest_model).kernel_code),
    Parameter('P_EFFICIENCY', 'efficiency', _harvest('efficiency')),
    Parameter('P_NEG_BETA', 'neg_beta_per_w', _harvest('neg_beta_per_w')),
    Parameter('P_BETA_NU', 'beta_nu', _harvest('beta_nu')),
    Parameter('P_H_SCALE', 'harvest_scale_w', _harvest('harvest_scale_w')),
    Parameter('P_PHI', 'sigmoid_phi', _harvest('sigmoid_phi')),
    Parameter('P_SLOT_PC', 'slot_circuit_j', lambda sc: sc.slot_s * sc.circuit_power_w),
    Parameter('P_CIRCUIT', 'circuit_power_w', lambda sc: sc.circuit_power_w),
    Parameter('P_INITIAL', 'initial_energy_j', lambda sc: sc.initial_energy_j),
    Parameter('P_CACHE', 'cache_budget_bits', lambda sc: sc.cache_budget_bits),
    Parameter('P_THETA', 'theta', lambda sc: sc.theta),
    Parameter('P_THETA_PS', 'theta_source_power_w',
              lambda sc: sc.theta * 1.0 * sc.source_power_w),
    Parameter('P_ETA_MAX', 'eta_max', lambda sc: sc.eta_max),
    Parameter('P_STEP', 'step_m', lambda sc: sc.step_m),
    Parameter('P_START_X', 'start_x_m', lambda sc: sc.start_xy_m[0]),
    Parameter('P_START_Y', 'start_y_m', lambda sc: sc.start_xy_m[1]),
    Parameter('P_END_X', 'end_x_m', lambda sc: sc.end_xy_m[0]),
    Parameter('P_END_Y', 'end_y_m', lambda sc: sc.end_xy_m[1]),
)

#: The parameter names, in the order of the array.
PARAMETER_NAMES = tuple(p.name for p in CANDIDATE_PARAMETERS)


def kernel_models() -> dict[str, float]:
    """Return the harvest models the kernel implements: ``harvest.model`` name -> kernel code."""
    return {name: model.kernel_code for name, model in HARVEST_MODELS.items()
            if model.kernel_code is not None}


def parameter_values(sc) -> dict[str, float]:
    """Return every kernel scalar for ``sc``, by name (the harvest model must be a kernel one)."""
    return {p.name: float(p.value(sc)) for p in CANDIDATE_PARAMETERS}


def parameter_array(sc, library_names: tuple[str, ...] | None = None) -> np.ndarray:
    """Return the kernel's parameter array for ``sc``.

    ``library_names``: the names the loaded library reports; ValueError when they are not
    :data:`PARAMETER_NAMES` (a library built from another revision of the kernel).
    """
    if library_names is not None and tuple(library_names) != PARAMETER_NAMES:
        extra = [n for n in library_names if n not in PARAMETER_NAMES]
        missing = [n for n in PARAMETER_NAMES if n not in library_names]
        raise ValueError('the candidate kernel reads parameters {} (unknown here: {}, '
                         'not read: {}); physics/kernel_layout.py defines {}: rebuild the '
                         'library'.format(list(library_names), extra, missing,
                                          list(PARAMETER_NAMES)))
    return np.array([p.value(sc) for p in CANDIDATE_PARAMETERS], dtype=np.float64)


BEGIN = '/* BEGIN generated from uavbc_ros/core/physics/kernel_layout.py */'
END = '/* END generated */'


def header_block() -> str:
    """Return the generated part of plan_candidate.h: the parameter X-macro and harvest codes."""
    lines = [BEGIN, '/* X(index, name): the parameters in the order of the array */',
             '{:<88}\\'.format('#define PLAN_CANDIDATE_PARAMETERS(X)')]
    for i, p in enumerate(CANDIDATE_PARAMETERS):
        entry = '    X({}, "{}")'.format(p.c_id, p.name)
        last = i == len(CANDIDATE_PARAMETERS) - 1
        lines.append(entry if last else '{:<88}\\'.format(entry))
    lines += ['', '/* values of the parameter harvest_model (HarvestModel.kernel_code) */']
    for name, model in HARVEST_MODELS.items():
        if model.kernel_code is not None:
            c_name = type(model).__name__.removesuffix('Harvest').upper()
            define = '#define PLAN_CANDIDATE_HARVEST_{} {!r}'.format(c_name, model.kernel_code)
            lines.append('{:<44}/* harvest.model: {} */'.format(define, name))
    lines.append(END)
    return '\n'.join(lines) + '\n'
