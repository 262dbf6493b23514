"""Safety supervisor: every rule trips and does not trip where it should; latching and reset."""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import pytest

from backend.control.safety import (
    HARD_MAX_CEILING_N,
    JOINT_RANGE_DEG,
    SENSOR_JOINT,
    CycleInput,
    SafetyLimits,
    SafetySupervisor,
    Trip,
    TripAction,
    TripCode,
    validate_target_force,
)
from device.calibration import DEFAULT_CALIBRATION, RAW_MAX_VALID, RAW_MIN_VALID
from device.frames import Fault, SensorFrame, Status

DT_US = 5000
REST_N = (6.0,) * 7
ANGLES = (5.0, 5.0, 5.0, 5.0)
VENT, SAFE = TripAction.VENT_JOINT, TripAction.SAFE_STATE


class Feed:
    """Builds consecutive frames (board clock advancing 5 ms) and runs them through a supervisor."""

    def __init__(self, limits: SafetyLimits | None = None) -> None:
        self.sup = SafetySupervisor(limits or SafetyLimits())
        self.time_us = 0
        self.count = 0

    def frame(
        self,
        forces: Sequence[float] = REST_N,
        angles: Sequence[float] = ANGLES,
        raw: Sequence[int] | None = None,
        supply_kpa: float = 100.0,
        status: int = 0,
        faults: int = 0,
        advance: bool = True,
    ) -> SensorFrame:
        self.time_us += DT_US if advance else 0
        if raw is None:  # the frame counter's parity keeps a healthy sensor's count changing
            raw = [
                DEFAULT_CALIBRATION.to_counts(0.0 if math.isnan(f) else f) + (self.count + s) % 2
                for s, f in enumerate(forces)
            ]
        self.count += 1
        return SensorFrame(
            tuple(raw), tuple(forces), (10.0,) * 4, tuple(angles), supply_kpa, self.time_us,
            status, faults, 0,
        )  # fmt: skip

    def step(self, moving: int | None = None, no_frame: bool = False, **kw: Any) -> list[Trip]:
        """One cycle; ``kw`` are frame() arguments or late / fitting / supply_check."""
        late, fitting = kw.pop("late", False), kw.pop("fitting", False)
        supply_check = kw.pop("supply_check", True)
        frame = None if no_frame else self.frame(**kw)
        inp = CycleInput(frame, late, moving, fitting, JOINT_RANGE_DEG, supply_check)
        return self.sup.check(inp)


def codes(trips: Sequence[Trip]) -> list[TripCode]:
    return [t.code for t in trips]


def desc(trip: Trip) -> tuple[TripCode, int | None, int | None, TripAction]:
    """(code, joint, sensor, action) of a trip."""
    return trip.code, trip.joint, trip.sensor, trip.action


@pytest.fixture
def feed() -> Feed:
    # one frame above the ceiling trips here, so each rule is seen in one step; the default
    # two-frame persistence has its own tests below
    return Feed(SafetyLimits(ceiling_samples=1, ceiling_margin_n=0.0))


def test_sensor_joint_map_and_normal_frames_never_trip(feed: Feed) -> None:
    assert SENSOR_JOINT == (1, 1, 2, 2, 3, 3, 4)
    for n in range(300):
        assert feed.step(moving=1 + n // 100, fitting=True) == []
    assert not feed.sup.tripped and feed.sup.latched == ()


# --- limits and target ---------------------------------------------------------------------------
def test_default_limits() -> None:
    lim = SafetyLimits()
    assert (lim.ceiling_n, lim.target_min_n, lim.target_max_n) == (8.0, 3.0, 6.5)
    assert (lim.stale_cycles, lim.stuck_cycles, lim.overrun_streak) == (3, 20, 5)
    assert (lim.supply_min_kpa, lim.supply_max_kpa, lim.dt_s) == (80.0, 140.0, 0.005)
    assert SafetyLimits(ceiling_n=HARD_MAX_CEILING_N).ceiling_n == 10.0


@pytest.mark.parametrize("ceiling", [HARD_MAX_CEILING_N + 0.1, 12.0, 0.0, -1.0, math.nan])
def test_ceiling_out_of_bounds_refused(ceiling: float) -> None:
    with pytest.raises(ValueError, match="force ceiling must be above 0 and at most 10 N"):
        SafetyLimits(ceiling_n=ceiling)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"ceiling_n": 6.0}, "target range"),  # the 6.5 N maximum target would always trip
        ({"stale_cycles": 0}, "stale_cycles"),
        ({"supply_min_kpa": 150.0}, "supply range"),
        ({"dt_s": 0.0}, "dt_s"),
        # no setting may switch a rule off (a bug hunt, 2026-12-16, found these accepted, and
        # the settings API edits them)
        ({"target_max_n": 8.0}, r"highest target \(8 N\) must stay 1\.5 N below the force ceiling"),
        ({"target_max_n": 6.6}, "must stay 1.5 N below"),
        ({"ceiling_n": 9.0, "target_max_n": 7.6}, "must stay 1.5 N below"),
        ({"force_rate_limit_n_s": 1e300}, "force_rate_limit_n_s must be at most 500 N/s"),
        ({"approach_speed_limit_deg_s": 41.0}, "approach_speed_limit_deg_s must be at most 40"),
        ({"supply_min_kpa": 0.0}, "supply_min_kpa must be at least 50 kPa"),
        ({"supply_max_kpa": 1e300}, "supply_max_kpa must be at most 300 kPa"),
    ],
)
def test_inconsistent_limits_refused(kwargs: dict[str, float], match: str) -> None:
    with pytest.raises(ValueError, match=match):
        SafetyLimits(**kwargs)  # type: ignore[arg-type]


