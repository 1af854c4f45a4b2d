"""Bring-up end to end: excite a perturbed plant, identify it from the bag, tune for it, and the
tuned loop isolates that plant better than the default controller."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore

from hydro_iso.cli import main
from hydro_iso.config import load_controller, load_settings
from hydro_iso.core import excitation as exc
from hydro_iso.core.lti import report
from hydro_iso.core.params import ControllerParams, PlantParams, SensorParams, with_changes

TS = get_typestore(Stores.ROS2_JAZZY)
P = PlantParams()
TRUE = with_changes(
    P, flow_pressure_coeff_m3_per_s_per_pa=0.6 * P.flow_pressure_coeff_m3_per_s_per_pa,
    load_stiffness_n_per_m=1.15 * P.load_stiffness_n_per_m, mass_kg=0.95 * P.mass_kg)


def _header(stamp: int) -> Any:
    return TS.types["std_msgs/msg/Header"](
        stamp=TS.types["builtin_interfaces/msg/Time"](sec=stamp // 10**9,
                                                       nanosec=stamp % 10**9), frame_id="")


def write_excitation_bag(path: Path, run: exc.OpenLoopRun, ps: float) -> None:
    """The topics a lockstep excitation run records: the i-th command answers sample i and is
    applied from sample i + 1."""
    js, fp, fa = ("sensor_msgs/msg/JointState", "sensor_msgs/msg/FluidPressure",
                  "std_msgs/msg/Float64MultiArray")
    cmd = np.roll(run.current_a, -1)
    t0 = 1_700_000_000 * 10**9
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as w:
        conns = {t: w.add_connection(t, ty, typestore=TS) for t, ty in (
            ("/sim/ground", js), ("/sim/machine", js), ("/joint_states", js),
            ("/valve/commands", fa), ("/actuator/pressure_a", fp), ("/actuator/pressure_b", fp))}
        layout = TS.types["std_msgs/msg/MultiArrayLayout"](dim=[], data_offset=0)
        for k in range(run.t_s.size):
            st = t0 + round(run.t_s[k] * 1e9)

            def joint(name: str, x: float, stamp: int = st) -> Any:
                return TS.types[js](header=_header(stamp), name=[name], position=np.array([x]),
                                    velocity=np.array([0.0]), effort=np.array([0.0]))

            msgs = {
                "/sim/ground": (joint("ground", run.ground_m[k]), js),
                "/sim/machine": (joint("machine", run.ground_m[k] + run.stroke_m[k]), js),
                "/joint_states": (joint("actuator", run.stroke_m[k]), js),
                "/valve/commands": (TS.types[fa](layout=layout, data=np.array([cmd[k]])), fa),
                "/actuator/pressure_a": (TS.types[fp](header=_header(st), variance=0.0,
                    fluid_pressure=0.5 * ps + 0.5 * run.load_pressure_pa[k]), fp),
                "/actuator/pressure_b": (TS.types[fp](header=_header(st), variance=0.0,
                    fluid_pressure=0.5 * ps - 0.5 * run.load_pressure_pa[k]), fp),
            }
            for topic, (msg, ty) in msgs.items():
                w.write(conns[topic], st + 100_000, bytes(TS.serialize_cdr(msg, ty)))


def run_json(capsys: pytest.CaptureFixture[str], *argv: str) -> dict[str, Any]:
    assert main([*argv, "--json"]) == 0
    out: dict[str, Any] = json.loads(capsys.readouterr().out)
    return out


def test_excite_identify_tune_beats_the_default(tmp_path: Path,
                                                capsys: pytest.CaptureFixture[str]) -> None:
    ms = exc.Multisine(0.0004, 2.0, 450.0, 1.0)
    assert exc.check(ms, P, 1000.0, 5.0) == []  # checked against the configured plant
    bag = tmp_path / "excite"
    write_excitation_bag(bag, exc.simulate_open_loop(TRUE, ms, 5.0, 1000.0), P.supply_pressure_pa)
    plant_file = tmp_path / "plant.yaml"
    ident = run_json(capsys, "identify", str(bag), "--out", str(plant_file))
    got = load_settings(plant_file).plant  # the file every command takes as --config
    for field in ("flow_pressure_coeff_m3_per_s_per_pa", "load_stiffness_n_per_m", "mass_kg",
                  "flow_gain_m3_per_s_per_a"):
        assert getattr(got, field) == pytest.approx(getattr(TRUE, field), rel=1e-3), field
    assert ident["delay_samples"] == 1
    # the default controller on it: stable, but short of the margin
    before = run_json(capsys, "transmissibility", "--config", str(plant_file))
    assert before["stable"] and before["min_return_difference"] < 0.5
    # tune for the identified plant, with what identification leaves uncertain (+-10 %)
    ctl_file = tmp_path / "ctl.yaml"
    tuned = run_json(capsys, "tune", "--plant-params", str(plant_file), "--uncertainty",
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
    assert mine.iso_pct_at["5"] >= 90.0 and mine.iso_pct_at["20"] >= 60.0
