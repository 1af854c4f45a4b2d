"""Per-sample logs the nodes keep and write at exit, and their conversion to a core SimResult.

The plant logs what it applied and reported at each sample k (``t_k``, the ground it used,
the current held over ``[t_k, t_k+1]``, its output at ``t_k``, timing); the controller logs its
signal chain per feedback sample.  ``hydro-iso run`` reads both files (``.npz``) and builds the
same :class:`~hydro_iso.core.loop.SimResult` an offline run gives, so the summary is computed
by the same :func:`~hydro_iso.core.loop.summarize`.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from hydro_iso.core.arrays import FloatArray
from hydro_iso.core.loop import SimResult

PLANT_COLUMNS: tuple[str, ...] = (
    "stamp_ns", "t_s", "ground_m", "ground_velocity_m_s", "ground_accel_m_s2", "current_a",
    "stroke_m", "stroke_velocity_m_s", "force_n", "pressure_a_pa", "pressure_b_pa",
    "machine_m", "machine_velocity_m_s", "at_end_stop", "lateness_ns", "latency_ns",
)
"""Plant log columns; ``latency_ns``: receive time of the command answering sample k minus
the sample's deadline (NaN if none arrived), ``lateness_ns``: sample start - deadline."""

CONTROLLER_COLUMNS: tuple[str, ...] = (
    "stamp_ns", "command_v", "feedback_v", "output_v", "current_a", "saturated", "compute_ns",
)


class SampleLog:
    """Rows of float columns appended per sample; saved as ``.npz`` with JSON metadata."""

    def __init__(self, columns: tuple[str, ...]) -> None:
        self.columns = columns
        self._rows: list[tuple[float, ...]] = []

    def append(self, *values: float) -> None:
        self._rows.append(values)

    def __len__(self) -> int:
        return len(self._rows)

    def arrays(self) -> dict[str, FloatArray]:
        """Columns as arrays: ``stamp_ns`` int64 (exact), the others float64."""
        data = np.array(self._rows, dtype=float).reshape(-1, len(self.columns))
        out = {name: data[:, i] for i, name in enumerate(self.columns)}
        if "stamp_ns" in self.columns:
            i = self.columns.index("stamp_ns")
            out["stamp_ns"] = np.array([row[i] for row in self._rows], dtype=np.int64)
        return out

    def save(self, path: str | Path, meta: dict[str, Any],
             arrays: dict[str, FloatArray] | None = None) -> Path:
        """Write the log (or ``arrays``, its edited columns) atomically and return its path."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_name(path.name + ".tmp.npz")
        columns: dict[str, Any] = {"meta": np.array(json.dumps(meta)), **(arrays or self.arrays())}
        np.savez(tmp, **columns)
        tmp.replace(path)
        return path


def load_log(path: str | Path) -> tuple[dict[str, FloatArray], dict[str, Any]]:
    """(columns, metadata) of a log written by :meth:`SampleLog.save`."""
    with np.load(Path(path)) as f:
        meta = json.loads(str(f["meta"]))
        return {k: f[k] for k in f.files if k != "meta"}, meta


def sim_result(plant: dict[str, FloatArray], rate_hz: float,
               controller: dict[str, FloatArray] | None = None) -> SimResult:
    """A :class:`SimResult` from a plant log (and the controller log, matched by stamp).

    Controller columns missing for a sample (or without a controller log) are NaN.
    """
    n = len(plant["t_s"])
    ctrl = {k: np.full(n, np.nan) for k in ("command_v", "feedback_v", "output_v", "saturated")}
    if controller is not None and len(controller.get("stamp_ns", ())):
        index = {int(s): i for i, s in enumerate(controller["stamp_ns"])}
        rows = np.array([index.get(int(s), -1) for s in plant["stamp_ns"]])
        ok = rows >= 0
        for k in ctrl:
            ctrl[k][ok] = controller[k][rows[ok]]
    return SimResult(
        t_s=plant["t_s"], ground_m=plant["ground_m"],
        ground_velocity_m_s=plant["ground_velocity_m_s"],
        ground_accel_m_s2=plant["ground_accel_m_s2"], command_v=ctrl["command_v"],
        feedback_v=ctrl["feedback_v"], output_v=ctrl["output_v"], current_a=plant["current_a"],
        stroke_m=plant["stroke_m"], machine_m=plant["machine_m"],
        machine_velocity_m_s=plant["machine_velocity_m_s"],
        pressure_a_pa=plant["pressure_a_pa"], pressure_b_pa=plant["pressure_b_pa"],
        force_n=plant["force_n"], at_end_stop=plant["at_end_stop"],
        pid_saturated=ctrl["saturated"], rate_hz=rate_hz,
    )
