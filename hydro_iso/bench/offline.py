"""Offline closed-loop speed: x real time of the nonlinear loop and its ratio to Radau.

    .venv/bin/python -m hydro_iso.bench.offline [--duration S] [--rate HZ] [--json]

Runs, in one invocation: the nonlinear closed loop (case 2, tuned) for ``--duration`` seconds of
simulated time, the linear one, and the same nonlinear loop with the plant integrated by
solve_ivp(Radau, rtol=1e-8) for a shorter span (Radau is ~1000x slower), then prints x real
time, the speed ratio to Radau and the RMS difference between the two on the common span.
Target (issue "Physics core"): >= 100x real time at 1 kHz.
"""

from __future__ import annotations

import argparse
import json
import platform
import time

import numpy as np

from hydro_iso.config import load_case, load_controller, load_settings
from hydro_iso.core.ground import GroundMotion, Sines
from hydro_iso.core.loop import simulate
from hydro_iso.core.reference import radau_closed_loop


def best_of(n: int, fn):  # type: ignore[no-untyped-def]
    best = float("inf")
    out = None
    for _ in range(n):
        t0 = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t0)
    return best, out


def measure(duration_s: float = 10.0, radau_duration_s: float = 0.3, rate_hz: float = 1000.0,
            repeats: int = 3) -> dict[str, object]:
    """The figures printed by this script (best of ``repeats`` runs each)."""
    s = load_settings()
    ctrl = load_controller("tuned", rate_hz)
    case = load_case("case2", duration_s)
    res: dict[str, object] = {"machine": platform.processor() or platform.machine(),
                              "python": platform.python_version(), "rate_hz": rate_hz}
    for kind in ("nonlinear", "linear"):
        el, _ = best_of(repeats, lambda k=kind: simulate(case.motion, duration_s, rate_hz,
                                                         s.plant, ctrl, s.sensor, k))
        res[f"{kind}_x_realtime"] = duration_s / el
        res[f"{kind}_us_per_sample"] = el / (duration_s * rate_hz) * 1e6
    # the reference: same loop, small motion (no clamps engaged), Radau plant
    small = GroundMotion((Sines((3e-6, 0.5e-6), (20.0, 55.0)),), 0.05)
    d = radau_duration_s
    el_f, fast = best_of(repeats, lambda: simulate(small, d, rate_hz, s.plant, ctrl, s.sensor,
                                                   "nonlinear"))
    t0 = time.perf_counter()
    _, xm, _ = radau_closed_loop(small, d, rate_hz, s.plant, ctrl, s.sensor, "nonlinear")
    el_r = time.perf_counter() - t0
    res["radau_x_realtime"] = d / el_r
    res["speed_ratio_to_radau"] = el_r / el_f
    res["rms_difference_pct_of_response_rms"] = float(
        100 * np.sqrt(np.mean((fast.machine_m - xm) ** 2)) / np.sqrt(np.mean(xm ** 2)))
    res["target_x_realtime"] = 100.0
    res["target_met"] = bool(res["nonlinear_x_realtime"] >= 100.0)  # type: ignore[operator]
    return res


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=10.0)
    ap.add_argument("--radau-duration", type=float, default=0.3)
    ap.add_argument("--rate", type=float, default=1000.0)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    res = measure(args.duration, args.radau_duration, args.rate)
    if args.json:
        print(json.dumps(res))
    else:
        for k, v in res.items():
            print(f"{k:38s} {v:.4g}" if isinstance(v, float) else f"{k:38s} {v}")
        if not res["target_met"]:
            print(f"MISSED: nonlinear loop runs {res['nonlinear_x_realtime']:.1f}x real time, "
                  f"target 100x ({100 / res['nonlinear_x_realtime']:.2f}x too slow)")  # type: ignore[operator]
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
