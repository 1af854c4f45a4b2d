"""Worst-case design: every claim of `tune` re-checked with the independent lti.report path."""

from __future__ import annotations

import itertools
import json
from pathlib import Path

import numpy as np
import pytest

from hydro_iso.cli import main
from hydro_iso.config import load_controller
from hydro_iso.core.lti import report
from hydro_iso.core.params import ControllerParams, PlantParams, SensorParams
from hydro_iso.core.tune import (
    DEFAULT_SET,
    TuneError,
    design_points,
    parse_uncertainty,
    perturbed,
    tune,
)

P = PlantParams()
S = SensorParams()
C = ControllerParams()
RATE = 1000.0


def corners(ranges: dict[str, tuple[float, float]]) -> list[dict[str, float]]:
    names = list(ranges)
    return [dict(zip(names, c, strict=True))
            for c in itertools.product(*[(ranges[n][0], 1.0, ranges[n][1]) for n in names])]


def test_default_controller_over_the_issue_set_matches_the_review() -> None:
    # the independent review: 8 of the 81 corners unstable with the default controller
    unstable = sum(not report(perturbed(P, f), C, S, RATE).stable for f in corners(DEFAULT_SET))
    assert unstable == 8


@pytest.fixture(scope="module")
def robust() -> object:
    return tune(P, S, C, rate_hz=RATE)


def test_robust_design_meets_the_margin_everywhere(robust: object) -> None:
    res = robust
    ctrl = res.design.ctrl  # type: ignore[attr-defined]
    worst5, worst20 = 100.0, 100.0
    # independent check: the full 1500-point grid and the closed-loop poles of lti.report, on
    # all 81 corners and on interior samples the design never saw
    pts = corners(DEFAULT_SET) + design_points(P, DEFAULT_SET, 30, 99)[81:]
    for f in pts:
        rep = report(perturbed(P, f), ctrl, S, RATE)
        assert rep.stable, f
        assert rep.min_return_difference >= 0.5 - 0.005, (f, rep.min_return_difference)
        worst5 = min(worst5, rep.iso_pct_at["5"])
        worst20 = min(worst20, rep.iso_pct_at["20"])
    d = res.design  # type: ignore[attr-defined]
    assert d.feasible and d.worst_rd >= 0.5
    # the search's own worst case is the corners' worst case (interior points are no worse
    # than 1 point here: |T| is monotone in the gain factors over this set)
    assert d.worst_iso_pct["5"] == pytest.approx(worst5, abs=1.0)
    assert d.worst_iso_pct["20"] == pytest.approx(worst20, abs=1.0)
    assert res.check["all_stable"] and res.check["worst_rd"] >= 0.5  # type: ignore[attr-defined]


def test_infeasible_targets_are_reported_with_the_tradeoff(robust: object) -> None:
    res = robust
    # the static gain K_Q/(K_ce K_L) spans x0.44..x3 over the set: feedforward alone leaves
    # 74 % of the motion at the worst corner, and a PI with 6 dB of margin at the x3 corner
    # cannot reach |S(5 Hz)| < 0.135 at the x0.44 corner; 90 % worst-case is out of reach
    assert res.targets_met is False  # type: ignore[attr-defined]
    assert "NOT" in res.verdict  # type: ignore[attr-defined]
    trade = res.tradeoff  # type: ignore[attr-defined]
    margins = [t["min_return_difference"] for t in trade]
    assert margins == sorted(margins) and 0.5 in margins and len(trade) >= 3
    assert all(t["feasible"] for t in trade)
    w5 = [t["worst_iso_pct"]["5"] for t in trade]
    # more margin never buys more worst-case isolation (1 point of search tolerance)
    assert all(b <= a + 1.0 for a, b in itertools.pairwise(w5))
    assert w5[0] > w5[-1] + 5.0
    # and the robust design is better than the default over the set where it matters: stable
    assert res.baseline["stable_everywhere"] is False  # type: ignore[attr-defined]


def test_narrow_set_meets_the_targets_and_writes_a_loadable_file(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "ctl.yaml"
    rc = main(["tune", "--uncertainty", "K_ce=0.9:1.1,K_Q=0.95:1.05,K_L=0.95:1.05,M=0.98:1.02",
               "--interior", "5", "--out", str(out), "--json"])
    assert rc == 0
    res = json.loads(capsys.readouterr().out)
    assert res["targets_met"] is True
    ctrl = load_controller(str(out))
    assert ctrl is not None
    nom = report(P, ctrl, S, RATE)
    assert nom.stable and nom.min_return_difference >= 0.5
    assert nom.iso_pct_at["5"] >= 90.0 and nom.iso_pct_at["20"] >= 60.0
    # the nominal isolation is not bought at the default's expense (issue: within 3 points)
    default = report(P, C, S, RATE)
    assert nom.iso_pct_at["5"] >= default.iso_pct_at["5"] - 3.0
    assert nom.iso_pct_at["20"] >= default.iso_pct_at["20"] - 3.0
    assert np.isfinite(res["seconds"])


@pytest.mark.parametrize(("spec", "message"), [
    ("K_ce=1.5:0.5", "need 0 < LO <= 1 <= HI"),
    ("Kce=0.5:1.5", "unknown"),
    ("K_ce=0.5", "expected NAME=LO:HI"),
])
def test_bad_uncertainty_is_one_clear_error(spec: str, message: str,
                                            capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(TuneError, match=message):
        parse_uncertainty(spec)
    assert main(["tune", "--uncertainty", spec]) == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err
