# mypy: disable-error-code="no-untyped-call"
"""Bring-up on the real topics, in lockstep: the machine accelerometer and active damping in the
nodes equal the offline loop sample for sample; the excitation node excites a perturbed plant
(a plant parameter file), the recorder records it, ``hydro-iso identify`` fits it from the bag,
``hydro-iso tune`` designs for it, and the tuned loop isolates that plant better than the
default controller."""

from __future__ import annotations

import json
from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml

from hydro_iso import contract
from hydro_iso.cli import main
from hydro_iso.config import load_case, load_controller, load_settings
from hydro_iso.core import excitation as exc
from hydro_iso.core.loop import simulate
from hydro_iso.core.lti import report
from hydro_iso.core.params import ControllerParams, PlantParams, SensorParams, with_changes

pytestmark = pytest.mark.ros

#: the damped preset: band-pass and shaping section (core.damping)
_preset = load_controller("tuned_damped")
assert _preset is not None
DAMPED: ControllerParams = _preset
P = PlantParams()
TRUE = with_changes(
    P, flow_pressure_coeff_m3_per_s_per_pa=0.6 * P.flow_pressure_coeff_m3_per_s_per_pa,
    load_stiffness_n_per_m=1.15 * P.load_stiffness_n_per_m, mass_kg=0.95 * P.mass_kg)


def _lock() -> list[Any]:
    from rclpy.parameter import Parameter

    return [Parameter("mode", value="lockstep")]


def test_damped_lockstep_equals_offline(ros_context: object, executor: object,
                                        spin: Any) -> None:
    """The controller node with active damping subscribes to /machine/imu and answers each
    sample with both measurements: the run equals simulate() with the damping, and differs
    from the undamped one (the machine accelerometer really reached the controller)."""
    from rclpy.parameter import Parameter

    from hydro_iso.nodes.controller import Controller
    from hydro_iso.nodes.ground_emulator import GroundEmulator
    from hydro_iso.nodes.plant import PlantNode
    from hydro_iso.nodes.runlog import sim_result

    duration = 0.4
    sim = [Parameter("use_sim_time", value=True)]
    ground = GroundEmulator(context=ros_context, parameter_overrides=[
        *_lock(), *sim, Parameter("case", value="case2"), Parameter("duration_s", value=duration)])
    ctl = Controller(context=ros_context, parameter_overrides=[
        *_lock(), *sim, Parameter("keep_log", value=True),
        *[Parameter(k, value=float(v)) for k, v in asdict(DAMPED).items()]])
    plant = PlantNode(context=ros_context, parameter_overrides=[
        *_lock(), Parameter("keep_log", value=True), Parameter("plant", value="nonlinear"),
        Parameter("duration_s", value=duration), Parameter("steady_start_s", value=0.2),
        Parameter("stop_at_duration", value=True)])
    for node in (ground, ctl, plant):
        executor.add_node(node)  # type: ignore[attr-defined]
    assert ctl.damped
    assert spin(executor, lambda: plant.finished, 60.0), f"stalled at {plant.k}"
    run = sim_result(plant.log_arrays(), 1000.0, ctl.log.arrays())
    s = load_settings()
    motion = load_case("case2", duration).motion
    offline = simulate(motion, duration, 1000.0, s.plant, DAMPED, s.sensor, "nonlinear")
    undamped = simulate(motion, duration, 1000.0, s.plant, ControllerParams(), s.sensor,
                        "nonlinear")
    for name in ("current_a", "stroke_m", "machine_m", "output_v"):
        np.testing.assert_allclose(getattr(run, name), getattr(offline, name), rtol=1e-12,
                                   atol=1e-300, err_msg=name)
    assert np.max(np.abs(offline.current_a - undamped.current_a)) > 1e-4  # 0.1 mA


def _run_json(capsys: pytest.CaptureFixture[str], *argv: str) -> dict[str, Any]:
    assert main([*argv, "--json"]) == 0
    out: dict[str, Any] = json.loads(capsys.readouterr().out)
    return out