def test_target_inside_band_accepted_outside_refused_in_plain_words() -> None:
    assert [validate_target_force(f) for f in (3.0, 6.0, 6.5)] == [3.0, 6.0, 6.5]
    with pytest.raises(ValueError) as err:
        validate_target_force(9.5)
    assert str(err.value) == "target force must be between 3 and 6.5 N, got 9.5 N"
    with pytest.raises(ValueError, match=r"between 3 and 6\.5 N, got 7 N"):
        validate_target_force(7.0)  # inside the comfortable band, but cannot be held under 8 N
    with pytest.raises(ValueError, match=r"between 3 and 6\.5 N, got 2\.9 N"):
        validate_target_force(2.9)
    wide = SafetyLimits(ceiling_n=9.5, target_max_n=8.0)  # a site may widen it with the ceiling
    assert validate_target_force(8.0, wide) == 8.0


def test_the_edges_of_the_bounded_limits_are_accepted() -> None:
    SafetyLimits(ceiling_n=9.0, target_max_n=7.5, force_rate_limit_n_s=500.0,
                 approach_speed_limit_deg_s=40.0, supply_min_kpa=50.0, supply_max_kpa=300.0)


@pytest.mark.parametrize("force", [math.nan, math.inf, -math.inf])
def test_target_not_a_number_refused(force: float) -> None:
    with pytest.raises(ValueError, match=r"target force must be a number between 3 and 6\.5 N"):
        validate_target_force(force)


# --- force ceiling -------------------------------------------------------------------------------
def test_force_ceiling_trips_and_vents_the_joint(feed: Feed) -> None:
    (trip,) = feed.step(forces=(6, 6, 6, 8.2, 6, 6, 6))  # P2,2 → joint 2
    assert desc(trip) == (TripCode.FORCE_CEILING, 2, 3, VENT)
    assert "Joint 2 pressed too hard (8.2 N, close to the 8 N limit)" in trip.message


def test_force_at_ceiling_does_not_trip_and_the_configured_limit_is_used(feed: Feed) -> None:
    assert feed.step(forces=(8.0,) * 7) == []
    feed = Feed(
        SafetyLimits(ceiling_n=7.0, target_max_n=5.5, ceiling_samples=1, ceiling_margin_n=0.0)
    )
    assert feed.step(forces=(7.0,) * 7) == []
    assert codes(feed.step(forces=(7.0,) * 6 + (7.1,))) == [TripCode.FORCE_CEILING]


def test_one_noisy_sample_above_the_ceiling_does_not_trip_but_two_do() -> None:
    feed = Feed()  # default: two frames in a row above 7.5 N
    assert feed.step(forces=(6, 6, 6, 7.8, 6, 6, 6)) == []
    assert feed.step(forces=(6,) * 7) == []  # the spike is gone: the count restarts
    assert feed.step(forces=(6, 6, 6, 7.8, 6, 6, 6)) == []
    (trip,) = feed.step(forces=(6, 6, 6, 7.9, 6, 6, 6))
    assert desc(trip) == (TripCode.FORCE_CEILING, 2, 3, VENT)


