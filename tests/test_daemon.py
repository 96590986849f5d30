"""The daemon over the scripted fake HAL on a virtual clock: adopt, hold, e-stop latency, faults, shutdown."""

from __future__ import annotations

import asyncio
import dataclasses
import os
import signal
import socket
import threading
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from structlog.testing import capture_logs

from avisd.busworker import BusWorker
from avisd.commands.run import run_daemon
from avisd.config import Config
from avisd.control import INVALID_PARAMS, METHOD_NOT_FOUND, REFUSED, ControlSocketError, RequestError
from avisd.daemon import Daemon
from avisd.records import TickRecord
from avisd.sdnotify import Notifier
from hal.errors import CommError, DeadlineExceeded, DeviceFault, DeviceMissing
from tests.conftest import run
from tests.fakes import HOME_RAD, FakeController, FakeHal

MakeDaemon = Callable[..., tuple[Daemon, FakeHal, FakeController]]


def calls_after(fake: FakeHal, index: int) -> list[str]:
    return fake.servos.names()[index:]


async def open_and_run(d: Daemon, ticks: int) -> None:
    await d.open()
    await d.run(max_ticks=ticks)


# ------------------------------------------------------------------------------------------ bus worker


def test_bus_worker_returns_the_result() -> None:
    async def go() -> int:
        w = BusWorker()
        try:
            return await w.call(lambda a, b: a + b, 2, 3, deadline_s=5.0)
        finally:
            w.close()

    assert run(go()) == 5


def test_bus_worker_runs_calls_off_the_event_loop_thread() -> None:
    async def go() -> bool:
        w = BusWorker()
        try:
            return await w.call(
                lambda: threading.current_thread() is not threading.main_thread(), deadline_s=5.0
            )
        finally:
            w.close()

    assert run(go())


def test_bus_worker_passes_exceptions_through() -> None:
    async def go() -> None:
        w = BusWorker()
        try:
            await w.call(_raise_comm, deadline_s=5.0)
        finally:
            w.close()

    with pytest.raises(CommError, match="crc"):
        run(go())


def _raise_comm() -> None:
    raise CommError("crc")


def test_hung_call_raises_deadline_exceeded_and_further_calls_fail_fast() -> None:
    release = threading.Event()

    async def go() -> tuple[str, str, int, int]:
        w = BusWorker()
        try:
            with pytest.raises(DeadlineExceeded) as first:
                await w.call(release.wait, deadline_s=0.02)
            with pytest.raises(DeadlineExceeded) as second:
                await w.call(lambda: 1, deadline_s=5.0)  # not queued behind the hung call
            release.set()
            while w.busy:
                await asyncio.sleep(0)
            value = await w.call(lambda: 7, deadline_s=5.0)  # recovered
            return str(first.value), str(second.value), w.busy_refused, value
        finally:
            release.set()
            w.close()

    first, second, refused, value = run(go())
    assert "did not finish within" in first
    assert second.startswith("bus busy")
    assert refused == 1
    assert value == 7


# --------------------------------------------------------------------------------------- start-up, hold


def test_open_adopts_the_pose_as_found_and_holds(make_daemon: MakeDaemon) -> None:
    d, fake, _ = make_daemon()
    run(open_and_run(d, 5))
    assert d.mode.value == "HOLD"
    assert fake.magnets.opened
    assert fake.servos.names()[0] == "open"
    assert "write_goals" not in fake.servos.names()  # nothing moves in HOLD
    assert fake.magnets.sets == []  # magnets stay as they are
    np.testing.assert_array_equal(d.status()["joints"]["goal_rad"], HOME_RAD)


def test_open_claims_the_magnets_before_touching_the_servos(make_daemon: MakeDaemon) -> None:
    order: list[str] = []
    d, fake, _ = make_daemon()
    magnets_open, servos_open = fake.magnets.open, fake.servos.open

    def open_magnets() -> Any:
        order.append("magnets")
        return magnets_open()

    def open_servos() -> Any:
        order.append("servos")
        return servos_open()

    fake.magnets.open = open_magnets  # type: ignore[method-assign]
    fake.servos.open = open_servos  # type: ignore[method-assign]
    run(d.open())
    assert order == ["magnets", "servos"]


