"""simulate / transmissibility / paper from the command line (JSON output)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from hydro_iso.cli import main


def run_json(capsys: pytest.CaptureFixture[str], *argv: str) -> dict:  # type: ignore[type-arg]
    assert main([*argv, "--json"]) == 0
    out: dict = json.loads(capsys.readouterr().out)  # type: ignore[type-arg]
    return out


def test_simulate_case2_tuned(capsys: pytest.CaptureFixture[str]) -> None:
    lin = run_json(capsys, "simulate", "case2", "--plant", "linear")
    nl = run_json(capsys, "simulate", "case2", "--plant", "nonlinear")
    assert lin["stable"] and lin["linear_loop_stable"]
    # tuned design on the paper's linear model beats the paper's 65 %; the nonlinear plant is
    # capped by the supply pressure (A_p P_S / K_L = 9.8 um < the 10 um motion)
    assert lin["isolation_pct"] > 70.0
    assert 40.0 < nl["isolation_pct"] < lin["isolation_pct"]
    assert nl["max_load_pressure_pa"] < 210e5
    assert nl["max_stroke_m"] < 9.9e-6 < lin["max_stroke_m"]
    assert lin["max_current_a"] <= 0.020 + 1e-12


def test_simulate_paper_gains_are_not_a_stable_loop(capsys: pytest.CaptureFixture[str]) -> None:
    res = run_json(capsys, "simulate", "case2", "--controller", "paper", "--plant", "linear",
                   "--duration", "1.0")
    assert res["linear_loop_stable"] is False and res["stable"] is False
    assert res["self_sustained_oscillation"] is True
    assert res["isolation_pct"] is None  # no isolation figure for an unstable loop
    assert res["rms_controlled_m"] > res["rms_uncontrolled_m"]  # the limit cycle moves more


def test_transmissibility_reports(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    tuned = run_json(capsys, "transmissibility", "--plot", str(tmp_path / "bode.png"))
    assert tuned["stable"] and tuned["gain_margin_db"] >= 6.0
    assert tuned["phase_margin_deg"] >= 30.0
    assert tuned["iso_pct_at"]["5"] >= 80.0 and tuned["iso_pct_at"]["20"] >= 65.0
    assert tuned["peak"] <= tuned["passive_peak"]
    assert tuned["mode_hz"] == pytest.approx(141.9, abs=0.5)
    assert (tmp_path / "bode.png").stat().st_size > 10_000
    paper = run_json(capsys, "transmissibility", "--controller", "paper")
    assert paper["stable"] is False
    slow = run_json(capsys, "transmissibility", "--controller", "paper", "--driver-gain", "2e-5")
    assert slow["stable"] is True and slow["iso_pct_at"]["5"] < 5.0


def test_paper_table(capsys: pytest.CaptureFixture[str]) -> None:
    res = run_json(capsys, "paper", "--no-plots")
    claims = {c["claim"]: c for c in res["claims"]}
    assert claims["machine mode"]["verdict"] == "reproduced"
    assert claims["Tab. 2 rise / settling / overshoot / peak"]["verdict"] == "reproduced"
    assert res["tab2"]["implied_driver_a_per_v"] == pytest.approx(1.98e-5, rel=0.02)
    assert res["tab2"]["step"]["rise_time_s"] == pytest.approx(0.337, rel=0.03)
    assert claims["closed loop stable (Tab. 2)"]["verdict"] == "NOT reproduced"
    rates = {(r["controller"], r["rate_hz"]): r for r in res["isolation_vs_rate"]}
    assert rates[("tuned", 1000.0)]["stable"]


@pytest.mark.parametrize(("argv", "message"), [
    (["simulate", "nosuchcase"], "case 'nosuchcase': no such preset"),
    (["simulate", "case2", "--controller", "nope"], "controller 'nope': no such preset"),
    (["simulate", "case2", "--rate", "300"], "below the Nyquist frequency"),
    (["simulate", "case2", "--driver-gain", "-1"],
     "valve_driver_a_per_v = -1 A/V is out of range"),
])
def test_bad_input_gives_one_line_and_exit_2(capsys: pytest.CaptureFixture[str],
                                              argv: list[str], message: str) -> None:
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err


def test_simulate_with_faults(capsys: pytest.CaptureFixture[str]) -> None:
    """--fault: the same loop with node-like faults; a 50 ms controller stall and 20 dropped
    accelerometer samples cost at most a few points (the command path recovers)."""
    clean = run_json(capsys, "simulate", "case2", "--plant", "linear")
    hit = run_json(capsys, "simulate", "case2", "--plant", "linear",
                   "--fault", "stall-controller@1.0:0.05", "--fault", "drop-ground@1.2:20")
    assert hit["faults"] == ["stall-controller@1:0.05", "drop-ground@1.2:20"]
    assert clean["faults"] == []
    assert hit["stable"] and abs(hit["isolation_pct"] - clean["isolation_pct"]) < 3.0
    assert hit["isolation_pct"] != clean["isolation_pct"]  # the faults did something
    assert main(["simulate", "case2", "--fault", "drop-ground@1:0"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "whole number of samples" in err