def test_the_trip_comes_a_margin_below_the_ceiling() -> None:
    # a press still rising when it is confirmed must be released before it reaches 8 N
    feed = Feed()  # defaults: ceiling 8 N, margin 0.5 N, two frames
    assert feed.step(forces=(6, 6, 6, 7.5, 6, 6, 6)) == []
    assert feed.step(forces=(6, 6, 6, 7.5, 6, 6, 6)) == []  # at the trip level: not above it
    assert feed.step(forces=(6, 6, 6, 7.6, 6, 6, 6)) == []
    (trip,) = feed.step(forces=(6, 6, 6, 7.7, 6, 6, 6))
    assert trip.code is TripCode.FORCE_CEILING and "8 N limit" in trip.message


def test_a_single_frame_well_above_the_ceiling_trips_at_once() -> None:
    feed = Feed()
    assert feed.step(forces=(6, 6, 6, 8.4, 6, 6, 6)) == []  # could still be one noisy sample
    feed = Feed()
    (trip,) = feed.step(forces=(6, 6, 6, 8.6, 6, 6, 6))  # no noise makes 8.6 N of 7 N
    assert trip.code is TripCode.FORCE_CEILING and trip.joint == 2


# --- stale data ----------------------------------------------------------------------------------
def test_stale_trips_on_third_missing_frame(feed: Feed) -> None:
    feed.step()
    assert feed.step(no_frame=True) == [] and feed.step(no_frame=True) == []
    (trip,) = feed.step(no_frame=True)
    assert desc(trip) == (TripCode.STALE_DATA, None, None, SAFE)


def test_frame_whose_board_time_did_not_advance_is_stale(feed: Feed) -> None:
    feed.step()
    assert feed.step(advance=False) == [] and feed.step(no_frame=True) == []
    assert codes(feed.step(advance=False)) == [TripCode.STALE_DATA]


def test_fresh_frame_resets_stale_count_and_a_wrapped_clock_recovers(feed: Feed) -> None:
    for _ in range(10):
        assert feed.step() == []
        assert feed.step(no_frame=True) == [] and feed.step(no_frame=True) == []
    assert feed.step() == []
    feed.time_us = -DT_US  # board clock wraps to 0: one stale cycle, then fresh again
    assert feed.step() == [] and feed.step() == [] and feed.step(no_frame=True) == []
    assert not feed.sup.tripped


# --- invalid sensors -----------------------------------------------------------------------------
def test_nan_force_trips_invalid_and_is_never_zero(feed: Feed) -> None:
    # P1,1 NaN, its partner 0.1 N, joint 1 at the end of its range: read as 0 N this would be
    # NO_CONTACT; it must be SENSOR_INVALID and nothing else
    forces = (math.nan, 0.1, 6, 6, 6, 6, 6)
    trips = feed.step(forces=forces, angles=(19.9, 0, 0, 0), moving=1, fitting=True)
    assert [desc(t) for t in trips] == [(TripCode.SENSOR_INVALID, 1, 0, VENT)]
    assert "P1,1" in trips[0].message


@pytest.mark.parametrize("raw", [RAW_MIN_VALID - 1, RAW_MAX_VALID, 4095, 0])
def test_raw_out_of_range_trips_invalid(feed: Feed, raw: int) -> None:
    (trip,) = feed.step(raw=[2000] * 6 + [raw])
    assert desc(trip) == (TripCode.SENSOR_INVALID, 4, 6, VENT)
    assert ("too much force" in trip.message) == (raw >= RAW_MAX_VALID)


@pytest.mark.parametrize("raw", [RAW_MIN_VALID, RAW_MAX_VALID - 1])
def test_raw_at_valid_edges_does_not_trip(feed: Feed, raw: int) -> None:
    assert feed.step(raw=[raw] * 7, forces=(1.0,) * 7) == []


def test_nan_angle_and_malformed_frame_trip_invalid(feed: Feed) -> None:
    (trip,) = feed.step(angles=(5.0, math.nan, 5.0, 5.0))
    assert desc(trip) == (TripCode.SENSOR_INVALID, 2, None, VENT)
    (trip,) = Feed().step(forces=(6.0,) * 6)
    assert desc(trip) == (TripCode.SENSOR_INVALID, None, None, SAFE)


# --- stuck sensor --------------------------------------------------------------------------------
def _bending(n: int, joint: int = 2) -> tuple[float, ...]:
    angles = [5.0] * 4
    angles[joint - 1] = 5.0 + 0.01 * n  # the keel keeps bending, 0.01° a frame
    return tuple(angles)


