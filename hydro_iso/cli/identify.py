"""``hydro-iso identify BAG``: fit the plant to a recorded excitation run, write a plant file."""

from __future__ import annotations

import argparse
import math
from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np

from hydro_iso.cli.common import USER_ERRORS, fail, print_json, table

HELP = ("fit K_Q, K_ce, K_L, M, damping and the valve to a recorded excitation run "
        "(confidence intervals, coherence, residual); write a plant parameter file")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("bag", type=Path, help="bag of an excitation run (directory or .mcap)")
    parser.add_argument("--config", type=Path, default=None,
                        help="configured plant (start values, and the fields not fitted; "
                             "default: config/hydro_iso.yaml)")
    parser.add_argument("--out", type=Path, default=None, metavar="YAML",
                        help="write the identified plant (plant ros__parameters; every "
                             "command takes it as --config, tune as --plant-params)")
    parser.add_argument("--json", action="store_true", help="print one JSON object")


def arrays_from_bag(path: Path, limits: Any) -> tuple[dict[str, np.ndarray], float,
                                                       dict[str, float]]:
    """(current, stroke, load pressure, ground) on the feedback sample grid, the rate, and the
    fraction of samples at each limit.  The i-th valve command answers the i-th feedback
    sample (the delay to its application is fitted)."""
    from hydro_iso.bag.signals import load_signals
    from hydro_iso.core.identify import IdentifyError

    sig = load_signals(path)
    act, pa, pb, cmd = sig.actuator, sig.pressure_a_pa, sig.pressure_b_pa, sig.valve_current_a
    missing = [name for name, s in (("/joint_states", act), ("/actuator/pressure_a", pa),
                                    ("/actuator/pressure_b", pb), ("/valve/commands", cmd))
               if s is None or len(s) == 0]
    if missing:
        raise IdentifyError(f"{path}: the bag has no {', '.join(missing)}: identification needs "
                            "the valve current, the stroke and both chamber pressures")
    assert act is not None and pa is not None and pb is not None and cmd is not None
    stamps = act.stamp_ns
    if stamps.size < 100 or np.any(np.diff(stamps) <= 0):
        raise IdentifyError(f"{path}: /joint_states stamps are too few or not increasing")
    dt = np.diff(stamps) / 1e9
    rate = float(round(1.0 / float(np.median(dt)), 6))
    if np.max(np.abs(dt * rate - 1.0)) > 0.01:
        raise IdentifyError(f"{path}: /joint_states samples are not on a uniform grid (lost "
                            "samples?): identification needs every sample")

    def on_grid(series: Any, name: str) -> np.ndarray:
        idx = np.searchsorted(series.stamp_ns, stamps)
        idx = np.minimum(idx, series.stamp_ns.size - 1)
        if np.any(series.stamp_ns[idx] != stamps):
            raise IdentifyError(f"{path}: {name} has no sample for every /joint_states stamp")
        out: np.ndarray = series.value[idx]
        return out

    p_a, p_b = on_grid(pa, "/actuator/pressure_a"), on_grid(pb, "/actuator/pressure_b")
    n = stamps.size
    if abs(len(cmd) - n) > max(2, 0.001 * n):
        raise IdentifyError(f"{path}: {len(cmd)} valve commands for {n} feedback samples: a "
                            "lossy recording cannot be aligned (record in lockstep)")
    cur = np.zeros(n)
    m = min(n, len(cmd))
    cur[:m] = cmd.value[:m]
    g = np.interp(stamps, sig.ground.stamp_ns, sig.ground.position_m)
    y = act.position_m
    imax = limits.valve_input_limit_v * limits.valve_driver_a_per_v
    sat = {"current": float(np.mean(np.abs(cur) >= 0.999 * imax)),
           "stroke": float(np.mean(np.abs(y) >= 0.999 * limits.stroke_limit_m)),
           "pressure": float(np.mean((np.maximum(p_a, p_b) >= limits.supply_pressure_pa
                                      * (1 - 1e-6))
                                     | (np.minimum(p_a, p_b) <= limits.cavitation_pressure_pa
                                        * (1 - 1e-6))))}
    return {"current": cur, "stroke": y, "pressure": p_a - p_b, "ground": g}, rate, sat