def test_ready_then_stopping_sent_to_systemd(make_daemon: MakeDaemon, tmp_path: Path) -> None:
    path = str(tmp_path / "notify.sock")
    sink = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    sink.bind(path)
    sink.setblocking(False)
    try:
        d, _, _ = make_daemon(notifier=Notifier(environ={"NOTIFY_SOCKET": path}))

        async def go() -> None:
            await open_and_run(d, 2)
            await d.close()

        run(go())
        messages = []
        while True:
            try:
                messages.append(sink.recv(4096).decode())
            except BlockingIOError:
                break
    finally:
        sink.close()
    assert messages[0].startswith("READY=1\nSTATUS=HOLD")
    assert messages[-1].startswith("STOPPING=1")


def test_start_runs_the_controller_from_the_present_pose(make_daemon: MakeDaemon) -> None:
    d, fake, ctl = make_daemon()

    async def go() -> None:
        await d.open()
        await d.request("start", {})
        await d.run(max_ticks=3)

    run(go())
    assert d.mode.value == "RUN"
    np.testing.assert_array_equal(ctl.initial[0], HOME_RAD)
    assert ctl.steps == 3
    assert fake.servos.names().count("write_goals") == 3


def test_bus_watchdog_armed_before_the_first_run_write_and_disarmed_on_hold(make_daemon: MakeDaemon) -> None:
    d, fake, _ = make_daemon()

    async def go() -> None:
        await d.open()
        await d.request("start", {})
        await d.run(max_ticks=2)
        await d.request("stop", {})  # both feet attached: STOPPING -> HOLD at the next tick
        await d.run(max_ticks=2)

    run(go())
    calls = [c for c in fake.servos.calls if c[0] in ("set_watchdog", "write_goals", "hold")]
    assert calls[0] == ("set_watchdog", (True,))
    assert calls[1][0] == "write_goals"
    assert ("set_watchdog", (False,)) in calls
    assert d.mode.value == "HOLD"
    assert not fake.servos.watchdog_armed


def test_stopping_keeps_stepping_until_both_feet_are_attached(make_daemon: MakeDaemon) -> None:
    d, _, ctl = make_daemon(controller=FakeController(magnets=(True, False)))

    async def go() -> list[str]:
        await d.open()
        await d.request("start", {})
        await d.run(max_ticks=2)  # the controller lifts the hind foot
        await d.request("stop", {})
        modes: list[str] = []
        d.observers.append(lambda r: modes.append(r.mode))
        await d.run(max_ticks=3)
        ctl.magnets = (True, True)  # the gait puts the hind foot down again
        await d.run(max_ticks=3)
        return modes

    modes = run(go())
    assert modes[:4] == ["STOPPING"] * 4
    assert modes[-1] == "HOLD"


# ------------------------------------------------------------------------------------------------ e-stop


def test_estop_takes_effect_at_the_next_ticks_write(make_daemon: MakeDaemon) -> None:
    d, fake, ctl = make_daemon()
    calls_at_end: dict[int, int] = {}
    modes: dict[int, str] = {}

    def observe(rec: TickRecord) -> None:
        calls_at_end[rec.tick] = len(fake.servos.calls)
        modes[rec.tick] = rec.mode
        if rec.tick == 5:  # an operator's estop arrives between tick 5 and tick 6
            asyncio.get_running_loop().create_task(d.request("estop", {}))

    d.observers.append(observe)

    async def go() -> None:
        await d.open()
        await d.request("start", {})
        await d.run(max_ticks=10)

    run(go())
    tick6 = [c[0] for c in fake.servos.calls[calls_at_end[5] : calls_at_end[6]]]
    assert tick6 == ["read", "hold", "set_watchdog"]  # held at tick 6's write: one tick of latency
    later = [c[0] for c in fake.servos.calls[calls_at_end[6] :]]
    assert "write_goals" not in later
    assert modes[5] == "RUN" and modes[6] == "ESTOP"
    assert ctl.steps == 6  # ticks 0..5; frozen from tick 6 on
    assert d.mode.value == "ESTOP"


def test_estop_is_latched_until_reset(make_daemon: MakeDaemon) -> None:
    d, _, _ = make_daemon()

    async def go() -> None:
        await d.open()
        await d.request("estop", {})
        with pytest.raises(RequestError) as info:
            await d.request("start", {})
        assert info.value.code == REFUSED
        await d.run(max_ticks=2)
        await d.request("reset", {})

    run(go())
    assert d.mode.value == "HOLD"


# ------------------------------------------------------------------------------------------------ faults


