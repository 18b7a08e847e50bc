"""The board: goal states from facts, rollback, provenance, targets, and that the incremental
bookkeeping always agrees with recomputing everything from the same facts."""

from __future__ import annotations

import copy

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from delphis.board import COMPLETE, LOCKED, READY, Board, BoardError, Provenance, Status
from delphis.plan.model import (
    AllOf, AnyOf, AtLeast, BatteryAbove, Completed, Goal, Hold, Investigate, Message, Not, Plan,
    PayloadHealthy, Target, TimeWindow, WorldFacts, evaluate,
)

OBS = Status(Provenance.OBSERVED, 1.0)


def hold(name, **kw):
    return Goal(name=name, operation=Hold(1.0), **kw)


def simple_plan():
    """Clear (A, B) then Cross, which depends on Clear (the minefield example of thesis 5.3.4)."""
    return Plan(Goal("Mission", children=[
        Goal("Clear", children=[hold("A"), hold("B")]),
        hold("Cross", dependency=Completed("Clear")),
        Goal("Targets", target_template="T"),
    ]), templates={"T": Goal("T", operation=Investigate(0, 0), payloads=frozenset({"camera"}))})


def test_initial_states_follow_dependencies():
    board = Board(simple_plan())
    assert board.state("A") == READY and board.state("B") == READY
    assert board.state("Cross") == LOCKED
    assert board.state("Targets") == COMPLETE  # nothing found yet, nothing to do
    assert board.available() == ["A", "B"]
    assert not board.mission_complete()


def test_completing_prerequisites_makes_dependent_ready_and_mission_complete():
    board = Board(simple_plan())
    assert board.post_done("A", OBS)
    assert board.state("Clear") == READY
    board.post_done("B", OBS)
    assert board.state("Clear") == COMPLETE
    assert board.available() == ["Cross"]
    board.post_done("Cross", OBS)
    assert board.mission_complete()
    assert board.available() == []


def test_posting_twice_is_idempotent_and_keeps_the_best_fact():
    board = Board(simple_plan())
    predicted = Status(Provenance.PREDICTED, 5.0, 2)
    reported = Status(Provenance.REPORTED, 7.0, 2)
    assert board.post_done("A", predicted)
    assert not board.post_done("A", predicted)
    assert not board.post_done("A", reported)
    assert board.done["A"] == reported  # a real report replaces the prediction
    assert not board.post_done("A", predicted)
    assert board.done["A"] == reported  # and a prediction never overwrites it


def test_a_confirmed_prediction_is_a_board_change():
    # Caches keyed on the version (the beacon's history) must see completed() gain the goal.
    board = Board(simple_plan())
    board.post_done("A", Status(Provenance.PREDICTED, 5.0, 2))
    assert board.completed() == []
    version = board.version
    board.post_done("A", Status(Provenance.REPORTED, 7.0, 2))
    assert board.completed() == ["A"] and board.version > version
    version = board.version
    board.post_done("A", Status(Provenance.OBSERVED, 8.0))  # better, but completed() is the same
    assert board.version == version


def test_status_order_handles_own_vehicle_without_id():
    own = Status(Provenance.OBSERVED, 1.0, None)
    peer = Status(Provenance.OBSERVED, 1.0, 3)
    assert own < peer and not peer < own and min(peer, own) == own


def test_retract_rolls_back_everything_that_depended_on_it():
    board = Board(simple_plan())
    for g in ("A", "B", "Cross"):
        board.post_done(g, OBS)
    removed = board.retract("A")
    assert removed == ["A", "Cross"]
    assert board.state("A") == READY
    assert board.state("Cross") == LOCKED
    assert "Cross" not in board.done and "B" in board.done


def test_refute_prediction_leaves_real_facts_alone():
    board = Board(simple_plan())
    board.post_done("A", Status(Provenance.PREDICTED, 1.0, 4))
    board.post_done("B", OBS)
    assert board.predictions_about(4) == ["A"]
    assert board.refute_prediction("B") == []
    assert board.refute_prediction("A") == ["A"]
    assert board.completed(include_predicted=True) == ["B"]


def test_unknown_goal_is_refused():
    with pytest.raises(BoardError, match="unknown goal 'Nope'"):
        Board(simple_plan()).post_done("Nope", OBS)


