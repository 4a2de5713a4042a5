"""Late inputs against a jump back in time (``seeknet_ros.stamps``)."""

from seeknet_ros.stamps import Arrival, StampOrder


def test_late_inputs_are_dropped_and_a_jump_back_restarts_after_enough_of_them():
    order = StampOrder(restart_after=3)
    assert order.arrived(10.0) is Arrival.NEW
    order.used(10.0)
    for _ in range(5):  # a paused camera re-sending its frame: late, never a jump back
        assert order.arrived(10.0) is Arrival.LATE
    assert [order.arrived(2.0) for _ in range(2)] == [Arrival.LATE] * 2
    assert order.arrived(11.0) is Arrival.NEW  # a newer input breaks the run of older ones
    assert [order.arrived(s) for s in (2.0, 2.1, 2.2)] == [
        Arrival.LATE, Arrival.LATE, Arrival.JUMPED_BACK
    ]  # fmt: skip
    assert order.last == 10.0  # kept for the caller's log line until it resets
    order.reset()
    assert order.arrived(2.2) is Arrival.NEW


def test_exact_stamps_compare_as_sec_nanosec_pairs():
    order = StampOrder()
    order.used((100, 999_999_999))
    assert order.arrived((101, 0)) is Arrival.NEW
    assert order.arrived((100, 999_999_999)) is Arrival.LATE