def test_hung_servo_call_never_blocks_the_loop(make_daemon: MakeDaemon) -> None:
    d, fake, _ = make_daemon(bus_deadline_s=0.02)
    release = threading.Event()
    ticks: list[int] = []
    d.observers.append(lambda r: ticks.append(r.tick))

    async def go() -> None:
        await d.open()
        fake.servos.hang = release
        try:
            await d.run(max_ticks=10)
        finally:
            release.set()

    run(go())
    assert len(ticks) == 10  # the loop kept its ticks while the bus hung
    st = d.status()
    assert st["bus"]["deadline_exceeded"] == 1
    assert st["bus"]["busy_refused"] >= 5  # fail fast, not queued
    assert d.mode.value == "FAULT"
    assert "communication errors" in st["reason"]


def test_comm_errors_within_budget_are_tolerated(make_daemon: MakeDaemon, config: Config) -> None:
    d, fake, _ = make_daemon()
    fake.servos.fail_reads = [CommError("crc")] * config.dynamixel.error_budget
    run(open_and_run(d, 10))
    assert d.mode.value == "HOLD"
    assert d.status()["bus"]["comm_errors"] == config.dynamixel.error_budget


def test_comm_error_budget_exhausted_latches_fault(make_daemon: MakeDaemon, config: Config) -> None:
    d, fake, _ = make_daemon()
    fake.servos.fail_reads = [CommError("crc")] * (config.dynamixel.error_budget + 1)
    run(open_and_run(d, 10))
    assert d.mode.value == "FAULT"
    assert d.status()["faults"][0]["cause"] == "bus.comm_budget"


def test_fault_latches_and_holds(make_daemon: MakeDaemon) -> None:
    d, fake, ctl = make_daemon()
    marks: dict[str, int] = {}

    async def go() -> None:
        await d.open()
        await d.request("start", {})
        await d.run(max_ticks=3)
        marks["before"] = len(fake.servos.calls)
        fake.servos.fail_reads = [DeviceFault("M2 overload")]
        await d.run(max_ticks=5)  # reads succeed again after the one fault

    run(go())
    after = calls_after(fake, marks["before"])
    assert "hold" in after
    assert "write_goals" not in after
    assert d.mode.value == "FAULT"  # latched: healthy reads do not clear it
    assert ctl.steps == 3
    assert "M2 overload" in d.status()["reason"]


def test_reset_refused_while_the_cause_is_present_then_accepted(make_daemon: MakeDaemon) -> None:
    d, fake, _ = make_daemon()

    async def go() -> None:
        await d.open()
        fake.servos.hardware_error_raw = (0, 0, 0x20, 0, 0, 0)
        await d.run(max_ticks=2)
        with pytest.raises(RequestError) as info:
            await d.request("reset", {})
        assert info.value.code == REFUSED and "servo M2" in info.value.message
        fake.servos.hardware_error_raw = (0,) * 6
        await d.run(max_ticks=1)
        await d.request("reset", {})

    run(go())
    assert d.mode.value == "HOLD"


def test_each_fault_is_reported_once(make_daemon: MakeDaemon) -> None:
    d, fake, _ = make_daemon()
    fake.servos.hardware_error_raw = (0, 0, 0, 0, 0x20, 0)
    with capture_logs() as logs:
        run(open_and_run(d, 10))
    assert [e["cause"] for e in logs if e["event"] == "fault"] == ["servo.M4"]
    assert len(d.status()["faults"]) == 1


def test_stale_sensor_frame_is_a_fault(make_daemon: MakeDaemon, vclock: Any) -> None:
    d, fake, _ = make_daemon()

    async def go() -> None:
        await open_and_run(d, 2)
        fake.sensors.frozen = True  # the board stops sending
        await d.run(max_ticks=10)

    run(go())
    assert d.mode.value == "FAULT"
    assert d.status()["faults"][0]["cause"] == "sensors.stale"


def test_frames_skipped_by_a_late_tick_are_not_a_seq_gap(make_daemon: MakeDaemon, config: Config) -> None:
    # A port that does not count gaps (the sim): the tick only sees the newest frame, so a jump in seq
    # means frames the tick did not read, not frames the board lost.
    d, fake, _ = make_daemon()

    async def go() -> None:
        await open_and_run(d, 2)
        fake.sensors.seq_jump = 10 * config.sensorboard.max_seq_gap
        await d.run(max_ticks=2)

    run(go())
    assert d.mode.value == "HOLD"


