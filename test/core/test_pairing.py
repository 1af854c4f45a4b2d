"""The loop nodes' pairing of samples and commands (core.pairing), without ROS.

The lockstep units, fed the loop's messages in a random order of arrival, give the offline loop
(core.loop.simulate) bit for bit: the pairing, not the arrival order, decides what the plant
applies.  The waits, drops and the realtime ground buffer against hand-made sequences.
"""

from __future__ import annotations

import math
import random
from collections import deque

import numpy as np
import pytest

from hydro_iso.config import load_case, load_controller, load_settings
from hydro_iso.core.command import SupervisedController, sample_stamp_ns
from hydro_iso.core.control import Accelerometer
from hydro_iso.core.loop import simulate
from hydro_iso.core.pairing import (
    LockstepController,
    LockstepPlant,
    PlantStepper,
    RecorderPacing,
    StampedGround,
    Started,
    Stepped,
)
from hydro_iso.core.params import with_changes
from hydro_iso.core.plant import GROUND_AT_REST, GroundSample, make_plant

RATE_HZ = 1000.0
MS = round(1e9 / RATE_HZ)


@pytest.mark.parametrize("seed", [1, 2])
def test_lockstep_units_in_any_arrival_order_give_the_offline_loop(seed: int) -> None:
    s, case, ctrl = load_settings(), load_case("case2"), load_controller("tuned")
    n = 400
    sensor = with_changes(s.sensor, accel_rate_hz=RATE_HZ)
    offline = simulate(case.motion, n / RATE_HZ, RATE_HZ, s.plant, ctrl, s.sensor, "nonlinear")
    t = np.arange(n + 1) * (1.0 / RATE_HZ)  # the offline loop's grid, to the last bit
    gx, gv, ga = case.motion.evaluate(t)
    ground = [GroundSample(*map(float, xva)) for xva in zip(gx, gv, ga, strict=True)]
    accel = Accelerometer(sensor, 1.0 / RATE_HZ)
    measured = [accel.update(g.a_m_s2) for g in ground]

    plant = LockstepPlant(make_plant("nonlinear", s.plant, 1.0 / RATE_HZ), RATE_HZ)
    feed, core = LockstepController(), SupervisedController(s.plant, ctrl, sensor)
    rng = random.Random(seed)
    # in flight: every ground sample to both nodes at once (the emulator runs ahead), then
    # each plant output and each command as they are made; each topic in order (one writer,
    # reliable), the topics interleaved at random
    flight: dict[str, deque[tuple[int, float | GroundSample]]] = {
        "ground>plant": deque((sample_stamp_ns(k, RATE_HZ), g) for k, g in enumerate(ground)),
        "ground>ctl": deque((sample_stamp_ns(k, RATE_HZ), a) for k, a in enumerate(measured)),
        "fb>ctl": deque(), "cmd>plant": deque()}
    strokes: dict[int, float] = {}
    applied: dict[int, float] = {}
    while plant.k < n:
        kind = rng.choice([topic for topic, queue in flight.items() if queue])
        stamp, value = flight[kind].popleft()
        if kind == "ground>plant":
            assert isinstance(value, GroundSample)
            plant.ground(stamp, value)
        elif kind == "cmd>plant":
            assert isinstance(value, float)
            plant.command(stamp, value)
        else:
            assert isinstance(value, float)
            if kind == "ground>ctl":
                feed.ground(stamp, value)
            else:
                assert feed.feedback(stamp, value)
            for st, a, y, _ in feed.ready():
                core.ground(st, a)
                current = core.feedback(st, y, st)
                assert current is not None
                flight["cmd>plant"].append((st, current))
        while plant.k < n:
            step = plant.advance()
            if isinstance(step, str):
                break
            if isinstance(step, Stepped):
                assert step.finite
                applied[step.k] = step.current_a
            out = plant.stepper.output
            assert out is not None
            strokes[plant.k] = out.stroke_m
            flight["fb>ctl"].append((sample_stamp_ns(plant.k, RATE_HZ), out.stroke_m))
    assert plant.k == n
    assert [strokes[k] for k in range(n)] == offline.stroke_m.tolist()
    assert [applied[k] for k in range(n)] == offline.current_a.tolist()
    assert max(map(abs, applied.values())) > 1e-4  # the controller did command something