def test_excite_identify_tune_in_lockstep(ros_context: object, executor: object, spin: Any,
                                          tmp_path: Path,
                                          capsys: pytest.CaptureFixture[str]) -> None:
    from rclpy.parameter import Parameter

    from hydro_iso.bag.options import RecorderConfig
    from hydro_iso.nodes.excitation import DEFAULT, Excitation
    from hydro_iso.nodes.ground_emulator import GroundEmulator
    from hydro_iso.nodes.plant import PlantNode
    from hydro_iso.nodes.recorder import RecorderNode

    duration = 5.0
    # the perturbed plant, as a hardware plant would be: a parameter file of the plant node
    true_file = tmp_path / "true_plant.yaml"
    true_file.write_text(yaml.safe_dump({"plant": {"ros__parameters": {
        k: float(getattr(TRUE, k)) for k in ("flow_pressure_coeff_m3_per_s_per_pa",
                                             "load_stiffness_n_per_m", "mass_kg")}}}))
    assert exc.check(DEFAULT, P, 1000.0, duration) == []  # against the configured plant
    sim = [Parameter("use_sim_time", value=True)]
    ground = GroundEmulator(context=ros_context, parameter_overrides=[
        *_lock(), *sim, Parameter("case", value="quiet"), Parameter("duration_s", value=duration)])
    excite = Excitation(context=ros_context, parameter_overrides=[
        *_lock(), Parameter("duration_s", value=duration)])
    plant = PlantNode(context=ros_context, cli_args=["--ros-args", "--params-file",
                                                      str(true_file)],
                      parameter_overrides=[
        *_lock(), Parameter("plant", value="linear"), Parameter("duration_s", value=duration),
        Parameter("steady_start_s", value=1.0), Parameter("stop_at_duration", value=True),
        Parameter("min_subscribers", value=2), Parameter("start_delay_s", value=1.0)])
    assert plant.params.mass_kg == pytest.approx(TRUE.mass_kg)  # the file was read
    bag = tmp_path / "excite"
    topics = (*[t.name for t in (contract.JOINT_STATES, contract.VALVE_COMMANDS,
                                 contract.PRESSURE_A, contract.PRESSURE_B, contract.SIM_GROUND,
                                 contract.SIM_MACHINE, contract.MACHINE_IMU)], "/clock")
    rec = RecorderNode(RecorderConfig(bag, topics=topics, discovery_period_s=0.1),
                       context=ros_context).start()
    try:
        for node in (ground, excite, plant):
            executor.add_node(node)  # type: ignore[attr-defined]
        assert spin(executor, lambda: plant.finished, 60.0), f"stalled at {plant.k}"
    finally:
        meta = rec.stop()
        rec.destroy_node()
    counts = {t.name: t.message_count for t in meta.topics}
    n = round(duration * 1000)
    assert counts[contract.VALVE_COMMANDS.name] >= n - 1, counts
    assert counts[contract.MACHINE_IMU.name] == counts[contract.JOINT_STATES.name], counts
    # identify from the bag: the file every command takes
    plant_file = tmp_path / "plant.yaml"
    ident = _run_json(capsys, "identify", str(bag), "--out", str(plant_file))
    got = load_settings(plant_file).plant
    for field in ("flow_pressure_coeff_m3_per_s_per_pa", "load_stiffness_n_per_m", "mass_kg",
                  "flow_gain_m3_per_s_per_a"):
        assert getattr(got, field) == pytest.approx(getattr(TRUE, field), rel=0.01), field
    assert ident["delay_samples"] == 1
    # tune for it, with what identification leaves uncertain
    ctl_file = tmp_path / "ctl.yaml"
    tuned = _run_json(capsys, "tune", "--plant-params", str(plant_file), "--uncertainty",
                      "K_ce=0.9:1.1,K_Q=0.9:1.1,K_L=0.95:1.05,M=0.95:1.05", "--interior", "3",
                      "--out", str(ctl_file))
    assert tuned["design"]["feasible"]
    ctrl = load_controller(str(ctl_file))
    assert ctrl is not None
    s = SensorParams()
    mine, default = report(TRUE, ctrl, s, 1000.0), report(TRUE, ControllerParams(), s, 1000.0)
    assert mine.stable and mine.min_return_difference >= 0.5 > default.min_return_difference
    for f in ("5", "20", "30"):
        assert mine.iso_pct_at[f] > default.iso_pct_at[f] + 0.2, (f, mine, default)


def test_excitation_out_of_limits_is_refused(ros_context: object) -> None:
    """A signal the actuator cannot take is refused at start-up with the reasons, one line."""
    from rclpy.parameter import Parameter

    from hydro_iso.nodes.excitation import Excitation
    from hydro_iso.nodes.params import NodeParameterError

    with pytest.raises(NodeParameterError, match="excitation refused: amplitude 30 mA exceeds"):
        Excitation(context=ros_context, parameter_overrides=[
            Parameter("excitation_amplitude_a", value=0.03)])
    with pytest.raises(NodeParameterError,
                       match=r"predicted load pressure up to \d+ bar exceeds half what"):
        Excitation(context=ros_context, parameter_overrides=[
            Parameter("excitation_amplitude_a", value=0.01),
            Parameter("excitation_f_lo_hz", value=100.0),
            Parameter("excitation_f_hi_hz", value=200.0)])


def test_damping_is_switched_only_at_start_up(ros_context: object) -> None:
    """A live gain change is applied; switching the damping on or off live is refused with the
    reason (the /machine/imu subscription is made at start-up)."""
    from rclpy.parameter import Parameter

    from hydro_iso.nodes.controller import Controller

    plain = Controller(context=ros_context)
    (res,) = plain.set_parameters([Parameter("damping_gain_v_per_m_s2", value=0.1)])
    assert not res.successful and "only at start-up" in res.reason
    assert plain.core.damping is None
    damped = Controller(context=ros_context, node_name="damped", parameter_overrides=[
        Parameter(k, value=float(v)) for k, v in asdict(DAMPED).items()])
    assert damped.damped and damped.core.damping is not None
    (res,) = damped.set_parameters([Parameter("damping_gain_v_per_m_s2", value=0.3)])
    assert res.successful and damped.core.damping.ctrl.damping_gain_v_per_m_s2 == 0.3
    (res,) = damped.set_parameters([Parameter("damping_gain_v_per_m_s2", value=0.0)])
    assert not res.successful and "switched off only at start-up" in res.reason
    for node in (plain, damped):
        node.destroy_node()