def test_stuck_raw_trips_after_stuck_cycles_while_joint_moves(feed: Feed) -> None:
    raws = [1900 + s for s in range(7)]
    n_stuck = SafetyLimits().stuck_cycles
    for n in range(n_stuck - 1):
        assert feed.step(raw=raws, forces=(5.0,) * 7, angles=_bending(n), moving=2) == []
    trips = feed.step(raw=raws, forces=(5.0,) * 7, angles=_bending(n_stuck - 1), moving=2)
    assert [desc(t) for t in trips] == [(TripCode.SENSOR_STUCK, 2, 2, VENT)]  # one for the pair


def test_a_quiet_still_or_unloaded_sensor_is_not_stuck(feed: Feed) -> None:
    raws = [1900] * 7
    for _ in range(300):  # pressed, but the keel is not moving: a steady count is plausible
        assert feed.step(raw=raws, forces=(5.0,) * 7, moving=2) == []
    for n in range(300):  # moving, but nothing touches the sensor yet
        assert feed.step(raw=raws, forces=(0.0,) * 7, angles=_bending(n), moving=2) == []


def test_stuck_raw_does_not_trip_when_locked_or_for_other_joints(feed: Feed) -> None:
    for _ in range(150):
        assert feed.step(raw=[1900] * 7, moving=None) == []
    for n in range(150):  # joint 1 moves and its pair changes; the others are frozen but locked
        assert feed.step(raw=[1900 + n % 2] * 2 + [1900] * 5, moving=1) == []


def test_stuck_count_restarts_when_the_joint_stops(feed: Feed) -> None:
    for n in range(121):
        assert feed.step(raw=[1900] * 7, moving=None if n == 60 else 4) == []


# --- loop overrun --------------------------------------------------------------------------------
def test_overrun_trips_on_fifth_late_cycle(feed: Feed) -> None:
    for _ in range(4):
        assert feed.step(late=True) == []
    (trip,) = feed.step(late=True)
    assert desc(trip) == (TripCode.LOOP_OVERRUN, None, None, SAFE)


def test_broken_late_streak_does_not_trip(feed: Feed) -> None:
    for n in range(50):  # four late cycles, then one on time
        assert feed.step(late=n % 5 != 4) == []


# --- supply pressure -----------------------------------------------------------------------------
@pytest.mark.parametrize("kpa", [79.9, 140.1, 0.0, math.nan])
def test_supply_out_of_range_trips(feed: Feed, kpa: float) -> None:
    (trip,) = feed.step(supply_kpa=kpa)
    assert desc(trip) == (TripCode.SUPPLY_PRESSURE, None, None, SAFE)
    assert "80–140 kPa" in trip.message


@pytest.mark.parametrize(("kpa", "check"), [(80.0, True), (120.0, True), (140.0, True), (0, False)])
def test_supply_in_range_or_unchecked_does_not_trip(feed: Feed, kpa: float, check: bool) -> None:
    assert feed.step(supply_kpa=kpa, supply_check=check) == []


# --- force rate ----------------------------------------------------------------------------------
def ramp(feed: Feed, rate_n_s: float, moving: int | None, start_n: float = 1.0) -> list[Trip]:
    """Joint 1's pair changing at rate_n_s for 6 frames; returns every trip."""
    out: list[Trip] = []
    for n in range(6):
        f = start_n + rate_n_s * n * 0.005
        out += feed.step(forces=(f, f + 0.05, 6, 6, 6, 6, 6), moving=moving)
    return out


def test_force_rate_trips_when_moving_in_contact(feed: Feed) -> None:
    (trip,) = ramp(feed, 200.0, moving=1)
    assert desc(trip) == (TripCode.FORCE_RATE, 1, None, VENT)
    assert "200 N/s" in trip.message


@pytest.mark.parametrize(
    "case",
    [(140.0, 1, 1.0), (200.0, None, 1.0), (200.0, 2, 1.0), (-200.0, 1, 7.9)],
    ids=["below-limit", "locked", "other-joint-moving", "falling"],
)
def test_force_rate_does_not_trip(feed: Feed, case: tuple[float, int | None, float]) -> None:
    assert ramp(feed, *case) == []


