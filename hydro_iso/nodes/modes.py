"""Run modes shared by the loop nodes (no ROS)."""

from __future__ import annotations

from typing import Literal

from hydro_iso.core.command import sample_stamp_ns as sample_stamp_ns  # the one grid
from hydro_iso.nodes.params import NodeParameterError

Mode = Literal["realtime", "lockstep"]
MODES: tuple[Mode, ...] = ("realtime", "lockstep")


def check_mode(node_name: str, value: str) -> Mode:
    """``value`` as a :data:`Mode`; raises NodeParameterError naming the allowed values."""
    for m in MODES:
        if value == m:
            return m
    raise NodeParameterError(f"{node_name}: mode = {value!r}; allowed: realtime, lockstep")


def check_choice(node_name: str, name: str, value: str, allowed: tuple[str, ...]) -> str:
    """``value`` if it is one of ``allowed``; raises NodeParameterError otherwise."""
    if value not in allowed:
        raise NodeParameterError(
            f"{node_name}: {name} = {value!r}; allowed: {', '.join(allowed)}")
    return value


def sample_index(stamp_ns: int, rate_hz: float) -> int:
    """The sample index nearest to ``stamp_ns`` on the grid of ``rate_hz``."""
    return round(stamp_ns * rate_hz / 1e9)