def plant_yaml(prm: Any, header: list[str]) -> str:
    import yaml

    body = {"plant": {"ros__parameters": {k: float(v) for k, v in asdict(prm).items()}}}
    text: str = yaml.safe_dump(body, sort_keys=False)
    return "".join(f"# {line}\n" for line in header) + text


def run(args: argparse.Namespace) -> int:
    from hydro_iso.bag.errors import BagError
    from hydro_iso.config import load_settings
    from hydro_iso.core.identify import IdentifyError, identify

    try:
        s = load_settings(args.config)
        data, rate, sat = arrays_from_bag(args.bag, s.plant)
        ident = identify(data["current"], data["stroke"], data["pressure"], rate, s.plant,
                         data["ground"], saturation=sat)
    except (IdentifyError, BagError, *USER_ERRORS) as err:
        return fail("identify", err)
    out: dict[str, Any] = {"bag": str(args.bag), "rate_hz": rate, "saturated": sat,
                           **ident.to_json()}
    if args.out is not None:
        fitted = [k for k, v in ident.parameters.items() if v.fitted]
        header = [f"Identified by `hydro-iso identify {args.bag}` ({ident.lines} lines, "
                  f"{ident.band_hz[0]:.0f}-{ident.band_hz[1]:.0f} Hz, {ident.periods} periods).",
                  f"Fitted: {', '.join(fitted) or 'nothing'}; the other fields are the "
                  f"configured plant's ({args.config or 'config/hydro_iso.yaml'}).",
                  f"Mode {ident.mode_hz:.2f} Hz, damping {ident.mode_damping:.4f}; residual "
                  f"stroke {ident.residual_rms_rel['stroke']:.2e}, pressure "
                  f"{ident.residual_rms_rel['pressure']:.2e} (RMS relative)."]
        header += [f"Note: {n}" for n in ident.notes]
        try:
            args.out.parent.mkdir(parents=True, exist_ok=True)
            args.out.write_text(plant_yaml(ident.plant, header))
        except OSError as err:
            return fail("identify", err)
        out["out"] = str(args.out)
    if args.json:
        print_json(out)
        return 0
    print(f"identify {args.bag}: {ident.lines} coherent lines {ident.band_hz[0]:.0f}-"
          f"{ident.band_hz[1]:.0f} Hz over {ident.periods} periods of {ident.period_s:g} s at "
          f"{rate:g} Hz; delay {ident.delay_samples} sample(s); fit {ident.seconds:.1f} s CPU\n")
    rows = []
    for p in ident.parameters.values():
        ci = (f"{p.ci95_low:.4g} .. {p.ci95_high:.4g}" if math.isfinite(p.ci95_low) else "")
        rows.append((p.name, f"{p.value:.5g}", f"{p.configured:.5g}", ci,
                     "fitted" if p.fitted else f"kept: {p.refused}"))
    print(table(rows, ("parameter", "value", "configured", "95 % interval", "status")))
    print(f"\nmode {ident.mode_hz:.2f} Hz, damping ratio {ident.mode_damping:.4f}; K_Q/K_ce "
          f"{ident.pressure_gain_pa_per_a:.4g} Pa/A (+-{100 * ident.pressure_gain_ci95_rel:.2g} "
          f"%); residual (RMS relative) stroke {ident.residual_rms_rel['stroke']:.2e}, pressure "
          f"{ident.residual_rms_rel['pressure']:.2e}; min coherence stroke "
          f"{ident.coherence_min['stroke']:.3f}, pressure {ident.coherence_min['pressure']:.3f}")
    for n in ident.notes:
        print(f"note: {n}")
    if args.out is not None:
        print(f"\nwritten: {args.out}")
    return 0
