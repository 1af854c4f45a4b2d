# mypy: disable-error-code="no-untyped-call"
"""Replay in the loop: the ground recorded in a bag drives a new run (``--ground-bag``).

A realtime case-2 run with the tuned controller is recorded; its ground motion and
accelerometer samples then drive new runs with other controllers: passive (isolation ~0 against
the same ground), tuned again (isolation within a few points of the original), and tuned in
lockstep (equal to the offline loop on the same recorded samples).  The replayed /sim/ground in
the new bag is the recorded waveform.  ROS domains 160-179 (this file's range).
"""

from __future__ import annotations

import itertools
import os
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

from hydro_iso.bag.ground import RecordedGroundError, load_recorded_ground
from hydro_iso.config import load_case, load_controller, load_settings
from hydro_iso.core.loop import simulate, summarize
from hydro_iso.core.recorded import RecordedGround
from hydro_iso.runner.closed_loop import RunOptions, RunOutcome, run_closed_loop

os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
_DOMAINS = itertools.cycle(range(160 + (os.getpid() % 4) * 5, 180))
DURATION_S = 3.0


def _run(bag: Path | None, record: Path | None, controller: str = "tuned",
         mode: str = "realtime") -> RunOutcome:
    opts = RunOptions("case2", mode, duration_s=DURATION_S,  # type: ignore[arg-type]
                      controller=controller, plant="nonlinear", record=record, ground_bag=bag,
                      env={"ROS_DOMAIN_ID": str(next(_DOMAINS))})
    out = run_closed_loop(opts)
    assert out.error is None and out.summary is not None, out.error
    assert out.work_dir is None, "the temporary log folder must be removed after a good run"
    return out


@pytest.fixture(scope="module")
def recorded(tmp_path_factory: pytest.TempPathFactory) -> Iterator[tuple[Path, RunOutcome]]:
    bag = tmp_path_factory.mktemp("replay") / "original"
    out = _run(None, bag)
    # a realtime recording spoiled by the scheduler (lost /sim/ground samples) fails here, in
    # the fixture, so that the realtime test's rerun records again (a rerun reuses a module
    # fixture that succeeded); the lockstep test then replays a complete recording
    load_recorded_ground(bag)
    yield bag, out


def _grid(g: RecordedGround, t_from_s: float, t_to_s: float) -> np.ndarray:
    n0, n1 = round(t_from_s * 1000), round(t_to_s * 1000)
    return np.arange(n0, n1 + 1) * 1e-3


# -- the recorded series, without ROS processes ---------------------------------------------

def _write_bag(path: Path, stamps_ns: list[int], origin_ns: int, rate_hz: float = 1000.0,
               plant_ns: int | None = None) -> None:
    """A bag like a realtime recording: /sim/ground and /ground/imu on a grid around
    ``origin_ns`` (at rest before it, case 2 after it), /joint_states from ``plant_ns``
    (default ``origin_ns``)."""
    from rclpy.serialization import serialize_message

    from hydro_iso.bag.writer import BagWriter, TopicSpec
    from hydro_iso.core.plant import GroundSample, PlantOutput
    from hydro_iso.nodes import convert

    motion = load_case("case2").motion
    with BagWriter(path) as w:
        tg = w.add_topic(TopicSpec("/sim/ground", "sensor_msgs/msg/JointState"))
        ti = w.add_topic(TopicSpec("/ground/imu", "sensor_msgs/msg/Imu"))
        tj = w.add_topic(TopicSpec("/joint_states", "sensor_msgs/msg/JointState"))
        for s in stamps_ns:
            t = (s - origin_ns) * 1e-9
            x, v, a = (float(q[0]) for q in motion.evaluate(max(t, -1.0)))
            if t < 0:
                x = v = a = 0.0
            w.write(tg, serialize_message(convert.ground_msg(s, GroundSample(x, v, a))), s, s)
            w.write(ti, serialize_message(convert.imu_msg(s, 2.0 * a)), s, s)  # "sensor" gain 2
        out = PlantOutput(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, False)
        period = round(1e9 / rate_hz)
        start = origin_ns if plant_ns is None else plant_ns
        for s in range(start, stamps_ns[-1] + 1, period):  # the plant's samples
            w.write(tj, serialize_message(convert.actuator_msg(s, out)), s, s)


