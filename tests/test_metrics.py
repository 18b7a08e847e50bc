"""The thesis's efficiency metrics (6.5.2) and the statistics campaigns use."""

import math

import pytest

from delphis.experiments.campaign import Run, build_rows, expected_times
from delphis.experiments.metrics import (
    describe, efficiency, missed_goals, mission_speed, redundancy, student_t_quantile, target_acquisition,
)
from delphis.sim.run import simulate
from delphis.sim.scenario import scenario_from_options


def summary(**kw):
    base = {"mission_time_s": 500.0, "goals_total": 20, "goals_missed": 2, "goals_redundant": 4,
            "targets_total": 5, "targets_investigated": 4}
    base.update(kw)
    return base


def test_the_four_factors_and_efficiency_follow_equations_1_to_5():
    e = efficiency(summary(), expected_time_s=400.0)
    assert e.t == pytest.approx(400 / 500)
    assert e.m == pytest.approx((20 - 2) / 20)
    assert e.r == pytest.approx((40 - 4) / 40)
    assert e.x == pytest.approx(4 / 5)
    assert e.efficiency == pytest.approx(100 * 0.8 * 0.9 * 0.9 * 0.8)


def test_faster_than_expected_scores_above_100():
    e = efficiency(summary(goals_missed=0, goals_redundant=0, targets_investigated=5), 600.0)
    assert e.t == pytest.approx(1.2) and e.efficiency == pytest.approx(120.0)


def test_edge_cases():
    assert target_acquisition(0, 0) == 1.0  # no targets in the world
    assert missed_goals(0, 0) == 1.0 and redundancy(0, 3) == 1.0
    assert redundancy(5, 30) == 0.0  # floored: the raw formula would give -2
    assert redundancy(5, 10) == 0.0 and redundancy(5, 9) == pytest.approx(0.1)
    assert mission_speed(0.0, 0.0) == 1.0 and math.isinf(mission_speed(10.0, 0.0))


def test_metrics_from_a_real_run_use_its_ground_truth_counts():
    s = simulate(scenario_from_options(vignette="mcm", auvs=3, comms=0.2, system="unoptimised", seed=5))
    e = efficiency(s, s["mission_time_s"])
    assert e.t == 1.0
    assert e.m == pytest.approx((s["goals_total"] - s["goals_missed"]) / s["goals_total"])
    assert e.r == pytest.approx(max(0.0, 1 - s["goals_redundant"] / (2 * s["goals_total"])))
    assert e.x == pytest.approx(s["targets_investigated"] / 5)
    assert s["goals_redundant"] > 0  # so r really was exercised


def test_expected_time_is_the_mean_delphis_time_at_full_comms_per_vignette_and_fleet_size():
    def rec(key, t):
        return {"key": key, "summary": {"mission_time_s": t, "goals_total": 10, "goals_missed": 0,
                                        "goals_redundant": 0, "targets_total": 2, "targets_investigated": 2,
                                        "completed": True}}

    runs = [Run("mcm", "delphis", 2, 1.0, 1, "a", 1), Run("mcm", "delphis", 2, 1.0, 2, "b", 2),
            Run("mcm", "delphis", 3, 1.0, 1, "c", 3), Run("mcm", "stoplight", 2, 0.5, 1, "d", 4),
            Run("mcm", "delphis", 2, 0.5, 1, "e", 5)]
    records = {r["key"]: r for r in (rec("a", 300.0), rec("b", 500.0), rec("c", 100.0), rec("d", 800.0),
                                     rec("e", 5.0))}
    rows, columns = build_rows(runs, records)
    assert expected_times(rows) == {("mcm", 2): 400.0, ("mcm", 3): 100.0}
    by_key = {r["seed"]: r for r in rows}
    assert by_key[4]["t"] == pytest.approx(0.5) and by_key[4]["efficiency"] == pytest.approx(50.0)
    assert by_key[3]["t"] == 1.0
    assert columns[:6] == ["vignette", "system", "auvs", "comms", "trial", "seed"]
    assert columns[-5:] == ["t", "m", "r", "x", "efficiency"]


def test_student_t_quantiles_match_tables():
    for df, q in ((1, 12.7062), (2, 4.3027), (9, 2.2622), (30, 2.0423), (1000, 1.9623)):
        assert student_t_quantile(0.975, df) == pytest.approx(q, abs=1e-4)
    assert student_t_quantile(0.025, 9) == pytest.approx(-2.2622, abs=1e-4)


def test_describe_gives_mean_sd_and_a_95_percent_interval():
    st = describe(range(1, 11))
    assert st.n == 10 and st.mean == 5.5
    assert st.sd == pytest.approx(3.02765, abs=1e-5)
    assert st.ci95_lo == pytest.approx(5.5 - 2.262157 * 3.02765 / math.sqrt(10), abs=1e-4)
    assert st.ci95_hi - st.mean == pytest.approx(st.mean - st.ci95_lo)
    same = describe([7.0] * 4)
    assert (same.sd, same.ci95_lo, same.ci95_hi) == (0.0, 7.0, 7.0)
    one = describe([3.0])
    assert one.mean == 3.0 and math.isnan(one.sd) and math.isnan(one.ci95_lo)