@pytest.mark.parametrize("n_free", [1, 4])
def test_impact_from_free_space_trips_force_rate_once_history_spans_4(n_free: int) -> None:
    feed = Feed()
    for _ in range(n_free):
        assert feed.step(forces=(0.0, 0.0, 6, 6, 6, 6, 6), moving=1) == []
    # 0 → 4 N over 4 samples (20 ms) = 200 N/s; with less history there is no rate yet
    trips = feed.step(forces=(4.0, 4.1, 6, 6, 6, 6, 6), moving=1)
    assert codes(trips) == ([TripCode.FORCE_RATE] if n_free == 4 else [])


# --- approach speed ------------------------------------------------------------------------------
def sweep(feed: Feed, speed_deg_s: float, moving: int | None, force_n: float) -> list[Trip]:
    """Joint 3 bending at speed_deg_s for 10 frames with force_n on its pair."""
    out: list[Trip] = []
    for n in range(10):
        angles = (5, 5, 2.0 + speed_deg_s * n * 0.005, 5)
        out += feed.step(forces=(6, 6, 6, 6, force_n, force_n, 6), angles=angles, moving=moving)
    return out


def test_approach_speed_trips_in_contact(feed: Feed) -> None:
    (trip,) = sweep(feed, 40.0, moving=3, force_n=1.0)
    assert desc(trip) == (TripCode.APPROACH_SPEED, 3, None, VENT)


@pytest.mark.parametrize(
    "case",
    [(25.0, 3, 1.0), (40.0, 3, 0.1), (-60.0, 3, 1.0), (40.0, None, 1.0)],
    ids=["below-limit", "not-touching", "moving-away", "locked"],
)
def test_approach_speed_does_not_trip(feed: Feed, case: tuple[float, int | None, float]) -> None:
    assert sweep(feed, *case) == []


# --- no contact ----------------------------------------------------------------------------------
def test_no_contact_at_end_of_range_trips(feed: Feed) -> None:
    forces = (6, 6, 0.1, 0.05, 6, 6, 6)
    (trip,) = feed.step(forces=forces, angles=(20, 14.8, 0, 0), moving=2, fitting=True)
    assert desc(trip) == (TripCode.NO_CONTACT, 2, None, VENT)
    assert "not in position" in trip.message


@pytest.mark.parametrize(
    "case",
    [(0.2, 14.8, True), (0.1, 14.6, True), (0.1, 14.8, False)],
    ids=["touching", "short-of-range-end", "not-fitting"],
)
def test_no_contact_not_tripped(feed: Feed, case: tuple[float, float, bool]) -> None:
    force_n, angle_deg, fitting = case
    forces = (6, 6, force_n, force_n, 6, 6, 6)
    assert feed.step(forces=forces, angles=(20, angle_deg, 0, 0), moving=2, fitting=fitting) == []


# --- board status and fault bits -----------------------------------------------------------------
BOARD_BITS = [
    (Status.DEADMAN, TripCode.BOARD_DEADMAN),
    (Status.ESTOP, TripCode.BOARD_ESTOP),
    (Status.CEILING, TripCode.BOARD_CEILING),
]


@pytest.mark.parametrize(("bit", "code"), BOARD_BITS)
def test_board_status_bits_trip_and_ordinary_bits_do_not(
    feed: Feed, bit: Status, code: TripCode
) -> None:
    ordinary = Status.LIFT_UP | Status.LIFT_DOWN | Status.LIFT_MOVING | Status.HATCH_OPEN
    assert feed.step(status=int(ordinary)) == []
    (trip,) = feed.step(status=int(bit | Status.LIFT_UP))
    assert desc(trip) == (code, None, None, SAFE)


def test_board_fault_bits_trip_per_joint_and_board(feed: Feed) -> None:
    sensor, board = feed.step(faults=int(Fault.SENSOR_4 | Fault.WATCHDOG | 0x8000))
    assert desc(sensor) == (TripCode.BOARD_FAULT, 3, 4, VENT) and "P3,1" in sensor.message
    assert desc(board) == (TripCode.BOARD_FAULT, None, None, SAFE)
    assert "restarted" in board.message and "0x8000" in board.message


# --- latching and reset --------------------------------------------------------------------------
def test_trips_latch_and_are_reported_once_per_code_and_joint(feed: Feed) -> None:
    high = (9.0, 9.0, 6, 6, 6, 6, 6)
    first = feed.step(forces=high)
    assert codes(first) == [TripCode.FORCE_CEILING]  # both P1,x over: one trip for joint 1
    assert feed.step(forces=high) == []
    assert feed.step() == []  # the force came back down: still latched
    assert feed.sup.tripped and feed.sup.latched == tuple(first)
    (second,) = feed.step(forces=(6, 6, 6, 6, 6, 6, 9.0))
    assert second.joint == 4
    assert feed.sup.latched == (first[0], second)


