"""Kinodynamic planning (paper sec. III): BiRRT with DIMIT/Ruckig steering, shortcutting, chaining."""

from impactctl.planning.birrt import BiRRT
from impactctl.planning.chain import ChainResult, plan_through
from impactctl.planning.options import PlannerOptions
from impactctl.planning.result import PlanResult, PlanStatus
from impactctl.planning.validity import edge_is_valid, stacked_validity

__all__ = ["BiRRT", "ChainResult", "PlanResult", "PlanStatus", "PlannerOptions", "edge_is_valid",
           "plan_through", "stacked_validity"]
