"""Acoustic channel models: the thesis's fleet-wide blackouts, per-link loss, seeding."""

import math
import random

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from delphis.comms.channels import (BernoulliChannel, BlackoutChannel, BlackoutLog, Channel, PerfectChannel,
                                    acoustic_delay_s, make_channel)
from delphis.comms.errors import ChannelError, CommsError
from delphis.errors import DelphisError

HORIZON = 100_000.0


def up_fraction(channel, horizon=HORIZON):
    down = sum(end - start for start, end in channel.blackouts_until(horizon))
    return 1.0 - down / horizon


@pytest.mark.parametrize("success", [0.1, 0.3, 0.5, 0.7, 0.9])
def test_blackout_up_time_approaches_the_success_rate(success):
    ch = BlackoutChannel(success, 60.0, random.Random(1))
    assert up_fraction(ch) == pytest.approx(success, abs=0.02)
    samples = [ch.is_up(t * 3.0) for t in range(int(HORIZON / 3))]
    assert sum(samples) / len(samples) == pytest.approx(success, abs=0.03)


@pytest.mark.parametrize("success,max_s", [(0.1, 60.0), (0.5, 10.0), (0.9, 120.0)])
def test_blackouts_never_exceed_the_maximum(success, max_s):
    outages = BlackoutChannel(success, max_s, random.Random(2)).blackouts_until(20_000.0)
    assert outages
    assert max(end - start for start, end in outages) <= max_s
    assert all(a_end < b_start for (_, a_end), (b_start, _) in zip(outages, outages[1:]))


def test_cycle_length_is_uniform_up_to_the_maximum():
    ch = BlackoutChannel(0.5, 60.0, random.Random(3))
    outages = ch.blackouts_until(HORIZON)
    assert len(outages) == pytest.approx(HORIZON / 30.0, rel=0.05)
    lengths = [2 * (end - start) for start, end in outages[:-1]]
    assert max(lengths) <= 60.0 and max(lengths) > 59.0 and min(lengths) < 1.0


def test_is_up_agrees_with_the_blackout_intervals():
    ch = BlackoutChannel(0.6, 30.0, random.Random(4))
    outages = ch.blackouts_until(2000.0)
    for start, end in outages[:-1]:
        assert ch.is_up(start - 1e-6)
        assert not ch.is_up(start + 1e-6)
        assert not ch.is_up((start + end) / 2)
        assert ch.is_up(end + 1e-6)


def test_same_seed_gives_the_same_pattern_whatever_the_query_order():
    times = [t * 0.7 for t in range(3000)]
    forward = BlackoutChannel(0.5, 60.0, random.Random(9))
    a = [forward.is_up(t) for t in times]
    shuffled_times = times[:]
    random.Random(0).shuffle(shuffled_times)
    scattered = BlackoutChannel(0.5, 60.0, random.Random(9))
    answers = {t: scattered.is_up(t) for t in shuffled_times}
    assert [answers[t] for t in times] == a
    other = BlackoutChannel(0.5, 60.0, random.Random(10))
    assert [other.is_up(t) for t in times] != a


def test_pattern_does_not_depend_on_later_draws_from_the_shared_rng():
    rng1, rng2 = random.Random(5), random.Random(5)
    quiet = BlackoutChannel(0.5, 60.0, rng1)
    busy = BlackoutChannel(0.5, 60.0, rng2)
    pattern = []
    for t in range(2000):
        pattern.append(quiet.is_up(float(t)) == busy.is_up(float(t)))
        rng2.random()  # say, a noisy sensor sharing the run's generator
    assert all(pattern)


def test_blackouts_block_all_links_together():
    ch = BlackoutChannel(0.5, 60.0, random.Random(6))
    states = set()
    for t in range(0, 3000, 2):
        results = {ch.delivers(float(t), s, r) for s in range(1, 5) for r in range(1, 5) if s != r}
        assert len(results) == 1
        states |= results
    assert states == {True, False}


def test_success_one_is_always_up_and_zero_always_down():
    up = BlackoutChannel(1.0, 60.0, random.Random(7))
    down = BlackoutChannel(0.0, 60.0, random.Random(7))
    assert all(up.is_up(t * 1.3) for t in range(5000))
    assert not any(down.is_up(t * 1.3) for t in range(5000))
    assert up.blackouts_until(500.0) == []
    assert down.blackouts_until(500.0) == [(0.0, 500.0)]