def test_learn_target_inserts_goal_merges_nearby_and_resolves_aliases():
    board = Board(simple_plan())
    name, new = board.learn_target(Target(1, 0, 10.0, 20.0), merge_radius_m=3.0)
    assert (name, new) == ("Target 1.0", True)
    assert board.state("Targets") == READY and board.state(name) == READY
    merged, new = board.learn_target(Target(2, 5, 11.0, 21.0), merge_radius_m=3.0)
    assert (merged, new) == ("Target 1.0", False)
    assert board.resolve("Target 2.5") == "Target 1.0"
    other, new = board.learn_target(Target(2, 6, 30.0, 20.0), merge_radius_m=3.0)
    assert new and other == "Target 2.6"
    board.post_done("Target 1.0", OBS)
    board.post_done("Target 2.6", OBS)
    assert board.state("Targets") == COMPLETE
    with pytest.raises(BoardError):
        board.resolve("Target 9.9")


def test_message_in_condition_and_in_dependency():
    plan = Plan(Goal("M", children=[
        Goal("Detect", condition=Message("cadcac")),
        hold("Go", dependency=Message("go")),
    ]))
    board = Board(plan)
    assert board.state("Detect") == READY and board.state("Go") == LOCKED
    board.post_message("cadcac")
    assert board.state("Detect") == COMPLETE
    board.post_message("go")
    assert board.state("Go") == READY


def test_dependency_on_this_follows_the_goals_own_done_fact():
    plan = Plan(Goal("M", children=[Goal("Odd", dependency=Not(Completed("this")), condition=Message("m"),
                                         operation=Hold(1))]))
    board = Board(plan)
    assert board.is_ready("Odd")
    board.post_done("Odd", OBS)
    assert not board.is_ready("Odd")
    fresh = Board(copy.deepcopy(plan))
    fresh.post_done("Odd", OBS)
    assert fresh.snapshot() == board.snapshot()


def test_invalidated_goals_are_never_ready_and_do_not_block_their_parent():
    plan = Plan(Goal("M", children=[hold("Old", invalidated=True), hold("New")]))
    board = Board(plan)
    assert board.state("Old") == LOCKED
    board.post_done("New", OBS)
    assert board.mission_complete()


def test_constraints_filter_available_goals():
    plan = Plan(Goal("M", constraints=(BatteryAbove(0.2),), children=[
        hold("Photo", constraints=(PayloadHealthy("camera"),)),
        hold("Late", constraints=(TimeWindow(after_s=100.0),)),
    ]))
    board = Board(plan)
    assert board.available() == ["Photo", "Late"]
    facts = WorldFacts(time_s=50.0, battery_fraction=0.5, payloads={"camera": True})
    assert board.available(facts) == ["Photo"]
    assert board.available(WorldFacts(time_s=150.0, battery_fraction=0.1)) == []


# ---------------------------------------------------------------------------
# Property: incremental == recomputed from scratch, on random plans.


@st.composite
def random_plans(draw):
    """A random goal tree with random dependencies and acyclic explicit conditions."""
    n = draw(st.integers(2, 18))
    parents = [None] + [draw(st.integers(0, i - 1)) for i in range(1, n)]
    names = [f"g{i}" for i in range(n)]
    kids = {i: [j for j in range(n) if parents[j] == i] for i in range(n)}
    order = []
    stack = [0]
    while stack:
        i = stack.pop()
        order.append(i)
        stack.extend(reversed(kids[i]))
    position = {i: k for k, i in enumerate(order)}
    containers = {i for i in range(1, n) if not kids[i] and draw(st.integers(0, 5)) == 0}
    if not containers:
        containers = {max(i for i in range(1, n) if not kids[i])}
    messages = ["m0", "m1"]

    def expr(allowed, depth=0):
        atoms = [st.sampled_from(allowed).map(Completed)] if allowed else []
        atoms.append(st.sampled_from(messages).map(Message))
        base = st.one_of(*atoms)
        if depth >= 2:
            return draw(base)
        kind = draw(st.integers(0, 5))
        if kind <= 1:
            return draw(base)
        items = tuple(expr(allowed, depth + 1) for _ in range(draw(st.integers(1, 3))))
        if kind == 2:
            return AllOf(items)
        if kind == 3:
            return AnyOf(items)
        if kind == 4:
            return Not(items[0])
        return AtLeast(draw(st.integers(0, len(items))), items)

    goals = {}
    for i in reversed(order):
        later = [names[j] for j in order[position[i] + 1:]]
        condition = None
        if draw(st.integers(0, 4)) == 0:
            condition = expr(later + ["this"] if not kids[i] else later)
        dependency = None
        if i and draw(st.integers(0, 2)) == 0:
            dependency = expr([x for x in names if x != names[i]] + ["this"])
        goals[i] = Goal(
            name=names[i],
            children=[goals[j] for j in kids[i]],
            operation=Hold(1.0) if not kids[i] and i not in containers else None,
            condition=condition, dependency=dependency,
            invalidated=i > 0 and draw(st.integers(0, 9)) == 0,
            target_template="T" if i in containers else None,
        )
    return Plan(goals[0], templates={"T": Goal("T", operation=Investigate(0, 0))})