def test_recorded_ground_is_on_the_recorded_motion_time(tmp_path: Path) -> None:
    origin = 1_700_000_000_123_456_789
    stamps = [origin - 300_000 - k * 1_000_000 for k in range(50, 0, -1)]  # at rest, own grid
    stamps += [origin + k * 1_000_000 for k in range(3, 2001)]  # phase-locked from sample 3
    _write_bag(tmp_path / "b", stamps, origin)
    g = load_recorded_ground(tmp_path / "b")
    assert g.t_ns[-1] == 2000 * 1_000_000 and g.end_s == pytest.approx(2.0)
    motion = load_case("case2").motion
    t = _grid(g, 0.003, 2.0)
    want, got = motion.evaluate(t), g.evaluate(t)
    on_grid = g.t_ns >= 3_000_000
    for name, w_, g_, rec in zip(("x", "v", "a"), want, got, (g.x_m, g.v_m_s, g.a_m_s2),
                                 strict=True):
        np.testing.assert_array_equal(g_, rec[on_grid], err_msg=f"{name}: not the sample")
        np.testing.assert_allclose(g_, w_, rtol=1e-9, atol=1e-9 * np.max(np.abs(w_)),
                                   err_msg=f"{name}: not the recorded motion")
    imu = g.accelerometer(t)  # replayed, not emulated: the "sensor" gain 2 of the bag
    np.testing.assert_array_equal(imu, g.imu_m_s2[g.imu_t_ns >= 3_000_000])
    np.testing.assert_allclose(imu, 2.0 * want[2], rtol=1e-9, atol=1e-9)
    # between samples (another rate): Hermite for x and v, linear for a
    t_mid = t[100:-1] + 0.5e-3
    want, got = motion.evaluate(t_mid), g.evaluate(t_mid)
    for name, w_, g_, tol in zip(("x", "v", "a"), want, got, (2e-4, 4e-3, 0.03), strict=True):
        rel = float(np.max(np.abs(g_ - w_)) / np.max(np.abs(w_)))
        assert rel < tol, f"{name}: interpolation error {rel:.2e} of its peak"
    # after the record: at rest at the last displacement
    x, v, a = g.evaluate(np.array([2.5]))
    assert x[0] == g.x_m[-1] and v[0] == 0.0 and a[0] == 0.0


def test_recorded_motion_starts_where_the_emulator_started_it(tmp_path: Path) -> None:
    """Today's realtime emulator: the plant's first sample reached it late, so it rested on the
    plant's grid and started the motion 9 periods after that sample.  A replay's t = 0 is that
    instant (else every replay would shift the motion by those periods); a bag whose at-rest
    samples are all off that grid keeps the plant's first stamp (the test above)."""
    plant = 1_700_000_000_123_456_789
    origin = plant + 9_000_000
    stamps = [plant + 6_700_000 - k * 1_000_000 for k in range(50, -1, -1)]  # own grid
    stamps += [plant + k * 1_000_000 for k in range(7, 2001)]  # at rest to 9, then moving
    _write_bag(tmp_path / "b", stamps, origin, plant_ns=plant)
    g = load_recorded_ground(tmp_path / "b")
    assert g.t_ns[-1] == 1991 * 1_000_000
    t = _grid(g, 0.0, 1.9)
    want, got = load_case("case2").motion.evaluate(t), g.evaluate(t)
    for name, w_, g_ in zip(("x", "v", "a"), want, got, strict=True):
        np.testing.assert_allclose(g_, w_, rtol=1e-9, atol=1e-9 * np.max(np.abs(w_)),
                                   err_msg=f"{name}: not the recorded motion")


def test_a_bag_with_lost_ground_samples_is_refused(tmp_path: Path) -> None:
    origin = 1_700_000_000_000_000_000
    stamps = [origin + k * 1_000_000 for k in range(0, 1000) if not 400 <= k < 420]
    _write_bag(tmp_path / "gaps", stamps, origin)
    with pytest.raises(RecordedGroundError, match="/sim/ground lacks 20 samples"):
        load_recorded_ground(tmp_path / "gaps")
    with pytest.raises(RecordedGroundError, match="no topic /sim/ground"):
        from hydro_iso.bag.writer import BagWriter, TopicSpec

        with BagWriter(tmp_path / "empty") as w:
            w.add_topic(TopicSpec("/ground/imu", "sensor_msgs/msg/Imu"))
        load_recorded_ground(tmp_path / "empty")


