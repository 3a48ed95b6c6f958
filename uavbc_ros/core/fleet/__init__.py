"""Fleets of K UBs serving one destination, planned jointly (docs/model.md, "Fleets").

One more dimension of the single-UB core: every UB is a :class:`..model.Scenario` of its
own (start, end, cache share, energy buffer), and the fleet adds the time sharing
sum_k tau_{k,n} <= 1 and the minimum separation |q_{k,n} - q_{j,n}| >= d_min.  K = 1 is
the single-UB planner itself (:func:`plan_fleet` calls it), bit for bit.
"""

from .evaluate import evaluate_fleet, FleetEvaluation, separation_m
from .planner import FleetPlanner, FleetResult, plan_fleet
from .scenario import FleetScenario

__all__ = ['evaluate_fleet', 'FleetEvaluation', 'FleetPlanner', 'FleetResult',
           'FleetScenario', 'plan_fleet', 'separation_m']
