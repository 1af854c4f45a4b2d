# mypy: disable-error-code="no-untyped-call"
"""Issue 9's acceptance, the way a user starts the loop: the README's ``ros2 run`` lines (the
venv's node executables, the README's parameter files only, no orchestrator), recorder first,
the three loop nodes in every start order with 0-2 s gaps; and the ROS 2 CLI poking the running
loop.  Judged from the bag with the project's analysis against the offline loop over the same
steady-state window (see ``harness``).

Why sequential: each run is 4 node processes on this 2-core machine; two loops at once would
share the cores with each other and spoil the timing the runs are judged on.  A run costs ~15 s
(recorder 1 s, gaps 0-4 s, start-up, 8.5 s of loop, stop, ~2 s of analysis).
"""

from __future__ import annotations

import json
import subprocess
import time
from pathlib import Path
from typing import Any

import pytest

from .harness import (
    LOOP_NODES,
    Figures,
    LoopRun,
    evaluate,
    iter_orders,
    log_problems,
    python,
    readme_commands,
    run_loop,
    user_env,
)

pytestmark = [pytest.mark.ros, pytest.mark.slow, pytest.mark.acceptance]

#: loop length after the motion started [s]: the steady-state window is t >= 1.5 s (the case's),
#: so every run is judged on >= 6.9 s of steady state
LOOP_S = 8.5
#: isolation of a run against the offline figure, and of the poked run against the unpoked
ISOLATION_POINTS = 5.0
POKE_POINTS = 2.0
CURRENT_AT_LIMIT_MAX = 0.02
#: the bag must hold the window's samples for its isolation to mean anything
RECORDED_MIN = 0.99
PERIOD_MAX_US = 5000.0
POKE = Path(__file__).with_name("poke.py")

ORDERS = list(iter_orders())
#: 0-2 s between consecutive starts: each gap value at both positions, and equal and unequal
GAPS = [(1.0, 1.0), (2.0, 0.0), (0.0, 2.0), (0.0, 0.0), (2.0, 2.0), (0.5, 1.5)]
CASES = list(zip(ORDERS, GAPS, strict=True))
#: the README's order (its lines' order) and gaps of a user typing at a normal pace
README_ORDER, README_GAPS = ("ground_emulator", "plant", "controller"), (1.0, 1.0)
assert (README_ORDER, README_GAPS) in CASES

#: runs of this session, for the poke test's comparison with the same run without the CLI
_RUNS: dict[tuple[tuple[str, ...], tuple[float, ...]], Figures] = {}


def _case_id(case: tuple[tuple[str, ...], tuple[float, ...]]) -> str:
    order, gaps = case
    short = {"ground_emulator": "g", "plant": "p", "controller": "c"}
    return "-".join(short[n] for n in order) + "_" + "-".join(f"{g:g}" for g in gaps)


def _diagnose(run: LoopRun) -> str:
    return "; ".join(f"{n}: exit {run.exit_codes.get(n)} {log_problems(t)}"
                     for n, t in run.logs.items())


def test_readme_lines_start_every_loop_node() -> None:
    commands = readme_commands()
    assert set(LOOP_NODES) <= set(commands)
    for name in LOOP_NODES:
        assert commands[name][0].endswith(f"hydro_iso_{name}")
        assert "--params-file" in commands[name]


@pytest.mark.parametrize("case", CASES, ids=[_case_id(c) for c in CASES])
def test_any_start_order_isolates_like_offline(
        case: tuple[tuple[str, ...], tuple[float, ...]], domain_id: int,
        tmp_path: Path) -> None:
    order, gaps = case
    run = run_loop(tmp_path, domain_id, order, gaps, loop_s=LOOP_S)
    assert run.error is None, f"{run.error}; {_diagnose(run)}"
    fig = evaluate(run, min_recorded=RECORDED_MIN)
    _RUNS[case] = fig
    print(f"{_case_id(case)}: {fig.line()}")
    assert fig.isolation_pct >= fig.offline_isolation_pct - ISOLATION_POINTS, fig.line()
    assert abs(fig.isolation_pct - fig.offline_isolation_pct) <= ISOLATION_POINTS, fig.line()
    assert fig.current_at_limit <= CURRENT_AT_LIMIT_MAX, fig.line()


def _poke(domain: int) -> dict[str, Any]:
    t0 = time.time_ns()
    res = subprocess.run([python(), str(POKE), "--times", "10", "--listen-s", "1.0"],
                         env=user_env(domain), capture_output=True, text=True, timeout=300)
    out: dict[str, Any] = {"start_ns": t0, "end_ns": time.time_ns(), "exit": res.returncode,
                           "stderr": res.stderr[-2000:]}
    try:
        out.update(json.loads(res.stdout.strip().splitlines()[-1]))
    except (json.JSONDecodeError, IndexError):
        out["stdout"] = res.stdout[-2000:]
    return out


def test_cli_use_does_not_disturb_the_loop(domain_id: int, tmp_path: Path) -> None:
    """10 rounds of a new participant calling both nodes' parameter services and listening to
    /joint_states: plant period max <= 5 ms while it pokes, no watchdog trip, isolation within
    2 points of the same start without it."""
    case = (README_ORDER, README_GAPS)
    base = _RUNS.get(case)
    if base is None:
        quiet = run_loop(tmp_path / "quiet", domain_id, README_ORDER, README_GAPS,
                         loop_s=LOOP_S)
        assert quiet.error is None, f"{quiet.error}; {_diagnose(quiet)}"
        base = evaluate(quiet, min_recorded=RECORDED_MIN)
    run = run_loop(tmp_path / "poked", domain_id, README_ORDER, README_GAPS, loop_s=1.0,
                   during=lambda: _poke(domain_id))
    assert run.error is None, f"{run.error}; {_diagnose(run)}"
    poke = run.during
    assert poke["exit"] == 0, poke
    rounds = poke["rounds"]
    assert len(rounds) == 10
    for r in rounds:
        assert r["controller"]["set"] == "kp" and r["controller"]["set_ok"], r
        assert r["controller"]["listed"] > 0 and r["plant"]["listed"] > 0, r
        assert r["joint_states"] > 0, r
    fig = evaluate(run, min_recorded=RECORDED_MIN)
    covering = covering_statuses(fig, poke["start_ns"], poke["end_ns"])
    assert covering, f"no plant status while the CLI was used: {fig.window_period_max_us}"
    worst = max(v for _, v in covering)
    span_s = (poke["end_ns"] - poke["start_ns"]) / 1e9
    print(f"poked: {fig.line()}; during the CLI use ({span_s:.1f} s) period max <= "
          f"{worst / 1e3:.2f} ms ({len(covering)} statuses); "
          f"unpoked: {base.line()}")
    assert fig.watchdog_trips == 0, fig.line()
    assert worst <= PERIOD_MAX_US, (worst, covering)
    assert abs(fig.isolation_pct - base.isolation_pct) <= POKE_POINTS, (fig.line(), base.line())


def covering_statuses(fig: Figures, start_ns: int, end_ns: int) -> list[tuple[int, float]]:
    """(log time, period bound [us]) of the plant statuses whose 1000-sample windows overlap
    [start_ns, end_ns]: from the first status after the start to the first one after the end."""
    after = [(t, v) for t, v, _ in fig.window_period_max_us if t >= start_ns]
    inside = [(t, v) for t, v in after if t <= end_ns]
    return inside + after[len(inside):len(inside) + 1]
