"""The physical formulas of the system model (Sec. II), each written once.

* :mod:`.channel`: geometry (eq. 3), path loss (eq. 5), received power (eq. 9), the SNRs
  and rates of Lemma 1, with the derivatives the trajectory steps linearise;
* :mod:`.harvest`: the energy-harvesting models (eq. 7), one :class:`HarvestModel` subclass
  each, with value and slope;
* :mod:`.namespace`: the array namespaces (numpy, CasADi) the formulas accept;
* :mod:`.kernel_layout`: the named scalars of the compiled candidate kernel.

:mod:`uavbc_ros.core.model` (numpy), :mod:`uavbc_ros.core.planning.trajectory_step` and
:mod:`uavbc_ros.core.joint_step` (the SCA tangents) and
:mod:`uavbc_ros.core.reference.reference_ipopt` (CasADi) all call these functions.  Adding a
harvest model is one subclass of :class:`HarvestModel` plus its choice in
``harvest.model`` of the configuration schema (docs/design.md).
"""

from .channel import (downlink_snr, path_gain, path_loss_product,  # noqa: F401
                      rate_bps, rate_log_slope, received_power_slope, received_power_w,
                      squared_distance_m2, squared_distance_xy_m2, uplink_snr)
from .harvest import (harvest_model, HARVEST_MODELS, HarvestModel,  # noqa: F401
                      LinearHarvest, SigmoidHarvest)
from .namespace import CASADI  # noqa: F401


def harvest_power_and_slope(sc, d2s_m2):
    """P_h and dP_h / d(d_su^2) at squared source distances ``d2s_m2`` (eqs. 7, 9).

    The harvested power as a function of the squared distance, and its derivative, which
    the trajectory steps linearise (Lemma 3, eqs. 52, 63).
    """
    model = harvest_model(sc.harvest_model)
    p_in = received_power_w(sc, d2s_m2, lumped=True)
    slope = model.slope(sc, p_in) * received_power_slope(sc, d2s_m2, p_in)
    return model.power_w(sc, p_in), slope
