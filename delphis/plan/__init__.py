"""BIIMAPS mission plans: the model, its XML form, validation and the thesis vignettes."""

from delphis.plan.model import (  # noqa: F401
    THIS, AllOf, AnyOf, AtLeast, BatteryAbove, Completed, Goal, Hold, Investigate, Message,
    Not, PayloadHealthy, PayloadSwitch, Plan, PlanError, Target, TimeWindow, Waypoint,
    WorldFacts, target_goal_name,
)
from delphis.plan.xml import Problem, dump_plan, load_plan, loads_plan, save_plan  # noqa: F401
from delphis.plan.lint import check_plan, validate_file, validate_text  # noqa: F401
from delphis.plan.vignettes import VIGNETTES, Vignette, build_vignette  # noqa: F401