def test_reset_clears_latch_and_a_persisting_condition_trips_again(feed: Feed) -> None:
    feed.step(forces=(9.0,) + (6.0,) * 6)
    feed.step(no_frame=True)
    feed.step(no_frame=True)
    feed.sup.reset()
    assert not feed.sup.tripped and feed.sup.latched == ()
    assert feed.step(no_frame=True) == []  # the stale count started again from zero
    assert codes(feed.step(forces=(9.0,) + (6.0,) * 6)) == [TripCode.FORCE_CEILING]


def test_frozen_board_clock_stays_stale_across_reset(feed: Feed) -> None:
    for n in range(4):
        feed.step(advance=n == 0)
    feed.sup.reset()
    assert feed.step(advance=False) == [] and feed.step(advance=False) == []
    assert codes(feed.step(advance=False)) == [TripCode.STALE_DATA]


def test_every_message_tells_the_caregiver_what_to_do() -> None:
    trips = Feed(SafetyLimits(ceiling_samples=1, ceiling_margin_n=0.0)).step(
        forces=(9.0, math.nan, 6, 6, 6, 6, 6),
        supply_kpa=10.0,
        status=int(Status.ESTOP | Status.DEADMAN | Status.CEILING),
        faults=int(Fault.SUPPLY | Fault.SENSOR_6),
    )
    assert len(trips) == 8
    for trip in trips:
        assert "{" not in trip.message and "reset" in trip.message.lower()


def test_bad_moving_joint_refused(feed: Feed) -> None:
    with pytest.raises(ValueError, match="moving_joint"):
        feed.step(moving=5)


def test_a_nan_cylinder_position_trips_invalid() -> None:
    feed = Feed()
    frame = feed.frame()
    bad = SensorFrame(
        frame.raw, frame.force_n, (10.0, math.nan, 10.0, 10.0), frame.angle_deg,
        frame.supply_kpa, frame.board_time_us, 0, 0, 0,
    )  # fmt: skip
    trips = feed.sup.check(CycleInput(bad))
    assert [t.code for t in trips] == [TripCode.SENSOR_INVALID] and trips[0].joint == 2


@pytest.mark.parametrize(("stroke_mm", "trips"), [
    (0.0, False), (45.0, False), (-0.4, False), (45.4, False),  # the travel, and read noise
    (-0.6, True), (45.6, True), (-50.0, True), (-1e6, True), (math.inf, True),
])
def test_a_cylinder_position_beyond_its_travel_trips_invalid(stroke_mm: float,
                                                             trips: bool) -> None:
    # a glitching encoder: the inner loop would drive the valve to an end on it (bug hunt,
    # 2026-12-16: −50 mm reached 8.4–9.1 N before the force ceiling tripped)
    feed = Feed()
    frame = feed.frame()
    bad = SensorFrame(
        frame.raw, frame.force_n, (10.0, 10.0, stroke_mm, 10.0), frame.angle_deg,
        frame.supply_kpa, frame.board_time_us, 0, 0, 0,
    )  # fmt: skip
    got = feed.sup.check(CycleInput(bad))
    if trips:
        assert [(t.code, t.joint) for t in got] == [(TripCode.SENSOR_INVALID, 3)]
    else:
        assert got == []


@pytest.mark.parametrize(("angle_deg", "trips"), [
    (0.0, False), (-0.9, False), (-1.1, True), (-45.0, True), (math.inf, True),
])
def test_an_angle_beyond_its_range_trips_invalid(feed: Feed, angle_deg: float,
                                                 trips: bool) -> None:
    got = feed.step(angles=(5.0, 5.0, 5.0, angle_deg))
    assert [(t.code, t.joint) for t in got] == ([(TripCode.SENSOR_INVALID, 4)] if trips else [])
    high = JOINT_RANGE_DEG[3] + (1.1 if trips else 0.9)
    got = Feed(SafetyLimits(ceiling_samples=1, ceiling_margin_n=0.0)).step(
        angles=(5.0, 5.0, 5.0, high))
    assert [(t.code, t.joint) for t in got] == ([(TripCode.SENSOR_INVALID, 4)] if trips else [])