def test_driver_counted_seq_gap_is_a_fault_and_frame_skips_are_not(make_daemon: MakeDaemon) -> None:
    d, fake, _ = make_daemon()
    fake.sensors.gap_faults = 0  # reported (hal/sensorboard reports it once a gap happened, plus last_gap)

    async def go() -> str:
        await d.open()
        fake.sensors.seq_jump = 10  # the board runs faster than the tick: the driver saw every frame
        await d.run(max_ticks=3)
        mode = d.mode.value
        fake.sensors.gap_faults = 1  # the driver counted a real gap
        await d.run(max_ticks=2)
        return mode

    assert run(go()) == "HOLD"
    assert d.status()["faults"][0]["cause"] == "sensors.seq_gap"


def test_board_fault_bits_are_a_fault_and_informational_bits_are_not(make_daemon: MakeDaemon) -> None:
    d, fake, _ = make_daemon()

    async def go() -> str:
        await d.open()
        fake.sensors.status = 0x08  # reset: informational
        await d.run(max_ticks=2)
        mode = d.mode.value
        fake.sensors.status = 0x01  # IMU fault
        await d.run(max_ticks=2)
        return mode

    assert run(go()) == "HOLD"
    assert "imu fault" in d.status()["reason"]


def test_exception_in_the_tick_latches_fault_and_the_loop_keeps_holding(make_daemon: MakeDaemon) -> None:
    d, fake, _ = make_daemon(controller=FakeController(raise_at=3))
    ticks: list[str] = []
    d.observers.append(lambda r: ticks.append(r.mode))

    async def go() -> None:
        await d.open()
        await d.request("start", {})
        await d.run(max_ticks=8)

    run(go())
    assert d.mode.value == "FAULT"
    assert "scripted controller failure" in d.status()["reason"]
    assert len(ticks) >= 6  # the loop went on after the exception
    assert "hold" in fake.servos.names()


def test_nonfinite_controller_goal_holds_and_faults(make_daemon: MakeDaemon) -> None:
    ctl = FakeController(goal_fn=lambda step, q: q * np.nan if step == 2 else q)
    d, fake, _ = make_daemon(controller=ctl)

    async def go() -> None:
        await d.open()
        await d.request("start", {})
        await d.run(max_ticks=5)

    run(go())
    assert d.mode.value == "FAULT"
    assert d.status()["faults"][0]["cause"] == "controller.nonfinite"
    for name, args in fake.servos.calls:
        if name == "write_goals":
            assert np.all(np.isfinite(args[0]))


def test_servo_bus_missing_at_open_is_a_fault_not_an_exit(make_daemon: MakeDaemon) -> None:
    d, fake, _ = make_daemon()
    fake.servos.fail_open = DeviceMissing("no servo answers at id 3")

    async def go() -> None:
        await open_and_run(d, 3)
        with pytest.raises(RequestError):
            await d.request("reset", {})  # reopen fails again: still present

    run(go())
    assert d.mode.value == "FAULT"
    assert fake.magnets.opened and fake.magnets.sets == []


def test_servo_bus_reopened_by_reset(make_daemon: MakeDaemon) -> None:
    d, fake, _ = make_daemon()
    fake.servos.fail_open = DeviceMissing("no servo answers at id 3")

    async def go() -> None:
        await open_and_run(d, 2)
        fake.servos.fail_open = None
        await d.request("reset", {})
        await d.run(max_ticks=2)

    run(go())
    assert d.mode.value == "HOLD"
    assert fake.servos.names().count("open") == 2


# ------------------------------------------------------------------------------ magnets: never released


def test_no_path_switches_a_magnet_off_or_drops_torque(make_daemon: MakeDaemon) -> None:
    d, fake, _ = make_daemon()

    async def go() -> None:
        await d.open()  # start-up
        await d.run(max_ticks=3)
        await d.request("start", {})
        await d.run(max_ticks=3)
        await d.request("stop", {})  # stop
        await d.run(max_ticks=3)
        await d.request("start", {})
        await d.run(max_ticks=2)
        await d.request("estop", {})  # e-stop
        await d.run(max_ticks=2)
        await d.request("reset", {})
        await d.request("start", {})
        fake.servos.fail_reads = [DeviceFault("overheat")]  # FAULT
        await d.run(max_ticks=3)
        await d.close()  # SIGTERM path

    run(go())
    assert not fake.magnets.switched_off()
    assert "torque_off" not in fake.servos.names()
    assert fake.servos.torque_on
    assert fake.magnets.closed
    assert fake.servos.names()[-2:] == ["hold", "close"]


