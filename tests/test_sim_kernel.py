"""The event kernels: deterministic ordering, cancellation, real-time pacing and posting."""

import math
import threading
import time

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from delphis.sim.kernel import EventKernel, RealtimeKernel


def recorder(kernel, log, tag):
    return lambda: log.append((tag, kernel.now()))


def test_same_time_runs_by_priority_then_insertion_order():
    k = EventKernel()
    log = []
    k.schedule(5.0, recorder(k, log, "a"), priority=1)
    k.schedule(5.0, recorder(k, log, "b"), priority=0)
    k.schedule(5.0, recorder(k, log, "c"), priority=1)
    k.schedule(2.0, recorder(k, log, "d"), priority=9)
    k.schedule(5.0, recorder(k, log, "e"), priority=-1)
    assert k.run() == 5
    assert [tag for tag, _ in log] == ["d", "e", "b", "a", "c"]
    assert [t for _, t in log] == [2.0, 5.0, 5.0, 5.0, 5.0]


def test_callback_scheduled_for_now_runs_after_those_already_queued():
    k = EventKernel()
    log = []

    def first():
        log.append("first")
        k.call_later(0.0, lambda: log.append("spawned"))

    k.schedule(1.0, first)
    k.schedule(1.0, lambda: log.append("second"))
    k.run()
    assert log == ["first", "second", "spawned"]


@settings(max_examples=60, deadline=None)
@given(st.lists(st.tuples(st.integers(0, 20), st.integers(-2, 2)), min_size=1, max_size=60))
def test_order_is_sorted_by_time_priority_and_sequence(entries):
    k = EventKernel()
    log = []
    for seq, (t, prio) in enumerate(entries):
        k.schedule(t / 4, (lambda s=seq: log.append(s)), priority=prio)
    k.run()
    expected = [seq for seq, _ in sorted(enumerate(entries), key=lambda e: (e[1][0], e[1][1], e[0]))]
    assert log == expected


def test_cancelled_events_are_skipped_and_not_pending():
    k = EventKernel()
    log = []
    h1 = k.schedule(1.0, lambda: log.append(1))
    h2 = k.schedule(2.0, lambda: log.append(2))
    k.schedule(3.0, lambda: log.append(3))
    assert k.pending() == 3
    h2.cancel()
    h2.cancel()
    assert not h2.active and h1.active
    assert k.pending() == 2
    assert k.peek() == 1.0
    k.run()
    assert log == [1, 3]
    assert k.pending() == 0
    assert k.now() == 3.0
    h1.cancel()  # after it ran: no effect
    assert k.pending() == 0


def test_mass_cancellation_compacts_without_changing_order():
    k = EventKernel()
    log = []
    handles = [k.schedule(float(i % 7), (lambda i=i: log.append(i))) for i in range(300)]
    for h in handles[::3] + handles[1::3]:
        h.cancel()
    assert k.pending() == 100
    assert len(k._heap) < 300  # compacted
    k.run()
    assert log == sorted(range(2, 300, 3), key=lambda i: (i % 7, i))


def test_cancel_from_inside_a_callback_during_compaction():
    k = EventKernel()
    log = []
    later = [k.schedule(10.0 + i, (lambda i=i: log.append(i))) for i in range(200)]

    def cancel_most():
        for h in later[:-1]:
            h.cancel()

    k.schedule(1.0, cancel_most)
    k.run()
    assert log == [199]


def test_call_later_is_relative_and_kernel_is_a_clock():
    k = EventKernel(start_s=100.0)
    seen = []
    timer = k.call_later(2.5, lambda: seen.append(k.now()))
    assert hasattr(timer, "cancel")
    k.run()
    assert seen == [102.5]


def test_run_until_is_inclusive_and_leaves_the_clock_there():
    k = EventKernel()
    log = []
    for t in (1.0, 2.0, 3.0, 4.0):
        k.schedule(t, recorder(k, log, t))
    assert k.run(until=3.0) == 3
    assert [tag for tag, _ in log] == [1.0, 2.0, 3.0]
    assert k.now() == 3.0
    assert k.pending() == 1
    k.run(until=3.5)
    assert k.now() == 3.5 and len(log) == 3
    with pytest.raises(ValueError):
        k.run(until=1.0)


def test_stop_predicate_is_checked_after_each_event():
    k = EventKernel()
    log = []
    for t in range(10):
        k.schedule(float(t), lambda: log.append(k.now()))
    ran = k.run(stop=lambda: len(log) >= 4)
    assert ran == 4 and log == [0.0, 1.0, 2.0, 3.0]
    assert k.pending() == 6


