"""The board's own safety logic (device/board_logic.py): deadman, ceiling, E-STOP, rate limits."""

from __future__ import annotations

import math

import pytest

from device.board_logic import (
    DEADMAN_US,
    VENT_MASK,
    VENT_VALVE_V,
    BoardLogic,
    BoardLogicConfig,
    RateLimiter,
    vent_command,
)
from device.frames import CommandFrame, Fault, SensorFrame, Status
from device.messages import AckResult, FaultCode

OK, PRESENT = AckResult.OK, AckResult.FAULT_PRESENT


def cmd(seq: int, *, valve_v: float = 6.0, mask: int = 1, lift: int = 0, estop: bool = False,
        ack: bool = False) -> CommandFrame:
    return CommandFrame(valve_v, mask, lift, estop, seq, ack)


def frame(force_n: float = 1.0, *, raw: int = 1000, supply_kpa: float = 120.0,
          nan_at: int | None = None) -> SensorFrame:
    forces = [force_n] * 7
    if nan_at is not None:
        forces[nan_at] = math.nan
    return SensorFrame((raw,) * 7, tuple(forces), (0.0,) * 4, (0.0,) * 4, supply_kpa, 0,
                       int(Status.LIFT_UP), 0, 0)


def running(now_us: int = 0) -> BoardLogic:
    """A logic whose boot DEADMAN was acknowledged at ``now_us``."""
    logic = BoardLogic()
    assert logic.on_command(cmd(1, ack=True), now_us) == (OK,)
    logic.take_notices()
    return logic


def test_boots_latched_in_the_vent_state_not_the_locked_one() -> None:
    logic = BoardLogic()
    assert logic.latched == Status.DEADMAN
    out = logic.outputs()
    assert out == vent_command(0) == CommandFrame(VENT_VALVE_V, VENT_MASK, 0, False, 0)
    # every cylinder open to a retracting valve; never locked (a pressing joint would stay so)
    assert out.solenoid_mask == 0b1111 and out.valve_v < 5.0
    logic.on_command(cmd(7), 0)  # a command without ACK_FAULTS changes nothing
    assert logic.outputs() == vent_command(7) and logic.cmd_seq == 7


def test_acknowledged_commands_are_applied_and_echoed() -> None:
    logic = running()
    assert logic.on_command(cmd(2, valve_v=6.25, mask=0b0101, lift=-1), 5000) == ()
    assert logic.outputs() == CommandFrame(6.25, 0b0101, -1, False, 2)
    rep = logic.report(frame())
    assert rep.cmd_seq == 2 and rep.status == Status.LIFT_UP | Status.HATCH_OPEN
    assert logic.take_notices() == []


def test_deadman_fires_after_50_ms_without_a_command_and_latches() -> None:
    logic = running(now_us=0)
    logic.tick(DEADMAN_US - 5000)
    assert not logic.latched
    logic.tick(DEADMAN_US)
    assert logic.latched == Status.DEADMAN
    assert [n.code for n in logic.take_notices()] == [FaultCode.DEADMAN]
    assert logic.outputs() == vent_command(1)
    logic.on_command(cmd(2), DEADMAN_US + 5000)  # commands again: still latched, still venting
    assert logic.outputs().solenoid_mask == VENT_MASK
    logic.tick(DEADMAN_US * 3)
    assert logic.take_notices() == []  # no second report while latched
    assert logic.on_command(cmd(3, ack=True), DEADMAN_US * 3) == (OK,)
    assert logic.outputs() == CommandFrame(6.0, 1, 0, False, 3)


def test_each_command_restarts_the_deadman() -> None:
    logic = running(now_us=0)
    for k in range(1, 40):
        logic.on_command(cmd(k + 1), k * 45_000)
        logic.tick(k * 45_000 + 40_000)
    assert not logic.latched


