"""The goal model: structure, derived per-goal facts, expressions, constraints, targets, replacement."""

from __future__ import annotations

import pytest

from delphis.plan.model import (
    AllOf, AnyOf, AtLeast, BatteryAbove, Completed, Goal, Hold, Investigate, Message, Not, PayloadHealthy,
    PayloadSwitch, Plan, PlanError, Target, TimeWindow, Waypoint, WorldFacts, evaluate, expr_messages,
    expr_refs, instantiate_template, target_goal_name,
)


def sample() -> Plan:
    return Plan(Goal("Root", priority=3, payloads=frozenset({"dvl"}), children=[
        Goal("Box", execution_lock=True, completion_lock=True, payloads=frozenset({"sidescan"}),
             operation=PayloadSwitch("sidescan"), children=[
                 Goal("A", operation=Waypoint(1, 2, 3)),
                 Goal("B", priority=7, operation=Hold(5.0)),
             ]),
        Goal("Targets", target_template="T"),
    ]), templates={"T": Goal("T", priority=10, payloads=frozenset({"camera"}),
                             operation=Investigate(0, 0, 0, duration_s=20.0,
                                                   refs=(("x", "zero"), ("tolerance_m", "tol"))))})


def test_document_order_parents_and_ids():
    plan = sample()
    assert plan.names() == ["Root", "Box", "A", "B", "Targets"]
    assert [plan.goal_id(n) for n in plan.names()] == [0, 1, 2, 3, 4]
    assert plan.parent("A").name == "Box" and plan.parent("Root") is None
    assert [a.name for a in plan.ancestors("A")] == ["Box", "Root"]
    assert plan.depth("A") == 2 and plan.is_within("A", "Root") and not plan.is_within("Box", "A")
    assert [g.name for g in plan.leaves()] == ["A", "B"]
    assert len(plan) == 5 and "A" in plan and "Z" not in plan


def test_unknown_and_duplicate_names_are_plan_errors():
    with pytest.raises(PlanError, match="no such goal"):
        sample()["Nope"]
    with pytest.raises(PlanError, match="duplicate goal name") as info:
        Plan(Goal("R", children=[Goal("X", line=4), Goal("X", line=9)]), source="p.xml")
    assert info.value.goal == "X" and info.value.file == "p.xml"


def test_inherited_priority_payloads_locks_and_operations():
    plan = sample()
    assert plan.priority_of("A") == 3 and plan.priority_of("B") == 7
    assert plan.payloads_needed("A") == frozenset({"dvl", "sidescan"})
    assert plan.execution_locks("A") == ("Box",) and plan.completion_locks("B") == ("Box",)
    assert plan.location("A") == (1, 2, 3) and plan.location("B") is None
    assert plan.combined_operations("A") == [Waypoint(1, 2, 3), PayloadSwitch("sidescan")]


def test_default_conditions():
    plan = sample()
    assert plan["A"].effective_condition() == Completed("this")
    assert plan["Box"].effective_condition() == AllOf((Completed("A"), Completed("B")))
    assert plan["Targets"].effective_condition() == AllOf(())
    assert not plan["Targets"].is_leaf


def test_expression_evaluation():
    done = {"A"}.__contains__
    assert evaluate(Completed("A"), done, set())
    assert not evaluate(Completed("B"), done, set())
    assert evaluate(Completed("this"), done, set(), this_done=True)
    assert evaluate(Message("m"), done, {"m"}) and not evaluate(Message("m"), done, set())
    assert evaluate(AnyOf((Completed("B"), Completed("A"))), done, set())
    assert not evaluate(AllOf((Completed("B"), Completed("A"))), done, set())
    assert evaluate(Not(Completed("B")), done, set())
    assert evaluate(AtLeast(2, (Completed("A"), Message("m"), Completed("B"))), done, {"m"})
    assert not evaluate(AtLeast(2, (Completed("A"), Completed("B"))), done, set())
    expr = AllOf((Completed("A"), Not(AnyOf((Message("x"), Completed("C"))))))
    assert list(expr_refs(expr)) == ["A", "C"] and list(expr_messages(expr)) == ["x"]


def test_constraints():
    facts = WorldFacts(time_s=10.0, battery_fraction=0.3, payloads={"camera": False, "dvl": True})
    assert BatteryAbove(0.3).holds(facts) and not BatteryAbove(0.31).holds(facts)
    assert PayloadHealthy("dvl").holds(facts) and not PayloadHealthy("camera").holds(facts)
    assert PayloadHealthy("camera", healthy=False).holds(facts)
    assert not PayloadHealthy("sidescan", healthy=False).holds(facts)
    assert TimeWindow(5.0, 10.0).holds(facts) and not TimeWindow(after_s=11.0).holds(facts)
    assert TimeWindow(before_s=20.0).holds(facts) and not TimeWindow(before_s=9.0).holds(facts)


def test_insert_target_from_template():
    plan = sample()
    goal = plan.insert_target(Target(3, 1, 12.0, -4.0, 6.0))
    assert goal.name == target_goal_name(3, 1) == "Target 3.1"
    assert goal.name.startswith("Target")
    assert plan.parent(goal.name).name == "Targets"
    assert goal.operation.position == (12.0, -4.0, 6.0) and goal.operation.duration_s == 20.0
    assert goal.priority == 10 and goal.payloads == frozenset({"camera"})
    # The coordinate is the target's now; a ref the template gave it would dump the wrong place.
    assert goal.operation.refs == (("tolerance_m", "tol"),)
    assert plan.insert_target(Target(3, 1, 99.0, 99.0)) is goal
    assert plan["Targets"].effective_condition() == AllOf((Completed("Target 3.1"),))
    assert plan.goal_id("Target 3.1") == 5


def test_insert_target_needs_a_receiving_goal_and_template():
    with pytest.raises(PlanError, match="targetTemplate"):
        Plan(Goal("R", children=[Goal("A", operation=Hold(1))])).insert_target(Target(1, 0, 0, 0))
    plan = Plan(Goal("R", children=[Goal("Finds", target_template="Missing")]))
    with pytest.raises(PlanError, match="'Missing' is not defined"):
        plan.insert_target(Target(1, 0, 0, 0))


def test_instantiate_template_without_operation_investigates():
    goal = instantiate_template(Goal("T"), "Target 1.0", Target(1, 0, 4.0, 5.0))
    assert isinstance(goal.operation, Investigate) and goal.operation.position == (4.0, 5.0, 0.0)


def test_replace_invalidates_the_old_mission_and_keeps_ids():
    plan = sample()
    ids = {n: plan.goal_id(n) for n in plan.names()}
    plan.replace(Goal("New", children=[Goal("N1", operation=Hold(1))]))
    assert plan["Box"].invalidated and plan["Targets"].invalidated and not plan["New"].invalidated
    assert all(plan.goal_id(n) == i for n, i in ids.items())
    assert plan.goal_id("N1") == 6
    with pytest.raises(PlanError, match="reuses goal names"):
        plan.replace(Goal("A"))


def test_plans_compare_by_content_not_source_lines():
    a, b = sample(), sample()
    b["A"].line = 99
    assert a == b
    b["B"].priority = 8
    assert a != b