statuses = st.builds(Status, st.sampled_from(list(Provenance)), st.sampled_from([0.0, 1.0, 2.0]),
                     st.sampled_from([None, 1, 2]))


@st.composite
def scenarios(draw):
    plan = draw(random_plans())
    names = plan.names()
    actions = draw(st.lists(st.one_of(
        st.tuples(st.just("done"), st.sampled_from(names), statuses),
        st.tuples(st.just("retract"), st.sampled_from(names)),
        st.tuples(st.just("message"), st.sampled_from(["m0", "m1"])),
        st.tuples(st.just("target"), st.integers(1, 3), st.integers(0, 3),
                  st.sampled_from([0.0, 1.0, 10.0]), st.sampled_from([0.0, 10.0])),
    ), max_size=25))
    return plan, actions


def rebuild(original: Plan, board: Board, learned: list[Target]) -> Board:
    fresh = Board(copy.deepcopy(original))
    for target in learned:
        fresh.learn_target(target, merge_radius_m=2.0)
    for m in sorted(board.messages):
        fresh.post_message(m)
    for name, status in board.done.items():
        fresh.post_done(name, status)
    return fresh


def reference_states(plan: Plan, done, messages) -> dict[str, str]:
    """Goal states straight from the definitions of thesis 5.3.2-5.3.4, sharing no code with the board."""
    complete: dict[str, bool] = {}

    def is_complete(name: str) -> bool:
        if name not in complete:
            goal = plan[name]
            complete[name] = evaluate(goal.effective_condition(), is_complete, messages, name in done)
        return complete[name]

    def is_open(name: str) -> bool:
        goal = plan[name]
        if goal.invalidated or is_complete(name):
            return False
        if goal.dependency is not None and not evaluate(goal.dependency, is_complete, messages, name in done):
            return False
        parent = plan.parent(name)
        return parent is None or is_open(parent.name)

    return {n: COMPLETE if is_complete(n) else READY if is_open(n) else LOCKED for n in plan.names()}


def assert_same(board: Board, fresh: Board) -> None:
    assert fresh.plan.names() == board.plan.names()
    reference = reference_states(board.plan, board.done, board.messages)
    assert board.snapshot() == reference
    assert fresh.snapshot() == reference
    assert board.ready_leaves == {n for n, s in reference.items() if s == READY and board.plan[n].is_leaf}
    assert board.ready_leaves == fresh.ready_leaves
    assert board.done == fresh.done


@settings(max_examples=150, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.too_slow])
@given(scenarios())
def test_incremental_state_equals_recomputation(scenario):
    plan, actions = scenario
    original = copy.deepcopy(plan)
    board = Board(plan)
    learned: list[Target] = []
    assert_same(board, rebuild(original, board, learned))
    for action in actions:
        if action[0] == "done":
            board.post_done(action[1], action[2])
        elif action[0] == "retract":
            board.retract(action[1])
        elif action[0] == "message":
            board.post_message(action[1])
        else:
            target = Target(action[1], action[2], action[3], action[4])
            learned.append(target)
            board.learn_target(target, merge_radius_m=2.0)
        assert_same(board, rebuild(original, board, learned))


@settings(max_examples=100, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.too_slow])
@given(random_plans(), st.data())
def test_merging_facts_is_order_independent_and_idempotent(plan, data):
    names = plan.names()
    facts = data.draw(st.lists(st.tuples(st.sampled_from(names), statuses), max_size=20))
    shuffled = data.draw(st.permutations(facts))
    a = Board(copy.deepcopy(plan))
    b = Board(copy.deepcopy(plan))
    for name, status in facts:
        a.post_done(name, status)
    for name, status in list(shuffled) + list(facts):  # reordered and duplicated
        b.post_done(name, status)
    assert a.done == b.done
    assert a.snapshot() == b.snapshot()
    for name, status in facts:
        assert not a.post_done(name, status)  # idempotent: nothing changes the second time
    assert a.snapshot() == b.snapshot()
    for name in a.done:
        assert a.done[name] == min(s for n, s in facts if n == name)
