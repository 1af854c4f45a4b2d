"""``hydro-iso envelope``: what the actuator can cancel, over ground amplitude x frequency."""

from __future__ import annotations

import argparse
import math
from pathlib import Path
from typing import Any

import numpy as np

from hydro_iso.cli.common import (
    USER_ERRORS,
    add_model_arguments,
    fail,
    load_model,
    print_json,
    table,
)

HELP = ("current, load pressure and stroke needed to cancel a ground sine over amplitude x "
        "frequency, the isolation reached and the limit that binds (map plot)")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_model_arguments(parser, plant=False)
    parser.add_argument("--freqs", type=float, nargs=3, default=[1.0, 200.0, 60],
                        metavar=("LO", "HI", "N"), help="log grid of frequencies [Hz]")
    parser.add_argument("--amplitudes", type=float, nargs=3, default=[0.1e-6, 50e-6, 40],
                        metavar=("LO", "HI", "N"), help="log grid of amplitudes [m]")
    parser.add_argument("--plot", type=Path, default=None, metavar="PNG", help="map plot")


def _grid(lo: float, hi: float, n: float, what: str) -> np.ndarray:
    if not (0.0 < lo < hi and math.isfinite(hi) and 2 <= n <= 2000 and n == int(n)):
        raise ValueError(f"{what}: need 0 < LO < HI and 2 <= N <= 2000 (integer)")
    return np.geomspace(lo, hi, int(n))


def plot(path: Path, env: Any, title: str) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.colors import ListedColormap

    f, a = env.freq_hz, env.amplitude_m * 1e6
    code = np.array([[{"": 0, "current": 1, "pressure": 2, "stroke": 3}[b] for b in row]
                     for row in env.binding], dtype=float)
    fig, ax = plt.subplots(1, 2, figsize=(13, 5.2), constrained_layout=True)
    colors = ["#d9f0d3", "#d73027", "#4575b4", "#984ea3"]
    cmap = ListedColormap(colors)
    ax[0].pcolormesh(f, a, code, cmap=cmap, vmin=-0.5, vmax=3.5, shading="nearest")
    worst = np.max(np.stack([env.usage[k] for k in ("current", "pressure", "stroke")]), axis=0)
    cs = ax[0].contour(f, a, worst, levels=[0.5, 1.0, 2.0], colors="k",
                       linewidths=[0.6, 1.6, 0.6])
    ax[0].clabel(cs, fmt={0.5: "50 %", 1.0: "limit", 2.0: "2x"}, fontsize=8)
    for k, c in zip(("feasible", "current binds", "pressure binds", "stroke binds"), colors,
                    strict=True):
        ax[0].plot([], [], "s", color=c, label=k, markersize=10)
    ax[0].legend(loc="lower left", fontsize=8)
    ax[0].set_title("limit that binds (contours: need / limit)")
    iso = np.ma.masked_invalid(env.isolation_pct)
    mesh = ax[1].pcolormesh(f, a, iso, cmap="viridis", vmin=-100, vmax=100, shading="nearest")
    fig.colorbar(mesh, ax=ax[1], label="isolation % (linear, where no limit binds)")
    ax[1].set_title("isolation reached")
    for axis in ax:
        axis.set_xscale("log")
        axis.set_yscale("log")
        axis.set_xlabel("ground frequency [Hz]")
        axis.set_ylabel("ground amplitude [um]")
    fig.suptitle(title)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def run(args: argparse.Namespace) -> int:
    from hydro_iso.core.envelope import envelope

    try:
        model = load_model(args)
        if model.ctrl is None:
            raise ValueError("--controller none cancels nothing; give a controller")
        f = _grid(args.freqs[0], args.freqs[1], args.freqs[2], "--freqs")
        if f[-1] >= 0.5 * model.rate_hz:
            raise ValueError(f"--freqs: {f[-1]:g} Hz is not below Nyquist "
                             f"({0.5 * model.rate_hz:g} Hz)")
        a = _grid(args.amplitudes[0], args.amplitudes[1], args.amplitudes[2], "--amplitudes")
        s = model.settings
        env = envelope(s.plant, model.ctrl, s.sensor, model.rate_hz, f, a)
    except (ValueError, *USER_ERRORS) as err:
        return fail("envelope", err)
    out: dict[str, Any] = {"controller": args.controller, "rate_hz": model.rate_hz,
                           **env.to_json()}
    if args.plot is not None:
        try:
            out["plot"] = str(plot(args.plot, env, f"{args.controller} controller, "
                                   f"{model.rate_hz:g} Hz, linear loop"))
        except OSError as err:
            return fail("envelope", err)
    if args.json:
        print_json(out)
        return 0
    print(f"limits: current {env.limits['current'] * 1e3:g} mA, load pressure "
          f"{env.limits['pressure'] / 1e5:.0f} bar (the valve's blocked-port pressure at full "
          f"current), stroke {env.limits['stroke'] * 1e6:g} um\n")
    rows = []
    for fx in (1.0, 5.0, 20.0, 50.0, 100.0, 142.0, 200.0):
        j = int(np.argmin(np.abs(f - fx)))
        ok = [k for k in range(a.size) if env.binding[k][j] == ""]
        top = a[ok[-1]] if ok else math.nan
        first = next((env.binding[k][j] for k in range(a.size) if env.binding[k][j]), "-")
        rows.append((f"{f[j]:.3g}", top * 1e6, first, env.isolation_pct[0, j]))
    print(table(rows, ("freq Hz", "max amplitude um (no limit)", "binds first",
                       "isolation %")))
    if args.plot is not None:
        print(f"\nplot: {args.plot}")
    return 0