def test_lockstep_plant_waits_for_ground_command_and_recorder() -> None:
    s = load_settings()
    plant = LockstepPlant(make_plant("linear", s.plant, 1e-3), RATE_HZ, window_steps=2)
    g = GroundSample(1e-6, 0.0, 0.0)
    assert plant.advance() == "ground" and plant.k == -1
    plant.ground(0, g)
    assert isinstance(plant.advance(), Started) and plant.k == 0
    assert plant.advance() == "ground"
    plant.ground(MS, g)
    first = plant.advance()  # 0 -> 1 with 0 A: nothing answers a sample before 0
    assert isinstance(first, Stepped) and first.k == 0 and first.current_a == 0.0
    plant.ground(2 * MS, g)
    assert plant.advance() == "command"  # 1 -> 2 applies the answer to sample 0
    plant.command(MS, 5e-3)  # the answer to sample 1 is not the one
    assert plant.advance() == "command"
    plant.command(0, 1e-3)
    step = plant.advance()
    assert isinstance(step, Stepped) and step.k == 1 and step.current_a == 1e-3
    assert plant.pacing.matched(True)  # the recorder has written nothing: sample 3 is 4
    # periods ahead of its -1
    plant.ground(3 * MS, g)
    assert plant.advance() == "recorder"
    plant.recorded(MS)  # now 2 periods ahead: within the window
    step = plant.advance()
    assert isinstance(step, Stepped) and step.current_a == 5e-3 and plant.k == 3
    # at rest: no ground samples awaited (ground_input none)
    rest = LockstepPlant(make_plant("linear", s.plant, 1e-3), RATE_HZ, ground_input=False)
    rest.ground(0, g)  # ignored
    assert isinstance(rest.advance(), Started) and rest.stepper.ground == GROUND_AT_REST


def test_recorder_pacing_counts_the_wait_and_gives_up_on_a_stalled_recorder() -> None:
    now = [0.0]
    pacing = RecorderPacing(stall_s=5.0, clock=lambda: now[0])
    s = load_settings()
    plant = LockstepPlant(make_plant("linear", s.plant, 1e-3), RATE_HZ, ground_input=False,
                          window_steps=1, pacing=pacing)
    assert isinstance(plant.advance(), Started)
    assert not pacing.matched(False) and pacing.matched(True) and pacing.active
    assert plant.advance() == "recorder"  # sample 1 is 2 periods ahead of the recorder's -1
    now[0] = 2.0
    assert plant.advance() == "recorder" and not pacing.check_stall()
    plant.recorded(0)
    assert pacing.wait_s == 2.0 and isinstance(plant.advance(), Stepped)
    assert plant.advance() == "recorder"  # sample 2 waits for the /clock of sample 1
    now[0] = 7.0
    assert not pacing.check_stall()  # 5 s exactly: not yet
    now[0] = 7.5
    assert pacing.check_stall() and not pacing.check_stall()  # once
    assert not pacing.active
    plant.command(0, 1e-3)
    step = plant.advance()  # unpaced for good: the run goes on
    assert isinstance(step, Stepped) and step.current_a == 1e-3


def test_lockstep_controller_answers_in_stamp_order_once() -> None:
    feed = LockstepController()
    assert feed.feedback(2 * MS, 2.0) and feed.feedback(MS, 1.0)
    feed.ground(2 * MS, 20.0)
    assert list(feed.ready()) == []  # sample 1 first, its ground is not there
    feed.ground(0, 0.0)  # never needed: dropped once a later sample is answered
    feed.ground(MS, 10.0)
    assert list(feed.ready()) == [(MS, 10.0, 1.0, None), (2 * MS, 20.0, 2.0, None)]
    assert not feed.feedback(2 * MS, 2.0) and not feed.feedback(MS, 1.0)  # answered already
    assert feed.feedback(3 * MS, 3.0)
    feed.ground(3 * MS, 30.0)
    assert list(feed.ready()) == [(3 * MS, 30.0, 3.0, None)]
    assert feed._ground == {}  # no ground sample left behind
    # with a machine accelerometer: each answer also waits for the machine sample
    damped = LockstepController(machine=True)
    assert damped.feedback(MS, 1.0) and damped.feedback(2 * MS, 2.0)
    damped.ground(MS, 10.0)
    damped.ground(2 * MS, 20.0)
    damped.machine(0, -1.0)
    damped.machine(2 * MS, -20.0)
    assert list(damped.ready()) == []  # sample 1's machine sample is missing
    damped.machine(MS, -10.0)
    assert list(damped.ready()) == [(MS, 10.0, 1.0, -10.0), (2 * MS, 20.0, 2.0, -20.0)]
    assert damped._machine == {}  # the stale one at 0 went too


def test_stamped_ground_takes_the_newest_at_or_before() -> None:
    buf = StampedGround(depth=3)
    a, b, c, d = (GroundSample(float(i), 0.0, 0.0) for i in range(4))
    assert buf.at(0) == (None, False)
    assert buf.push(10, a) == "" and buf.push(20, b) == ""
    assert "not after" in buf.push(20, c) and "not after" in buf.push(5, c)
    assert buf.newest == b and buf.newest_stamp_ns == 20
    assert buf.at(20) == (b, True) and buf.at(19) == (a, False) and buf.at(9) == (None, False)
    assert buf.push(30, c) == "" and buf.push(40, d) == ""  # depth 3: a is gone
    assert buf.at(15) == (None, False) and buf.at(35) == (c, False)


def test_stepper_refuses_a_non_finite_state() -> None:
    s = load_settings()
    st = PlantStepper(make_plant("nonlinear", s.plant, 1e-3))
    st.start(0, GROUND_AT_REST)
    assert st.advance(1, 1e-3, GROUND_AT_REST)
    kept = st.state
    assert not st.advance(2, math.nan, GROUND_AT_REST)
    assert st.state == kept and st.k == 2
    assert st.output is not None and math.isfinite(st.output.stroke_m)