def test_sigterm_holds_closes_without_release_and_exits_0(
    config: Config, vclock: Any, fake: FakeHal, tmp_path: Path
) -> None:
    def observe(rec: TickRecord) -> None:
        if rec.tick == 5:
            os.kill(os.getpid(), signal.SIGTERM)

    async def go() -> int:
        return await run_daemon(
            config,
            socket_path=str(tmp_path / "ctl.sock"),
            hal=fake.as_hal(),
            clock=vclock,
            notifier=Notifier(environ={}),
            observers=[observe],
        )

    assert run(go()) == 0
    assert fake.servos.names()[-2:] == ["hold", "close"]
    assert fake.magnets.closed and not fake.magnets.switched_off()
    assert fake.sensors.stopped
    assert not (tmp_path / "ctl.sock").exists()


def test_interlock_refuses_the_controller_releasing_the_last_foot(make_daemon: MakeDaemon) -> None:
    d, fake, _ = make_daemon(controller=FakeController(magnets=(False, False)))

    async def go() -> None:
        await d.open()
        await d.request("start", {})
        await d.run(max_ticks=4)

    run(go())
    assert all(any(s) for s in fake.magnets.sets)  # never both off
    assert any(fake.magnets.on)
    assert d.interlock_refusals == 4
    assert d.status()["interlock"]["interventions"]["refuse.last_foot"] == 4


def test_release_of_the_last_attached_foot_is_refused(make_daemon: MakeDaemon, vclock: Any) -> None:
    d, fake, _ = make_daemon()
    fake.sensors.steel = (True, False)  # only the front foot is on steel

    async def go() -> None:
        await open_and_run(d, 2)
        with pytest.raises(RequestError) as info:
            await d.request("release", {"foot": "front", "confirm": True})
        assert info.value.code == REFUSED and "last one attached" in info.value.message
        await d.run(max_ticks=2)

    run(go())
    assert fake.magnets.sets == []


def test_confirmed_release_of_one_foot_switches_only_that_magnet(make_daemon: MakeDaemon) -> None:
    d, fake, _ = make_daemon()

    async def go() -> None:
        await open_and_run(d, 1)
        with pytest.raises(RequestError):
            await d.request("release", {"foot": "rear"})  # no confirm
        await d.request("release", {"foot": "rear", "confirm": True})
        await d.run(max_ticks=2)

    run(go())
    assert fake.magnets.sets == [(True, False)]
    assert d.mode.value == "HOLD"


# ------------------------------------------------------------------------------------------ requests


def test_unknown_method_and_bad_params(make_daemon: MakeDaemon) -> None:
    d, _, _ = make_daemon()

    async def go() -> None:
        await d.open()
        with pytest.raises(RequestError) as unknown:
            await d.request("fly", {})
        assert unknown.value.code == METHOD_NOT_FOUND
        with pytest.raises(RequestError) as bad:
            await d.request("release", {"foot": 1, "confirm": "yes"})
        assert bad.value.code == INVALID_PARAMS

    run(go())


def test_status_reports_mode_om_sisn_and_feet(make_daemon: MakeDaemon) -> None:
    d, _, _ = make_daemon(controller=FakeController(om=3.0))

    async def go() -> dict[str, Any]:
        await d.open()
        await d.request("start", {})
        await d.run(max_ticks=2)
        return await d.request("status", {})

    st = run(go())
    assert st["mode"] == "RUN"
    assert st["om"] == 3
    assert st["sisn_state"] == "sisn1.n4"  # OM 3 enables SISN1
    assert st["sisn_active"] == ["sisn0.s0", "sisn1.n4"]
    assert st["feet"]["front"] == {"magnet_on": True, "steel": True, "attached": True}
    assert st["loop"]["ticks"] == 2
    assert set(st) >= {"reason", "faults", "interlock", "magnets", "bus", "joints"}
    assert st["loco_roll_hold"] is None  # the fake controller's trace has no LoCo roll hold


def test_status_reports_loco_s_roll_hold_from_the_trace(make_daemon: MakeDaemon) -> None:
    d, _, _ = make_daemon(controller=FakeController(extra_trace={"loco.roll_hold": 1.0}, extra_from_step=2))

    async def go(ticks: int) -> dict[str, Any]:
        await d.run(max_ticks=ticks)
        return await d.request("status", {})

    async def both() -> tuple[dict[str, Any], dict[str, Any]]:
        await d.open()
        await d.request("start", {})
        return await go(1), await go(1)

    before, after = run(both())
    assert before["loco_roll_hold"] is False and after["loco_roll_hold"] is True


