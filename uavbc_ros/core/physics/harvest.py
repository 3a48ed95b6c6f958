"""Energy-harvesting models (eq. 7): DC power harvested from the RF input power.

A model is one subclass of :class:`HarvestModel` with a ``name`` (its ``harvest.model``
choice in the configuration schema) and two formulas of the input power P_in:

* :meth:`~HarvestModel.power_w`, the harvested power P_h(P_in) [W], for numpy arrays and
  CasADi expressions alike (the ``xp`` argument, :mod:`.namespace`);
* :meth:`~HarvestModel.slope`, dP_h / dP_in, for the first-order bounds of the trajectory
  steps (Lemma 3, eqs. 52, 63).  Those bounds are lower bounds only where P_h, as a
  function of the squared distance, is convex.

Defining the subclass registers it (:data:`HARVEST_MODELS`).  The compiled line-search
kernel (``_plan_candidate.c``) evaluates the models it implements itself; a model says so
with its ``kernel_code`` and :meth:`~HarvestModel.kernel_values` (the kernel's scalars,
:mod:`.kernel_layout`).  A model without one plans correctly on the numpy path, with a
warning naming it (:func:`uavbc_ros.core.solvers.candidate.scenario_parameters`).
"""

from __future__ import annotations

from typing import ClassVar

import numpy as np

from .namespace import as_float_array

#: Every harvest model, by its ``harvest.model`` name (filled by defining the class).
HARVEST_MODELS: dict[str, 'HarvestModel'] = {}


class HarvestModel:
    """One energy-harvesting model: P_h(P_in) and its slope.  Subclass to add one."""

    #: The ``harvest.model`` choice (config.py SCHEMA) that selects this model.
    name: ClassVar[str] = ''
    #: The model's code in the candidate kernel (PLAN_CANDIDATE_HARVEST_* of
    #: plan_candidate.h), or None when the kernel does not implement it.
    kernel_code: ClassVar[float | None] = None

    def __init_subclass__(cls, **kwargs):
        super().__init_subclass__(**kwargs)
        if not cls.name:
            raise TypeError('{}: a HarvestModel needs a name'.format(cls.__name__))
        if cls.name in HARVEST_MODELS:
            raise TypeError('harvest model {!r} is defined twice ({} and {})'.format(
                cls.name, type(HARVEST_MODELS[cls.name]).__name__, cls.__name__))
        HARVEST_MODELS[cls.name] = cls()

    def power_w(self, sc, p_in_w, xp=np):
        """Harvested DC power P_h [W] at RF input power ``p_in_w`` [W]."""
        raise NotImplementedError

    def slope(self, sc, p_in_w, xp=np):
        """dP_h / dP_in at ``p_in_w`` (numpy), for the SCA tangents."""
        raise NotImplementedError

    def kernel_values(self, sc) -> dict[str, float]:
        """Return the kernel's harvest scalars for this model (the others are 0), by name."""
        return {}


class LinearHarvest(HarvestModel):
    """Linear EH (LEH, eq. 7a): P_h = mu P_in (``harvest.efficiency``)."""

    name = 'linear'
    kernel_code = 0.0

    def power_w(self, sc, p_in_w, xp=np):
        """Return mu P_in."""
        return sc.efficiency * as_float_array(p_in_w, xp)

    def slope(self, sc, p_in_w, xp=np):
        """Return mu, everywhere."""
        return np.full_like(p_in_w, sc.efficiency)

    def kernel_values(self, sc) -> dict[str, float]:
        """Return mu."""
        return {'efficiency': sc.efficiency}


class SigmoidHarvest(HarvestModel):
    """Sigmoid non-linear EH (NLEH, eq. 7b).

    Xi / (1 - phi) (1 / (1 + exp(-beta P_in + beta nu)) - phi) with phi = 1 / (1 +
    exp(beta nu)) (``Scenario.sigmoid_phi``): 0 at P_in = 0, tending to Xi
    (``harvest.max_power_w``, ``harvest.beta``, ``harvest.nu``).
    """

    name = 'nonlinear'
    kernel_code = 1.0

    def power_w(self, sc, p_in_w, xp=np):
        """Return eq. 7b."""
        p_in = as_float_array(p_in_w, xp)
        phi = sc.sigmoid_phi
        logistic = 1.0 / (1.0 + xp.exp(-sc.beta_per_w * p_in + sc.beta_per_w * sc.nu_w))
        return sc.max_harvest_w / (1.0 - phi) * (logistic - phi)

    def slope(self, sc, p_in_w, xp=np):
        """Return Xi / (1 - phi) beta s (1 - s), s the logistic of eq. 7b."""
        logistic = 1.0 / (1.0 + xp.exp(-sc.beta_per_w * (p_in_w - sc.nu_w)))
        return (sc.max_harvest_w / (1.0 - sc.sigmoid_phi) * sc.beta_per_w
                * logistic * (1.0 - logistic))

    def kernel_values(self, sc) -> dict[str, float]:
        """Return -beta, beta nu, Xi / (1 - phi) and phi."""
        phi = sc.sigmoid_phi
        return {'neg_beta_per_w': -sc.beta_per_w, 'beta_nu': sc.beta_per_w * sc.nu_w,
                'harvest_scale_w': sc.max_harvest_w / (1.0 - phi), 'sigmoid_phi': phi}


def harvest_model(name: str) -> HarvestModel:
    """Return the model of ``harvest.model`` ``name``; ValueError naming it if none."""
    model = HARVEST_MODELS.get(name)
    if model is None:
        raise ValueError('harvest.model {!r} has no HarvestModel class (defined: {})'.format(
            name, ', '.join(sorted(HARVEST_MODELS))))
    return model
