"""The timing helper synchronises a CUDA device before every clock read (checked on the CPU with mocks)."""

from __future__ import annotations

from unittest import mock

import pytest
import torch

from pipeline import timing
from pipeline.timing import time_call


class CallLog:
    """One ordered log of the calls that matter: the timed function, synchronisations and clock reads."""

    def __init__(self) -> None:
        self.events: list[str] = []
        self.t = 0.0

    def fn(self) -> None:
        self.events.append("fn")

    def sync(self, *args, **kwargs) -> None:
        self.events.append("sync")

    def clock(self) -> float:
        self.events.append("clock")
        self.t += 0.5
        return self.t

    def event_class(self):
        log = self

        class FakeEvent:
            def __init__(self, enable_timing: bool = False):
                assert enable_timing, "an event without enable_timing cannot be timed"
                self.recorded_at: int | None = None

            def record(self, stream=None) -> None:
                log.events.append("record")
                self.recorded_at = len(log.events)

            def synchronize(self) -> None:
                log.events.append("sync")

            def elapsed_time(self, end: "FakeEvent") -> float:
                assert self.recorded_at is not None and end.recorded_at is not None
                log.events.append("clock")
                return 4.0  # ms

        return FakeEvent


def assert_synced_before_each_read(events: list[str]) -> None:
    """Every clock read has a synchronisation after the last call of ``fn`` before it, and before the first read."""
    last = None  # the latest of "fn" / "sync"
    for i, e in enumerate(events):
        if e in ("fn", "sync"):
            last = e
        elif e == "clock":
            assert last == "sync", f"clock read #{events[:i + 1].count('clock')} without a sync first: {events}"


def test_the_checker_catches_a_clock_read_before_the_sync():
    # a helper that reads the clock right after the call and syncs afterwards: the check must fail
    with pytest.raises(AssertionError, match="without a sync"):
        assert_synced_before_each_read(["fn", "sync", "clock", "fn", "clock", "sync"])
    with pytest.raises(AssertionError, match="without a sync"):  # start read with warm-up work still queued
        assert_synced_before_each_read(["fn", "clock", "fn", "sync", "clock"])
    assert_synced_before_each_read(["fn", "sync", "clock", "fn", "sync", "clock"])


@pytest.fixture
def fake_cuda():
    log = CallLog()
    with mock.patch.object(torch.cuda, "synchronize", side_effect=log.sync) as sync, \
            mock.patch.object(torch.cuda, "Event", log.event_class()), \
            mock.patch.object(torch.cuda, "get_device_name", return_value="NVIDIA Fake 80GB") as name, \
            mock.patch.object(timing, "perf_counter", side_effect=log.clock):
        yield log, sync, name


def test_sync_then_perf_counter_syncs_before_every_read(fake_cuda):
    log, sync, name = fake_cuda
    t = time_call(log.fn, torch.device("cuda", 0), warmup=2, runs=3, method="sync+perf_counter")
    assert log.events[:2] == ["fn", "fn"]  # the warm-up, untimed
    assert log.events.count("fn") == 5 and log.events.count("clock") == 6
    assert_synced_before_each_read(log.events)
    assert log.events[2:] == ["sync", "clock", "fn", "sync", "clock"] * 3
    assert all(c.args == (torch.device("cuda", 0),) for c in sync.call_args_list)  # the device timed
    assert t.synchronized and t.method == "sync+perf_counter" and t.device == "cuda:0"
    assert t.device_name == "NVIDIA Fake 80GB" and name.called
    assert t.median_s == pytest.approx(0.5) and t.runs == 3 and t.warmup == 2


def test_cuda_events_sync_the_end_event_before_reading_it(fake_cuda):
    log, _, _ = fake_cuda
    t = time_call(log.fn, "cuda", warmup=1, runs=4)
    assert t.method == "cuda_events" and t.synchronized
    assert_synced_before_each_read(log.events)
    assert log.events[1:] == ["sync", "record", "fn", "record", "sync", "clock"] * 4
    assert t.median_s == pytest.approx(4e-3)  # 4 ms from elapsed_time, in seconds
    assert "clock" not in log.events[:1]


def test_cpu_timing_uses_the_host_clock_and_states_its_threads():
    calls = []
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        with mock.patch.object(torch.cuda, "synchronize") as sync:
            t = time_call(lambda: calls.append(1), "cpu", warmup=2, runs=5)
    finally:
        torch.set_num_threads(before)
    assert len(calls) == 7 and not sync.called
    assert t.method == "perf_counter" and not t.synchronized and t.device == "cpu" and t.threads == 1
    assert t.device_name == timing.cpu_name() and t.min_s <= t.median_s and t.hz == pytest.approx(1 / t.median_s)


@pytest.mark.parametrize("device,method", [("cpu", "cuda_events"), ("cuda", "perf_counter"), ("cpu", "nope")])
def test_methods_that_cannot_be_honest_are_refused(device, method):
    with pytest.raises(ValueError):
        time_call(lambda: None, device, warmup=0, runs=1, method=method)


def test_runs_must_be_positive():
    with pytest.raises(ValueError, match="runs"):
        time_call(lambda: None, "cpu", runs=0)


def test_cpu_model_parses_x86_and_arm_cpuinfo():
    x86 = "processor\t: 0\nvendor_id\t: GenuineIntel\nmodel\t\t: 85\nmodel name\t: Intel(R) Xeon(R) Gold 6130\n"
    assert timing.cpu_model(x86) == "Intel(R) Xeon(R) Gold 6130"  # "model name", not the numeric "model"
    assert timing.cpu_model("processor\t: 0\nCPU part\t: 0xd0c\n\nHardware\t: BCM2835\nModel\t: Raspberry Pi 4\n") \
        == "Raspberry Pi 4"
    assert timing.cpu_model("processor : 0\n") is None
