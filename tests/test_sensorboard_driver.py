"""SerialSensorBoard over real pyserial against the pty sensor-board emulator: frames, garbage, gaps,
staleness, unplug and reopen. Waits are for events (frames arriving), never timed asserts."""

from __future__ import annotations

import asyncio
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest

from hal.sensorboard.driver import SerialSensorBoard
from hal.settings import SensorBoardSettings
from hal.sim.emulators.sensorboard import SensorBoardEmulator, SensorSample, StandaloneSource
from tests.fakes import ManualClock

WAIT_S = 5.0  # a guard against a hung test, not a timing requirement


async def until(cond: Callable[[], Any], what: str) -> None:
    loop = asyncio.get_running_loop()
    deadline = loop.time() + WAIT_S
    while not cond():
        if loop.time() > deadline:
            raise AssertionError(f"gave up waiting for {what}")
        await asyncio.sleep(0.005)


def settings(link: Path) -> SensorBoardSettings:
    return SensorBoardSettings(port=str(link), reopen_backoff_s=0.05, reopen_backoff_max_s=0.2)


def run(coro: Any) -> Any:
    return asyncio.run(asyncio.wait_for(coro, 30.0))


@pytest.fixture
def link(tmp_path: Path) -> Path:
    return tmp_path / "avis-sensors"


def test_frames_arrive_with_the_scene_values(link):
    scene = SensorSample(ir_mm=(10, 20, 30, 0, 0, 60, 70), steel=(True, False), roll_rad=-0.25)

    async def main() -> None:
        with SensorBoardEmulator(link=str(link), source=StandaloneSource(scene)):
            board = SerialSensorBoard(settings(link), ManualClock(50.0))
            await board.start()
            await until(lambda: board.stats().counters["frames"] >= 3, "frames")
            frame = board.latest()
            assert frame is not None
            assert frame.ir_mm == (10.0, 20.0, 30.0, 0.0, 0.0, 60.0, 70.0)
            assert frame.steel == (True, False) and frame.roll_rad == -0.25
            await board.stop()

    run(main())


def test_frames_carry_the_injected_clock_time(link):
    clock = ManualClock(50.0)

    async def main() -> None:
        with SensorBoardEmulator(link=str(link)):
            board = SerialSensorBoard(settings(link), clock)
            await board.start()
            await until(board.latest, "a frame")
            assert board.latest().received_s == 50.0
            await board.stop()

    run(main())


def test_garbage_on_the_wire_is_counted_and_frames_keep_coming(link):
    async def main() -> None:
        with SensorBoardEmulator(link=str(link)) as emu:
            board = SerialSensorBoard(settings(link), ManualClock(50.0))
            await board.start()
            await until(board.latest, "a frame")
            emu.inject_garbage(b"\xa5\x5a\x15 noise \x00\xff" * 4)
            emu.corrupt_next(2)
            n = board.stats().counters["frames"]
            await until(lambda: board.stats().counters["frames"] > n + 5, "frames after the garbage")
            c = board.stats().counters
            assert c["garbage_bytes"] > 0 and c["bad_crc"] >= 2
            await board.stop()

    run(main())


def test_a_sequence_gap_beyond_the_limit_is_a_gap_fault(link):
    async def main() -> None:
        with SensorBoardEmulator(link=str(link)) as emu:
            board = SerialSensorBoard(settings(link), ManualClock(50.0))
            await board.start()
            await until(board.latest, "a frame")
            emu.skip_frames(5)  # max_seq_gap is 3
            await until(lambda: board.stats().counters.get("gap_faults", 0) == 1, "the gap")
            assert board.stats().counters["frames_lost"] == 5
            await board.stop()

    run(main())


def test_the_fault_names_the_lost_frames_while_the_gap_is_newest(link):
    async def main() -> None:
        with SensorBoardEmulator(link=str(link), rate_hz=4.0) as emu:  # 250 ms between frames
            board = SerialSensorBoard(settings(link), ManualClock(50.0))
            await board.start()
            await until(board.latest, "a frame")
            n = board.stats().counters["frames"]
            emu.skip_frames(7)
            await until(lambda: board.stats().counters["frames"] > n, "the frame after the gap")
            assert "7 frames lost" in (board.fault() or "")

            await board.stop()

    run(main())


def test_an_old_newest_frame_is_reported_stale(link):
    clock = ManualClock(50.0)

    async def main() -> None:
        with SensorBoardEmulator(link=str(link)) as emu:
            board = SerialSensorBoard(settings(link), clock)
            await board.start()
            await until(board.latest, "a frame")
            emu.silence(True)
            await asyncio.sleep(0.05)
            clock.t_s += 0.5  # max_frame_age_s is 0.1
            assert board.stats().counters["stale"] == 1
            assert "old" in (board.fault() or "")
            await board.stop()

    run(main())


def test_a_healthy_board_reports_no_fault(link):
    async def main() -> None:
        with SensorBoardEmulator(link=str(link)):
            board = SerialSensorBoard(settings(link), ManualClock(50.0))
            await board.start()
            await until(board.latest, "a frame")
            assert board.fault() is None
            await board.stop()

    run(main())


def test_unplug_is_reported_and_never_raises(link):
    async def main() -> None:
        with SensorBoardEmulator(link=str(link)) as emu:
            board = SerialSensorBoard(settings(link), ManualClock(50.0))
            await board.start()
            await until(board.latest, "a frame")
            emu.unplug()
            await until(lambda: board.stats().counters.get("unplugs") == 1, "the unplug")
            assert board.stats().counters["connected"] == 0
            assert "disconnected" in (board.fault() or "")
            await board.stop()

    run(main())


def test_a_replugged_board_is_reopened_with_backoff(link):
    async def main() -> None:
        with SensorBoardEmulator(link=str(link)) as emu:
            board = SerialSensorBoard(settings(link), ManualClock(50.0))
            await board.start()
            await until(board.latest, "a frame")
            emu.unplug()
            await until(lambda: board.stats().counters.get("open_failures", 0) >= 1, "a failed reopen")
            emu.replug()
            await until(lambda: board.stats().counters.get("reopens") == 1, "the reopen")
            n = board.stats().counters["frames"]
            await until(lambda: board.stats().counters["frames"] > n + 2, "frames after the reopen")
            assert board.stats().counters.get("gap_faults", 0) == 0  # the reset frame restarts the count
            await board.stop()

    run(main())


def test_start_without_a_board_keeps_retrying_and_connects_later(link):
    async def main() -> None:
        board = SerialSensorBoard(settings(link), ManualClock(50.0))
        await board.start()  # no board yet: not an error
        await until(lambda: board.stats().counters.get("open_failures", 0) >= 2, "retries")
        with SensorBoardEmulator(link=str(link)):
            await until(board.latest, "a frame")
            await board.stop()

    run(main())


def test_stop_cancels_the_reopen_task(link):
    async def main() -> None:
        board = SerialSensorBoard(settings(link), ManualClock(50.0))
        await board.start()
        await board.stop()
        tasks = [t for t in asyncio.all_tasks() if t.get_name() == "sensorboard-reopen"]
        assert tasks == []

    run(main())