@settings(max_examples=30, deadline=None)
@given(success=st.floats(0.05, 0.95), max_s=st.floats(1.0, 120.0), seed=st.integers(0, 2**32))
def test_blackout_invariants_hold_for_any_parameters(success, max_s, seed):
    ch = BlackoutChannel(success, max_s, random.Random(seed))
    outages = ch.blackouts_until(5000.0)
    assert all(0.0 < end - start <= max_s + 1e-9 for start, end in outages[:-1])
    assert all(0.0 <= start < end <= 5000.0 for start, end in outages)


def test_bernoulli_loses_the_expected_share_of_messages_independently_per_link():
    ch = BernoulliChannel(0.7, random.Random(8))
    got = [ch.delivers(t * 3.0, 1, r) for t in range(5000) for r in (2, 3, 4)]
    assert sum(got) / len(got) == pytest.approx(0.7, abs=0.015)
    split = [len({ch.delivers(float(t), 1, r) for r in (2, 3, 4)}) for t in range(200)]
    assert 2 in split  # some broadcasts reach one receiver and not another
    assert ch.is_up(5.0) and ch.blackouts_until(100.0) == []


def test_bernoulli_is_reproducible_for_a_seed():
    a = BernoulliChannel(0.5, random.Random(21))
    b = BernoulliChannel(0.5, random.Random(21))
    assert [a.delivers(t, 1, 2) for t in range(500)] == [b.delivers(t, 1, 2) for t in range(500)]


def test_perfect_channel_delivers_everything():
    ch = PerfectChannel()
    assert all(ch.delivers(float(t), 1, 2) for t in range(100))
    assert ch.blackouts_until(1e6) == []


def test_make_channel_builds_each_model_and_describes_it():
    rng = random.Random(0)
    assert isinstance(make_channel("perfect", 1.0, 60.0, rng), PerfectChannel)
    blackout = make_channel("blackout", 0.7, 45.0, rng)
    assert isinstance(blackout, BlackoutChannel) and isinstance(blackout, Channel)
    assert blackout.describe() == {"model": "blackout", "success": 0.7, "max_blackout_s": 45.0}
    assert make_channel("bernoulli", 0.4, rng=rng).describe() == {"model": "bernoulli", "success": 0.4}
    assert make_channel("perfect").describe() == {"model": "perfect", "success": 1.0}


@pytest.mark.parametrize("args,key,text", [
    (("blackhole", 0.5, 60.0), "model", "did you mean 'blackout'"),
    (("telepathy", 0.5, 60.0), "model", "choose one of"),
    (("blackout", 1.2, 60.0), "success", "from 0 to 1"),
    (("blackout", -0.1, 60.0), "success", "from 0 to 1"),
    (("bernoulli", math.nan, 60.0), "success", "from 0 to 1"),
    (("blackout", "0.5", 60.0), "success", "from 0 to 1"),
    (("blackout", True, 60.0), "success", "from 0 to 1"),
    (("blackout", 0.5, 0.0), "max_blackout_s", "positive"),
    (("blackout", 0.5, math.inf), "max_blackout_s", "positive"),
    (("perfect", 0.5, 60.0), "success", "delivers everything"),
])
def test_make_channel_refuses_bad_parameters_with_a_channel_error(args, key, text):
    with pytest.raises(ChannelError, match=text) as info:
        make_channel(*args, rng=random.Random(0))
    assert info.value.key == key
    assert isinstance(info.value, CommsError) and isinstance(info.value, DelphisError)


def test_random_models_need_the_run_rng():
    with pytest.raises(ValueError):
        make_channel("blackout", 0.5, 60.0, None)


def test_acoustic_delay():
    assert acoustic_delay_s(1500.0) == 1.0
    assert acoustic_delay_s(300.0, sound_speed=1500.0) == pytest.approx(0.2)
    assert acoustic_delay_s(0.0) == 0.0
    with pytest.raises(ValueError):
        acoustic_delay_s(-1.0)
    with pytest.raises(ValueError):
        acoustic_delay_s(10.0, sound_speed=0.0)


def test_the_blackout_log_announces_each_blackout_once_after_it_begins_with_its_real_end():
    ch = BlackoutChannel(0.5, 40.0, random.Random(1))
    truth = ch.blackouts_until(3000.0)
    log = BlackoutLog(ch, 40.0)
    announced = []
    for now in range(0, 2000):  # asked once a second, as the simulator and the emulator do
        for start, end in log.begun(float(now)):
            assert start <= now < start + 1.0  # at the first asking after it began
            announced.append((start, end))
    assert announced == [span for span in truth if span[0] < 2000.0]
    assert any(end > start + 1.0 for start, end in announced)  # ends that were not clipped at "now"
