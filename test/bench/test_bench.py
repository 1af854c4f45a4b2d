# mypy: disable-error-code="no-untyped-call"
"""``hydro-iso bench --quick`` produces every figure, finite and of the right sign (a smoke
run: it checks the benchmark works, not that the machine is fast)."""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from typing import Any

import pytest

pytestmark = [pytest.mark.ros, pytest.mark.slow]

# this suite's ROS domains are 100-119; the tests use 100-109
DOMAIN = 100 + os.getpid() % 10

POSITIVE = {
    "baseline": ("rtt_p50_us", "rtt_p99_us", "stream_latency_p50_us", "stream_latency_p99_us",
                 "publish_p50_us"),
    "realtime_1khz": ("on_time_pct", "wakeup_p99_us", "wakeup_max_us", "e2e_p50_us",
                      "e2e_p99_us", "compute_mean_us", "offline_isolation_pct",
                      "injected_band_ratio", "lockstep_reference_steps_per_s"),
    "realtime_2khz": ("on_time_pct", "wakeup_p99_us", "e2e_p50_us", "e2e_p99_us",
                      "offline_isolation_pct", "injected_band_ratio"),
    "lockstep": ("processes_steps_per_s", "processes_x_realtime", "one_process_steps_per_s",
                 "one_process_x_realtime"),
    "lockstep_recorded": ("steps_per_s", "unrecorded_steps_per_s", "ratio_to_unrecorded",
                          "messages"),
    "offline": ("nonlinear_x_realtime", "linear_x_realtime", "speed_ratio_to_radau",
                "rms_difference_pct_of_response_rms"),
    "recorder": ("max_sustained_msg_per_s",),
}


@pytest.fixture(scope="module")
def quick_bench() -> dict[str, Any]:
    env = {**os.environ, "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"}
    cli = "import sys; from hydro_iso.cli import main; sys.exit(main())"
    res = subprocess.run([sys.executable, "-c", cli, "bench", "--quick", "--json",
                          "--domain-id", str(DOMAIN)],
                         capture_output=True, text=True, timeout=600, env=env)
    assert res.stdout.strip(), res.stderr[-3000:]
    out: dict[str, Any] = json.loads(res.stdout)
    return out


@pytest.mark.parametrize("section", sorted(POSITIVE))
def test_section_figures_are_finite_and_positive(quick_bench: dict[str, Any],
                                                 section: str) -> None:
    sec = quick_bench[section]
    assert not sec.get("error"), f"{section}: {sec.get('error')}"
    for key in POSITIVE[section]:
        v = sec[key]
        assert isinstance(v, (int, float)) and math.isfinite(v) and v > 0, f"{section}.{key}: {v}"


def test_realtime_figures_are_consistent(quick_bench: dict[str, Any]) -> None:
    for section, rate in (("realtime_1khz", 1000.0), ("realtime_2khz", 2000.0)):
        sec = quick_bench[section]
        assert sec["rate_hz"] == rate
        assert sec["samples"] == pytest.approx(3.0 * rate, abs=1)
        assert 0.0 <= sec["on_time_pct"] <= 100.0
        assert sec["wakeup_p50_us"] <= sec["wakeup_p99_us"] <= sec["wakeup_max_us"]
        assert sec["e2e_p50_us"] <= sec["e2e_p99_us"] <= sec["e2e_max_us"]
        assert isinstance(sec["recorder_drops"], int) and sec["recorder_drops"] >= 0
        assert isinstance(sec["loop_stable"], bool)  # unstable: isolation from the RMS values
        assert math.isfinite(sec["isolation_pct"]), sec["isolation_pct"]
        assert sec["recorder_drops"] == sec["recorder_gaps"] + sec["recorder_missing"]
        assert sec["watchdog_trips"] >= 0 and sec["watchdog_trips"] == int(sec["watchdog_trips"])
        # the lockstep reference is the exact loop: it equals the offline run of the same
        # ground, controller, plant and rate (to 1e-12 in test_lockstep; here via the summary)
        assert sec["lockstep_isolation_pct"] == pytest.approx(sec["offline_isolation_pct"],
                                                              abs=1e-9)
        assert sec["isolation_shortfall_pct"] == pytest.approx(
            sec["offline_isolation_pct"] - sec["isolation_pct"])
        assert sec["offline_isolation_pct"] > 50.0  # case 2 with the tuned controllers
        cpu = sec["cpu_pct"]
        assert set(cpu) == {"ground_emulator", "controller", "plant", "recorder", "total"}
        assert all(math.isfinite(v) and v > 0 for v in cpu.values()), cpu
        assert cpu["total"] == pytest.approx(sum(v for k, v in cpu.items() if k != "total"))
        for node in ("plant", "ground_emulator", "controller"):  # from the bag's /diagnostics
            stats = sec["nodes"][node]
            if stats["on_time_pct"] is None:
                # no status with cycles was recorded (a 3 s run on a loaded machine: the
                # first 1 Hz status says "waiting for peers"); the plant's own figures are
                # checked above from its log
                continue
            assert 0.0 <= stats["on_time_pct"] <= 100.0 and stats["compute_mean_us"] > 0, stats