def test_step_runs_one_event_at_a_time():
    k = EventKernel()
    log = []
    k.schedule(1.0, lambda: log.append("a"))
    k.schedule(2.0, lambda: log.append("b"))
    assert k.step() and log == ["a"] and k.now() == 1.0
    assert k.step() and log == ["a", "b"]
    assert not k.step()


@pytest.mark.parametrize("at", [4.999, math.nan])
def test_scheduling_in_the_past_is_refused(at):
    k = EventKernel(start_s=5.0)
    with pytest.raises(ValueError):
        k.schedule(at, lambda: None)
    with pytest.raises(ValueError):
        k.call_later(at - 5.0, lambda: None)
    assert k.pending() == 0


def test_an_exception_in_a_callback_leaves_the_kernel_usable():
    k = EventKernel()
    log = []

    def boom():
        raise RuntimeError("boom")

    k.schedule(1.0, boom)
    k.schedule(2.0, lambda: log.append(k.now()))
    with pytest.raises(RuntimeError):
        k.run()
    assert k.now() == 1.0
    k.run()
    assert log == [2.0]


# -- real time ---------------------------------------------------------------


def test_realtime_kernel_paces_a_two_second_schedule_at_time_scale_50():
    k = RealtimeKernel(time_scale=50.0)
    log = []
    for i in range(21):
        k.schedule(i * 0.1, recorder(k, log, i))
    start = time.monotonic()
    k.run(until=2.0)
    elapsed = time.monotonic() - start
    assert 0.035 <= elapsed <= 0.25, elapsed
    assert [tag for tag, _ in log] == list(range(21))
    assert [t for _, t in log] == [i * 0.1 for i in range(21)]
    assert k.now() == 2.0


def test_realtime_kernel_does_not_run_events_early():
    k = RealtimeKernel(time_scale=10.0)
    wall = []
    start = time.monotonic()
    k.schedule(0.5, lambda: wall.append(time.monotonic() - start))
    k.schedule(1.0, lambda: wall.append(time.monotonic() - start))
    k.run(until=1.0)
    assert wall[0] >= 0.049 and wall[1] >= 0.099
    assert wall[1] < 0.5


def test_post_from_another_thread_wakes_run_promptly_and_runs_in_fifo_order():
    k = RealtimeKernel(time_scale=1.0)
    log = []
    k.schedule(30.0, lambda: log.append("far"))

    def sender():
        time.sleep(0.02)
        for i in range(3):
            k.post(lambda i=i: log.append(("posted", i, k.now())))
        k.post(k.halt)

    thread = threading.Thread(target=sender)
    start = time.monotonic()
    thread.start()
    k.run()
    elapsed = time.monotonic() - start
    thread.join()
    assert elapsed < 1.0
    assert [entry[:2] for entry in log] == [("posted", 0), ("posted", 1), ("posted", 2)]
    times = [entry[2] for entry in log]
    assert times == sorted(times)
    assert 0.01 <= times[0] <= 1.0
    assert k.pending() == 1


def test_realtime_run_without_until_waits_for_posts_after_the_heap_empties():
    k = RealtimeKernel(time_scale=100.0)
    log = []
    k.schedule(0.5, lambda: log.append("timer"))
    threading.Timer(0.05, lambda: k.post(lambda: (log.append("late post"), k.halt()))).start()
    k.run()
    assert log == ["timer", "late post"]


def test_posted_callback_stops_run_through_the_predicate():
    k = RealtimeKernel(time_scale=1.0)
    done = []
    threading.Timer(0.02, lambda: k.post(lambda: done.append(True))).start()
    start = time.monotonic()
    k.run(stop=lambda: bool(done))
    assert done and time.monotonic() - start < 1.0


def test_realtime_run_until_with_nothing_scheduled_waits_for_the_wall_clock():
    k = RealtimeKernel(time_scale=100.0)
    start = time.monotonic()
    assert k.run(until=2.0) == 0
    elapsed = time.monotonic() - start
    assert 0.015 <= elapsed <= 0.2
    assert k.now() == 2.0


def test_realtime_step_sleeps_until_the_next_event():
    k = RealtimeKernel(time_scale=20.0)
    log = []
    k.schedule(0.4, lambda: log.append(k.now()))
    start = time.monotonic()
    assert k.step()
    assert time.monotonic() - start >= 0.015
    assert log == [0.4]
    assert not k.step()


def test_realtime_kernel_rejects_a_bad_time_scale():
    for bad in (0.0, -1.0, math.inf, math.nan):
        with pytest.raises(ValueError):
            RealtimeKernel(time_scale=bad)