def test_force_ceiling_vents_and_stays_latched_while_the_force_is_there() -> None:
    logic = running()
    logic.report(frame(9.0))  # at the ceiling: not above it
    assert not logic.latched
    rep = logic.report(frame(9.2))
    assert logic.latched == Status.CEILING and rep.status & Status.CEILING
    notices = logic.take_notices()
    assert [n.code for n in notices] == [FaultCode.FORCE_CEILING] and "9.2 N" in notices[0].text
    assert logic.outputs().solenoid_mask == VENT_MASK
    assert logic.on_command(cmd(2, ack=True), 0) == (PRESENT,)  # the force is still there
    logic.report(frame(3.0))
    assert logic.on_command(cmd(3, ack=True), 0) == (OK,)
    assert not logic.latched


def test_a_saturated_sensor_counts_as_above_the_ceiling() -> None:
    logic = running()
    rep = logic.report(frame(math.nan, raw=4095))
    assert logic.latched == Status.CEILING and rep.faults == 0x7F  # and every force is NaN


def test_nan_sensors_and_supply_set_fault_bits_reported_on_the_rising_edge() -> None:
    logic = running()
    rep = logic.report(frame(nan_at=2))
    assert rep.faults == Fault.SENSOR_2
    assert [n.code for n in logic.take_notices()] == [FaultCode.SENSOR_RANGE]
    logic.report(frame(nan_at=2))
    assert logic.take_notices() == []
    assert logic.report(frame()).faults == 0
    rep = logic.report(frame(supply_kpa=30.0))
    assert rep.faults == Fault.SUPPLY
    assert [n.code for n in logic.take_notices()] == [FaultCode.SUPPLY_RANGE]
    assert not logic.latched  # faults are reported, the host decides


def test_estop_latches_acks_its_rising_edge_and_clears_only_without_the_flag() -> None:
    logic = running()
    assert logic.on_command(cmd(2, estop=True), 0) == (OK,)
    assert logic.latched == Status.ESTOP and logic.outputs().solenoid_mask == VENT_MASK
    assert [n.code for n in logic.take_notices()] == [FaultCode.ESTOP]
    assert logic.on_command(cmd(3, estop=True), 0) == ()  # repeats: no ACK
    assert logic.on_command(cmd(4), 0) == ()
    assert logic.latched == Status.ESTOP  # released by the host: still latched
    assert logic.on_command(cmd(5, estop=True, ack=True), 0) == (PRESENT,)
    assert logic.on_command(cmd(6, ack=True), 0) == (OK,)
    assert not logic.latched and logic.outputs().valve_v == 6.0


def test_estop_and_ack_in_one_command_on_the_rising_edge() -> None:
    logic = running()
    assert logic.on_command(cmd(2, estop=True, ack=True), 0) == (OK, PRESENT)


def test_the_plant_never_gets_the_estop_flag() -> None:
    logic = running()
    logic.on_command(cmd(2, estop=True), 0)
    assert logic.outputs().estop is False  # the latch is the board's; the actuators vent


def test_hatch_interlock_blocks_raising_only() -> None:
    logic = running()
    logic.hatch_open = False
    logic.on_command(cmd(2, lift=1), 0)
    assert logic.outputs().lift == 0
    logic.on_command(cmd(3, lift=-1), 0)
    assert logic.outputs().lift == -1
    assert not logic.status & Status.HATCH_OPEN


def test_rate_limiter_allows_ten_per_second() -> None:
    limit = RateLimiter(10, 1_000_000)
    assert [limit.allow(k * 1000) for k in range(12)] == [True] * 10 + [False] * 2
    assert limit.suppressed == 2
    assert limit.allow(1_000_000) and not limit.allow(1_000_500)
    assert limit.allow(1_002_000)


@pytest.mark.parametrize(
    "kw", [{"deadman_us": 0}, {"force_ceiling_n": 0.0}, {"supply_min_kpa": 300.0}]
)
def test_config_refuses_settings_that_disable_a_rule(kw: dict[str, float]) -> None:
    with pytest.raises(ValueError):
        BoardLogicConfig(**kw)  # type: ignore[arg-type]