# -- replay into live node processes ---------------------------------------------------------

#: the realtime recording these two replay from: on this 2-core VM the recorder behind the
#: SCHED_FIFO loop lost 3033 /sim/ground samples of it in the last fresh-clone run (the
#: fixture refuses a lossy bag), so they are in the acceptance set (``-m acceptance``)
@pytest.mark.acceptance
@pytest.mark.ros
@pytest.mark.slow
@pytest.mark.flaky(reruns=2, reruns_delay=1,
                   reason="realtime loop as processes (the recording fixture and two "
                          "replays): a stalled peer spoils one run's isolation; a failed "
                          "recording fixture is retried here")
def test_replayed_ground_drives_new_realtime_runs(recorded: tuple[Path, RunOutcome],
                                                  tmp_path: Path) -> None:
    bag, original = recorded
    assert original.summary is not None and original.summary.stable
    passive = _run(bag, tmp_path / "passive", controller="none")
    assert passive.summary is not None
    assert abs(passive.summary.isolation_pct) < 1.5, (
        f"passive replay: {passive.summary.isolation_pct:.2f} % against its own ground")
    tuned = _run(bag, tmp_path / "tuned")
    assert tuned.summary is not None and tuned.summary.stable
    assert abs(tuned.summary.isolation_pct - original.summary.isolation_pct) < 5.0, (
        f"replayed {tuned.summary.isolation_pct:.2f} % vs original "
        f"{original.summary.isolation_pct:.2f} %", tuned.timing)
    # the new bags hold the recorded waveform, sample for sample on the motion grid
    first = load_recorded_ground(bag)
    for name in ("passive", "tuned"):
        again = load_recorded_ground(tmp_path / name)
        t = _grid(first, 0.01, DURATION_S)
        for i, (a, b) in enumerate(zip(first.evaluate(t), again.evaluate(t), strict=True)):
            err = float(np.max(np.abs(a - b)) / np.max(np.abs(a)))
            assert err < 1e-9, f"{name}: replayed /sim/ground[{i}] differs by {err:.2e}"
        np.testing.assert_array_equal(again.accelerometer(t), first.accelerometer(t))


#: the realtime recording these two replay from: on this 2-core VM the recorder behind the
#: SCHED_FIFO loop lost 3033 /sim/ground samples of it in the last fresh-clone run (the
#: fixture refuses a lossy bag), so they are in the acceptance set (``-m acceptance``)
@pytest.mark.acceptance
@pytest.mark.ros
@pytest.mark.slow
def test_lockstep_replay_equals_offline_on_the_recorded_samples(
        recorded: tuple[Path, RunOutcome]) -> None:
    bag, _ = recorded
    out = _run(bag, None, mode="lockstep")
    ground = load_recorded_ground(bag)
    s = load_settings()
    c = load_case("case2", DURATION_S)
    want = summarize(
        simulate(ground, DURATION_S, 1000.0, s.plant, load_controller("tuned", 1000.0),
                 s.sensor, "nonlinear"),
        simulate(ground, DURATION_S, 1000.0, s.plant, None, s.sensor, "nonlinear"),
        s.plant, c.steady_start_s)
    assert out.summary is not None and out.offline is not None
    assert out.summary.isolation_pct == pytest.approx(want.isolation_pct, rel=1e-12)
    assert out.summary.max_current_a == pytest.approx(want.max_current_a, rel=1e-12)
    assert out.offline.isolation_pct == pytest.approx(want.isolation_pct, rel=1e-12)


def test_too_short_a_ground_bag_is_a_user_error(tmp_path: Path) -> None:
    from hydro_iso.cli import main

    origin = 1_700_000_000_000_000_000
    _write_bag(tmp_path / "short", [origin + k * 1_000_000 for k in range(500)], origin)
    rc = main(["run", "case2", "--ground-bag", str(tmp_path / "short")])
    assert rc == 2
