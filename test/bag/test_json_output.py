"""``--json`` is strict JSON everywhere: no ``NaN``/``Infinity`` tokens (a missing figure is
``null``), one object on stdout, for every subcommand that has the option.

The JSON is parsed with a ``parse_constant`` that rejects NaN/Infinity (Python's json accepts
them by default, which is how ``NaN`` slipped through before).  ``faults`` and ``bench`` take
minutes for real: their printing path is checked with a scenario / result holding NaN.
``run`` runs a short lockstep loop with the recorder on this suite's ROS domains.
"""

from __future__ import annotations

import json
import math
import shutil
from pathlib import Path
from typing import Any

import pytest

from hydro_iso.bag.reader import BagReader
from hydro_iso.cli import main

from .conftest import next_domain

DATA = Path(__file__).resolve().parents[1] / "data"
RECORDED = DATA / "recorded" / "case2_lockstep"


def _reject(token: str) -> Any:
    raise AssertionError(f"not strict JSON: {token}")


def strict(capsys: pytest.CaptureFixture[str], argv: list[str], rc: int = 0) -> Any:
    code = main(argv)
    out = capsys.readouterr().out
    assert code == rc, (argv, out)
    return json.loads(out, parse_constant=_reject)


def test_offline_commands(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    sim = strict(capsys, ["simulate", "case1", "--duration", "0.3", "--json"])
    assert sim["isolation_pct"] is None or math.isfinite(sim["isolation_pct"])
    quiet = strict(capsys, ["simulate", "quiet", "--duration", "0.3", "--json"])
    assert quiet["isolation_pct"] is None  # no ground motion: no isolation figure, not NaN
    strict(capsys, ["transmissibility", "--json"])
    unstable = strict(capsys, ["transmissibility", "--controller", "paper", "--json"])
    assert unstable["stable"] is False
    paper = strict(capsys, ["paper", "--no-plots", "--json"])
    assert paper["claims"]
    ana = strict(capsys, ["analyze", str(RECORDED), "--json"])
    assert ana["isolation"]["isolation_pct"] == pytest.approx(65.04, abs=0.01)
    plots = strict(capsys, ["plot", str(RECORDED), "--out", str(tmp_path / "p"), "--json"])
    assert all(Path(f).stat().st_size > 1000 for f in plots["files"])
    err = strict(capsys, ["analyze", str(tmp_path), "--json"], rc=2)
    assert "not a bag" in err["error"]
    info = strict(capsys, ["bag", "info", str(RECORDED), "--json"])
    assert info["message_count"] == 8039 and info["dropped_messages"] == "0"
    # recover: the bag without its metadata.yaml gets a new one
    bag = tmp_path / "bag"
    shutil.copytree(RECORDED, bag)
    (bag / "metadata.yaml").unlink()
    rec = strict(capsys, ["bag", "recover", str(bag), "--json"])
    assert rec["messages"] == 8039 and (bag / "metadata.yaml").is_file()


def test_faults_and_bench_print_nan_figures_as_null(
        capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch,
        tmp_path: Path) -> None:
    import hydro_iso.cli.bench as bench
    import hydro_iso.testing.faults as faults

    def scenario(work: Path, domain: int) -> faults.ScenarioResult:
        return faults.ScenarioResult("fake", "nothing", "no recovery", {
            "recovered_after_ms": math.nan, "current_at_detection_a": -0.01,
            "time_to_safe_state_ms": math.inf})

    monkeypatch.setitem(faults.SCENARIOS, "fake", scenario)
    res = strict(capsys, ["faults", "--only", "fake", "--json", "--work-dir", str(tmp_path)])
    assert res["scenarios"][0]["measured"] == {
        "recovered_after_ms": None, "current_at_detection_a": -0.01,
        "time_to_safe_state_ms": None}

    def fake_bench(*_a: object, **_k: object) -> dict[str, Any]:
        return {"offline": {"rate_hz": 1000.0, "x_realtime": math.nan}, "targets": []}

    monkeypatch.setattr(bench, "run_bench", fake_bench)
    assert strict(capsys, ["bench", "--json"])["offline"]["x_realtime"] is None


def test_run_lockstep_json_with_recording(
        capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch,
        tmp_path: Path) -> None:
    monkeypatch.setenv("ROS_DOMAIN_ID", str(next_domain()))
    bag = tmp_path / "rec"
    argv = ["run", "quiet", "--mode", "lockstep", "--duration", "0.3", "--record", str(bag),
            "--json"]
    code = main(argv)
    res = json.loads(capsys.readouterr().out, parse_constant=_reject)
    # strict JSON also when the run fails (rc 1: e.g. the plant's wall-time limit on a
    # machine at load 30); the physics figures are checked only for a complete run
    assert code == (0 if res["error"] is None else 1), res["error"]
    if res["error"] is None:
        # the quiet case has no ground motion: the isolation is a missing figure, not NaN
        assert res["summary"]["isolation_pct"] is None
    rec = res["recording"]
    with BagReader(bag) as r:
        assert rec["messages"] == r.message_count > 0
        assert rec["topics"] == len(r.topics)
        assert rec["dropped_messages"] == int(r.metadata.custom_data[  # type: ignore[union-attr]
            "hydro_iso.dropped_messages"]) == 0
    assert rec["finalised"] is True and rec["error"] is None


def test_record_json_after_sigint(tmp_path: Path) -> None:
    import os
    import signal
    import subprocess
    import sys
    import time

    bag = tmp_path / "rec"
    exe = Path(sys.executable).with_name("hydro-iso")
    proc = subprocess.Popen([str(exe), "record", str(bag), "--json"], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True,
                            env={**os.environ, "ROS_DOMAIN_ID": str(next_domain())})
    try:
        deadline = time.monotonic() + 90.0  # generous: start-up takes >10 s at load 30
        while not bag.exists() and time.monotonic() < deadline:
            time.sleep(0.1)
        assert bag.exists(), "the recorder did not create its bag"
        time.sleep(1.0)
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=90)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    assert proc.returncode == 0, err
    res = json.loads(out, parse_constant=_reject)
    assert res["finalised"] is True and res["error"] is None and res["exit_code"] == 0
    with BagReader(bag) as r:
        assert res["messages"] == r.message_count and res["topics"] == len(r.topics)
    assert "recorded" in err  # the recorder's own summary line went to stderr


def test_play_json(capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("ROS_DOMAIN_ID", str(next_domain()))
    info = strict(capsys, ["bag", "info", str(RECORDED), "--json"])
    (want,) = [t["message_count"] for t in info["topics"] if t["name"] == "/joint_states"]
    res = strict(capsys, ["play", str(RECORDED), "--rate", "20", "--topics", "/joint_states",
                          "--json"])
    assert res["topics"] == {"/joint_states": "/joint_states"}
    assert res["published"] == want == 1000, res
