"""Real-time pacing (device/sim/pacing.py): absolute deadlines, lateness, a short real run."""

from __future__ import annotations

import time

import pytest

from device.frames import CommandFrame, SensorFrame
from device.sim.pacing import Pacer, run_paced
from device.sim.patients import TABLE2_PATIENTS
from device.sim.plant import DT_S, PlantConfig, ShieldPlant


class FakeClock:
    """A clock that only moves when the loop sleeps or 'works'."""

    def __init__(self) -> None:
        self.now = 100.0
        self.sleeps: list[float] = []

    def __call__(self) -> float:
        return self.now

    def sleep(self, s: float) -> None:
        self.sleeps.append(s)
        self.now += s

    def work(self, s: float) -> None:
        self.now += s


def fake_pacer(period: float = 0.005, **kw: float) -> tuple[Pacer, FakeClock]:
    clock = FakeClock()
    return Pacer(period, clock=clock, sleep=clock.sleep, **kw), clock


def test_deadlines_are_absolute_no_drift() -> None:
    pacer, clock = fake_pacer()
    pacer.start()
    work = [0.001, 0.0042, 0.0003, 0.0049, 0.002] * 200
    for k, w in enumerate(work, start=1):
        clock.work(w)
        assert pacer.wait() == 0.0
        assert clock.now == pytest.approx(100.0 + k * 0.005, abs=1e-9)  # on the grid, always
    st = pacer.stats
    assert st.cycles == 1000 and st.late_cycles == 0 and st.resyncs == 0
    assert st.elapsed_s == pytest.approx(5.0)


def test_a_late_cycle_is_counted_and_the_loop_catches_up() -> None:
    pacer, clock = fake_pacer()
    pacer.start()
    clock.work(0.001)
    pacer.wait()
    clock.work(0.0125)  # a 12.5 ms hiccup: deadline 2 missed by 7.5 ms
    assert pacer.wait() == pytest.approx(0.0075)
    # deadline 3 (15 ms) passed too: no sleep, 2.5 ms late, then back on the grid at 20 ms
    assert pacer.wait() == pytest.approx(0.0025)
    clock.work(0.001)
    assert pacer.wait() == 0.0
    assert clock.now == pytest.approx(100.020)
    st = pacer.stats
    assert st.late_cycles == 2
    assert st.max_lateness_s == pytest.approx(0.0075)
    assert st.mean_lateness_s == pytest.approx(0.010 / 4)


def test_sleep_jitter_within_tolerance_is_not_late() -> None:
    pacer, clock = fake_pacer(late_tolerance_s=0.001)
    pacer.start()
    clock.work(0.0055)  # 0.5 ms past the deadline: reported, but not a late cycle
    assert pacer.wait() == pytest.approx(0.0005)
    assert pacer.stats.late_cycles == 0
    assert pacer.stats.max_lateness_s == pytest.approx(0.0005)


def test_a_long_stall_resyncs_instead_of_bursting() -> None:
    pacer, clock = fake_pacer(max_catchup_s=0.05)
    pacer.start()
    clock.work(1.0)  # a second lost
    pacer.wait()
    assert pacer.stats.resyncs == 1
    t = clock.now
    pacer.wait()  # the grid restarted: one period from the stall's end, not 200 back-to-back
    assert clock.now == pytest.approx(t + 0.005)


def test_bad_period() -> None:
    with pytest.raises(ValueError, match="period_s must be a positive"):
        Pacer(0.0)
    with pytest.raises(ValueError, match="speed must be > 0"):
        run_paced(ShieldPlant(TABLE2_PATIENTS[0]), lambda f: CommandFrame(5.0, 0, 0, False, 0), 1,
                  speed=-1.0)


def hold_command(frame: SensorFrame | None) -> CommandFrame:
    seq = 0 if frame is None else (frame.cmd_seq + 1) & 0xFFFF
    return CommandFrame(5.0, 0, 0, False, seq)


def test_a_short_real_time_run_is_not_faster_than_real_time() -> None:
    plant = ShieldPlant(TABLE2_PATIENTS[0], PlantConfig(start_raised=True))
    got: list[tuple[float, SensorFrame]] = []
    t0 = time.perf_counter()
    stats = run_paced(
        plant, hold_command, 40, on_frame=lambda f: got.append((time.perf_counter(), f))
    )
    wall = time.perf_counter() - t0
    n = 40
    assert stats.cycles == n and len(got) == n
    assert plant.t_s == pytest.approx(n * DT_S)
    assert wall >= n * DT_S * 0.999
    assert stats.elapsed_s >= n * DT_S * 0.999
    # each frame is delivered no earlier than the time it describes
    for t, f in got:
        assert t - t0 >= f.board_time_us * 1e-6 * 0.999
    assert [f.cmd_seq for _, f in got] == list(range(n))
    # lateness is reported (its size depends on the machine: not asserted)
    assert stats.late_cycles >= 0 and stats.max_lateness_s >= 0.0
    assert "late" in str(stats)


def test_unpaced_and_faster_pacing() -> None:
    plant = ShieldPlant(TABLE2_PATIENTS[0], PlantConfig(start_raised=True))
    stats = run_paced(plant, hold_command, 200, speed=None)
    assert stats.cycles == 200 and plant.t_s == pytest.approx(200 * DT_S)
    t0 = time.perf_counter()
    run_paced(plant, hold_command, 20, speed=4.0)
    assert time.perf_counter() - t0 >= 20 * DT_S / 4.0 * 0.999