def test_lockstep_recording_loses_nothing(quick_bench: dict[str, Any]) -> None:
    """The recorder paces a lockstep plant (/recorder/progress): every message of every loop
    topic is in the bag, whatever the scheduling (not a timing figure: no rerun)."""
    sec = quick_bench["lockstep_recorded"]
    assert not sec.get("error"), sec
    assert sec["drops"] == 0, sec["runs"]
    steps = round(sec["seconds"] * 1000.0)
    for run in sec["runs"]:
        assert run["gaps"] == 0 and run["missing"] == 0, run
        assert run["messages"] >= 8 * steps, run  # 7 loop topics and /clock, one per step
    assert sec["ratio_to_unrecorded"] == pytest.approx(
        sec["steps_per_s"] / sec["unrecorded_steps_per_s"])


def test_baseline_lost_nothing_and_offline_matches_radau(quick_bench: dict[str, Any]) -> None:
    base = quick_bench["baseline"]
    assert base["pings_lost"] == 0
    assert base["rtt_p50_us"] <= base["rtt_p99_us"] <= base["rtt_max_us"]
    assert 0 < base["stream_received"] <= base["stream_sent"]
    # the fast nonlinear step agrees with Radau within 2 % of the response RMS
    assert quick_bench["offline"]["rms_difference_pct_of_response_rms"] < 2.0


def test_every_target_is_reported(quick_bench: dict[str, Any]) -> None:
    from hydro_iso.bench.sections import TARGETS

    targets = quick_bench["targets"]
    assert [t["figure"] for t in targets] == [f"{t.section}.{t.key}" for t in TARGETS]
    for t in targets:
        assert isinstance(t["met"], bool)
        if not t["met"]:
            assert t["miss"] and t["miss"] != "not measured", t


def test_steady_window_is_on_the_sample_grid(tmp_path: Any) -> None:
    """A realtime plant that skipped samples logs no row for them (and rows past the end):
    the bench puts the machine velocity back on the grid of the steady window (no ROS)."""
    import numpy as np

    from hydro_iso.bench.sections import _steady_machine_velocity
    from hydro_iso.nodes.runlog import PLANT_COLUMNS, SampleLog

    rate = 1000.0
    k = np.r_[0:1200, 1205:3005]  # 5 samples skipped at 1.2 s: 3000 rows up to t = 3.004 s
    v = np.sin(2 * np.pi * 7.0 * k / rate)
    arrays = {c: np.zeros(len(k)) for c in PLANT_COLUMNS}
    arrays["stamp_ns"] = (k * 1_000_000).astype(np.int64)
    arrays["t_s"], arrays["machine_velocity_m_s"] = k / rate, v
    SampleLog(PLANT_COLUMNS).save(tmp_path / "plant.npz", {}, arrays)
    got = _steady_machine_velocity(tmp_path, 1.0, 3.0, rate)
    grid = np.arange(1000, 3000)
    assert got.shape == (2000,)
    inside = (grid < 1200) | (grid >= 1205)
    assert np.array_equal(got[inside], np.sin(2 * np.pi * 7.0 * grid[inside] / rate))
    # the skipped ones lie on the chord between their neighbours (linear interpolation)
    gap = np.interp(np.arange(1200, 1205), [1199, 1205], got[[199, 205]])
    assert np.allclose(got[200:205], gap, rtol=0, atol=1e-15)