def test_autostart_starts_after_open(make_daemon: MakeDaemon) -> None:
    d, _, ctl = make_daemon(autostart=True)
    run(open_and_run(d, 2))
    assert d.mode.value == "RUN" and ctl.steps == 2


def test_config_period_drives_the_loop(make_daemon: MakeDaemon, config: Config, vclock: Any) -> None:
    cfg = dataclasses.replace(config, loop=dataclasses.replace(config.loop, period_s=0.05))
    d, _, _ = make_daemon(config=cfg)
    times: list[float] = []
    d.observers.append(lambda r: times.append(r.t_s))
    run(open_and_run(d, 3))
    assert np.diff(times) == pytest.approx([0.05, 0.05])


def test_an_exception_every_tick_is_logged_once_not_per_tick(make_daemon: MakeDaemon) -> None:
    d, _, _ = make_daemon()
    ticks: list[int] = []

    def broken_observer(rec: TickRecord) -> None:
        ticks.append(rec.tick)
        raise ValueError("observer bug")

    d.observers.append(broken_observer)
    with capture_logs() as logs:
        run(open_and_run(d, 20))
    events = [e["event"] for e in logs]
    assert events.count("tick_exception") == 1
    assert events.count("fault") == 1
    assert len(ticks) == 20
    assert d.mode.value == "FAULT"


def test_open_retries_a_transient_comm_error(make_daemon: MakeDaemon) -> None:
    d, fake, _ = make_daemon()
    opens = fake.servos.open
    failures = [CommError("no status packet")]

    def flaky_open() -> Any:
        if failures:
            fake.servos._record("open")
            raise failures.pop()
        return opens()

    fake.servos.open = flaky_open  # type: ignore[method-assign]
    run(open_and_run(d, 2))
    assert d.mode.value == "HOLD"
    assert fake.servos.names().count("open") == 2


def test_control_socket_failure_exits_before_any_device_is_touched(
    make_daemon: MakeDaemon, tmp_path: Path
) -> None:
    d, fake, _ = make_daemon(socket_path=str(tmp_path / "missing-dir" / "ctl.sock"))

    async def go() -> None:
        try:
            await d.open()
        finally:
            await d.close()

    with pytest.raises(ControlSocketError):
        run(go())
    assert not fake.magnets.opened and not fake.magnets.closed
    assert fake.servos.calls == []


def test_inline_bus_is_refused_in_real_time(config: Config, fake: FakeHal) -> None:
    from avisd.clock import WallClock

    with pytest.raises(ValueError, match="virtual time only"):
        Daemon(config, fake.as_hal(), WallClock(), bus_inline=True, notifier=Notifier(environ={}))


def test_inline_bus_runs_the_same_ticks_on_the_loop_thread(make_daemon: MakeDaemon) -> None:
    d, fake, ctl = make_daemon(bus_inline=True)
    threads: set[str] = set()
    read = fake.servos.read

    def read_where() -> Any:
        threads.add(threading.current_thread().name)
        return read()

    fake.servos.read = read_where  # type: ignore[method-assign]

    async def go() -> None:
        await d.open()
        await d.request("start", {})
        await d.run(max_ticks=3)

    run(go())
    assert threads == {threading.main_thread().name}
    assert ctl.steps == 3 and fake.servos.names().count("write_goals") == 3


@pytest.mark.parametrize(("m0_max_rad", "warned"), [(0.03, False), (0.0, True)])
def test_a_servo_limit_below_what_the_iamnc_may_command_is_named_once(
    make_daemon: MakeDaemon, config: Config, m0_max_rad: float, warned: bool
) -> None:
    # SISN0's "+" reach bins open M0 to +0.03 rad (sisn0.toml DEV 7o); a [joints.M0] max_rad under it is
    # clamped by the interlock, so the daemon says so, naming the key, when a start loads the controller.
    from avisd.daemon import IAMNCController

    joints = dict(config.joints)
    joints["M0"] = dataclasses.replace(joints["M0"], max_rad=m0_max_rad)
    with capture_logs() as logs:
        make_daemon(
            config=dataclasses.replace(config, joints=joints), controller=IAMNCController(config.controller)
        )
    hits = [e for e in logs if e["event"] == "joint_limit_below_controller"]
    assert [e["key"] for e in hits] == (["joints.M0.max_rad"] if warned else [])
