"""BIIMAPS mission plans: the model, its XML form, validation and the thesis vignettes."""

from delphis.plan.model import (  # noqa: F401
    THIS, AllOf, AnyOf, AtLeast, BatteryAbove, Completed, Goal, Hold, Investigate, Message,
    Not, PayloadHealthy, PayloadSwitch, Plan, PlanError, Target, TimeWindow, Waypoint,
    WorldFacts, target_goal_name,
)
