"""Faults offline (core.injection through core.loop.simulate), case 2, nonlinear plant, tuned
controller: the command path comes back to the ideal command and the loop isolates again.

Ideal command = u_c of the fault-free run (same controller, same settings).  Figures:
* u_c error: RMS(u_c - ideal) / RMS(ideal) over [t_end + 0.5 s, t_end + 1.0 s] < 10 %;
* no current at its limit from t_end + 0.5 s on;
* isolation from t_end + 0.5 s to the end within 3 points of the fault-free run's;
with t_end the end of the fault (the stall's end, the last dropped sample, the start).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pytest

from hydro_iso.config import load_case, load_controller, load_settings
from hydro_iso.core.injection import FaultSpecError, parse_fault
from hydro_iso.core.loop import SimResult, simulate
from hydro_iso.core.watchdog import WATCHDOG_RAMP_S, WATCHDOG_TIMEOUT_S

DURATION_S = 3.0
RATE_HZ = 1000.0


@dataclass(frozen=True)
class Runs:
    ideal: SimResult
    passive: SimResult
    limit_a: float


@pytest.fixture(scope="module")
def runs() -> Runs:
    s, case, ctrl = load_settings(), load_case("case2"), load_controller("tuned")
    ideal = simulate(case.motion, DURATION_S, RATE_HZ, s.plant, ctrl, s.sensor, "nonlinear")
    passive = simulate(case.motion, DURATION_S, RATE_HZ, s.plant, None, s.sensor, "nonlinear")
    return Runs(ideal, passive, s.plant.valve_input_limit_v * s.plant.valve_driver_a_per_v)


def faulted(spec: str) -> SimResult:
    s, case, ctrl = load_settings(), load_case("case2"), load_controller("tuned")
    return simulate(case.motion, DURATION_S, RATE_HZ, s.plant, ctrl, s.sensor, "nonlinear",
                    faults=[parse_fault(spec)])


def isolation(run: SimResult, passive: SimResult, w: np.ndarray) -> float:
    return 100.0 * (1.0 - np.std(run.machine_m[w]) / np.std(passive.machine_m[w]))


@pytest.mark.parametrize(("spec", "t_end_s"), [
    ("stall-controller@1.3:0.05", 1.35),
    ("stall-ground@1.3:0.05", 1.35),
    ("drop-ground@1.3:20", 1.32),
    ("start-controller@1.3", 1.3),
    ("restart-controller@1.3:0.05", 1.35),
    ("restart-plant@1.0:0.3", 1.3),
    ("late-ground@1.3:5", 1.305),
    ("dup-ground@1.3:20", 1.32),
    ("freeze-ground@1.3:100", 1.4),
])
def test_back_to_the_ideal_command_and_isolating(runs: Runs, spec: str, t_end_s: float) -> None:
    run = faulted(spec)
    t = run.t_s
    w = (t >= t_end_s + 0.5) & (t < t_end_s + 1.0)
    ideal = runs.ideal.command_v[w]
    err = np.sqrt(np.mean((run.command_v[w] - ideal) ** 2)) / np.sqrt(np.mean(ideal ** 2))
    assert err < 0.10, f"{spec}: u_c {100 * err:.1f} % off the ideal command"
    after = t >= t_end_s + 0.5
    assert np.all(np.abs(run.current_a[after]) < runs.limit_a * (1 - 1e-9)), "saturated"
    iso, iso0 = (isolation(r, runs.passive, after) for r in (run, runs.ideal))
    assert abs(iso - iso0) < 3.0, f"{spec}: isolation {iso:.1f} % vs {iso0:.1f} % fault-free"


@pytest.mark.parametrize("spec", ["restart-plant@1.0:0.3", "restart-controller@1.3:0.05",
                                  "start-controller@1.3"])
def test_restart_starts_from_a_safe_command(runs: Runs, spec: str) -> None:
    """After a restart of the plant (or its driver) or of the controller: the first command
    near 0 A, at most 5 % of the next 300 at full scale, the machine isolated again (its
    motion below half the passive one) within 0.5 s."""
    run = faulted(spec)
    f = parse_fault(spec)
    k = round((f.t_s + (0.0 if f.kind == "start-controller" else f.arg)) * RATE_HZ)
    first = run.current_a[k + 1]  # the first command applies one sample after its feedback
    assert abs(first) < 0.05 * runs.limit_a, f"first command {1e3 * first:.2f} mA"
    at_limit = np.abs(run.current_a[k + 1:k + 301]) >= runs.limit_a * (1 - 1e-9)
    assert at_limit.mean() <= 0.05
    w = (run.t_s >= run.t_s[k] + 0.5) & (run.t_s < run.t_s[k] + 0.7)
    assert np.std(run.machine_m[w]) < 0.5 * np.std(runs.passive.machine_m[w])


def test_stalled_controller_trips_the_plants_hold_and_ramps_to_zero(runs: Runs) -> None:
    """A stall longer than the watchdog timeout goes through the plant's CommandHold offline as
    on the node: the newest command held for the timeout, then a ramp at full scale per
    ``WATCHDOG_RAMP_S`` to 0 A (reached within timeout + ramp); after the stall the commands
    resume without a current step larger than the fault-free run's largest."""
    run = faulted("stall-controller@1.3:0.3")
    i, k0 = run.current_a, round(1.3 * RATE_HZ)  # i[k0]: the answer to the last sample k0 - 1
    kt = k0 + round(WATCHDOG_TIMEOUT_S * RATE_HZ)
    assert i[k0] != 0.0 and np.all(i[k0:kt + 1] == i[k0]), "not held for the timeout"
    per_sample = runs.limit_a / (WATCHDOG_RAMP_S * RATE_HZ)
    j = np.arange(round(WATCHDOG_RAMP_S * RATE_HZ) + 2)
    np.testing.assert_allclose(np.abs(i[kt + j]), np.maximum(abs(i[kt]) - j * per_sample, 0.0),
                               rtol=0, atol=1e-9 * runs.limit_a, err_msg="not the hold's ramp")
    k_safe = kt + round(WATCHDOG_RAMP_S * RATE_HZ) + 1
    k_back = round(1.6 * RATE_HZ)
    assert np.all(i[k_safe:k_back + 1] == 0.0), "not at 0 A within timeout + ramp"
    resumed = np.abs(np.diff(i[k_back:k_back + 200])).max()
    assert 0.0 < resumed <= np.abs(np.diff(runs.ideal.current_a)).max()


def test_fault_free_equals_no_faults(runs: Runs) -> None:
    """A fault after the end changes nothing (the fault machinery is off the ideal path)."""
    run = faulted("drop-ground@10:5")
    assert np.array_equal(run.command_v, runs.ideal.command_v)
    assert np.array_equal(run.machine_m, runs.ideal.machine_m)


@pytest.mark.parametrize("bad", ["drop-ground", "nope@1", "drop-ground@x", "drop-ground@1:0",
                                 "drop-ground@1:2.5", "stall-controller@-1:0.1",
                                 "stall-ground@1:inf"])
def test_bad_fault_specs_are_refused(bad: str) -> None:
    with pytest.raises(FaultSpecError, match="fault"):
        parse_fault(bad)
