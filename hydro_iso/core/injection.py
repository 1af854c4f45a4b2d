"""Faults injected into the offline loop, modelled on what the realtime nodes do.

Syntax (``hydro-iso simulate --fault KIND@T[:ARG]``, T the motion time [s] of the first
affected sample):

=================== ======== ===========================================================
kind                ARG      model
=================== ======== ===========================================================
drop-ground         samples  ARG ground samples from T never reach the controller
late-ground         samples  ARG ground samples from T are held back and arrive together,
                             ARG periods after the first (after their feedback samples)
dup-ground          samples  ARG ground samples from T arrive twice
freeze-ground       samples  the accelerometer repeats its value at T for ARG samples
                             (fresh stamps: a stuck sensor)
stall-controller    s        the controller process stops for ARG s (SIGSTOP): the plant
                             holds the last command (its watchdog ramps it to 0 A after the
                             timeout, core.watchdog); afterwards the newest QUEUE_DEPTH
                             feedback and GROUND_QUEUE_DEPTH ground samples arrive at
                             once, older ones are lost (the readers' KEEP_LAST depths)
stall-ground        s        the ground emulator stops for ARG s: the sample due at T comes
                             ARG s late with the ones in between, in a burst (its deadline
                             loop catches up to GROUND_CATCH_UP_PERIODS periods, skips
                             beyond)
start-controller    --       no controller before T (the plant holds 0 A); it starts at T
                             from scratch, the ground already moving
restart-controller  s        the controller dies at T, a new process starts ARG s later
                             (the plant holds the last command meanwhile, as above)
restart-plant       s        the plant (or its driver) dies at T: no feedback, valve at
                             0 A; a new plant starts ARG s later from rest on the moving
                             ground (a new watchdog: commands answering the old plant's
                             samples are dropped)
delay-command       samples  every command from T on reaches the plant ARG periods later
                             (ARG whole samples of loop delay beyond the one of computation,
                             to the end of the run: a realtime command that arrives after
                             the next sample instant is one; the plant holds the previous
                             command meanwhile). ``lti``'s ``extra_delay_samples``
=================== ======== ===========================================================
"""

from __future__ import annotations

from dataclasses import dataclass

from hydro_iso.core.command import GROUND_CATCH_UP_PERIODS

#: kind -> (unit of ARG, default ARG)
KINDS: dict[str, tuple[str, float]] = {
    "drop-ground": ("samples", 1.0),
    "late-ground": ("samples", 1.0),
    "dup-ground": ("samples", 1.0),
    "freeze-ground": ("samples", 100.0),
    "stall-controller": ("s", 0.05),
    "stall-ground": ("s", 0.05),
    "start-controller": ("", 0.0),
    "restart-controller": ("s", 0.0),
    "restart-plant": ("s", 1.0),
    "delay-command": ("samples", 1.0),
}


class FaultSpecError(ValueError):
    """A fault specification is invalid (one line, names the accepted syntax)."""


@dataclass(frozen=True)
class Fault:
    kind: str
    t_s: float
    arg: float

    def __str__(self) -> str:
        return f"{self.kind}@{self.t_s:g}:{self.arg:g}"


def parse_fault(text: str) -> Fault:
    """``KIND@T[:ARG]`` -> :class:`Fault`; raises :class:`FaultSpecError`."""
    syntax = f"expected KIND@T[:ARG] with KIND one of {', '.join(KINDS)}"
    kind, sep, rest = text.partition("@")
    if not sep or kind not in KINDS:
        raise FaultSpecError(f"fault {text!r}: {syntax}")
    t_text, _, arg_text = rest.partition(":")
    unit, default = KINDS[kind]
    try:
        t_s = float(t_text)
        arg = float(arg_text) if arg_text else default
    except ValueError:
        raise FaultSpecError(f"fault {text!r}: {syntax}") from None
    if not (t_s >= 0.0 and arg >= 0.0) or t_s == float("inf") or arg == float("inf"):
        raise FaultSpecError(f"fault {text!r}: T and ARG must be finite and >= 0")
    if unit == "samples" and (arg != int(arg) or arg < 1):
        raise FaultSpecError(f"fault {text!r}: ARG is a whole number of samples >= 1")
    return Fault(kind, t_s, arg)


class FaultPlan:
    """The faults as per-sample decisions on the grid of ``rate_hz`` (sample k at k / rate)."""

    def __init__(self, faults: tuple[Fault, ...] | list[Fault], rate_hz: float) -> None:
        self.faults = tuple(faults)
        self.rate_hz = rate_hz
        self._delivery: dict[int, list[int]] = {}  # ground sample -> delivery periods
        self._frozen: dict[int, int] = {}  # ground sample -> the sample whose value it repeats
        self.stalled: set[int] = set()  # periods the controller is stopped
        self.absent: set[int] = set()  # periods with no controller process
        self.controller_starts: set[int] = set()  # a new controller process at this period
        self.plant_down: set[int] = set()
        self.plant_starts: set[int] = set()
        self._command_delay: list[tuple[int, int]] = []  # (from period, extra periods)
        for f in self.faults:
            self._add(f)

    def _k(self, t_s: float) -> int:
        return round(t_s * self.rate_hz)

    def _add(self, f: Fault) -> None:
        k0 = self._k(f.t_s)
        n = round(f.arg) if KINDS[f.kind][0] == "samples" else self._k(f.arg)
        if f.kind == "drop-ground":
            for k in range(k0, k0 + n):
                self._delivery[k] = []
        elif f.kind == "late-ground":
            for k in range(k0, k0 + n):
                self._delivery[k] = [k0 + n]
        elif f.kind == "dup-ground":
            for k in range(k0, k0 + n):
                self._delivery[k] = [k, k]
        elif f.kind == "freeze-ground":
            for k in range(k0, k0 + n):
                self._frozen[k] = k0
        elif f.kind == "stall-controller":
            self.stalled.update(range(k0, k0 + n))
        elif f.kind == "stall-ground":
            self._delivery[k0] = [k0 + n]
            skipped = n - 1 > GROUND_CATCH_UP_PERIODS
            for k in range(k0 + 1, k0 + n):
                self._delivery[k] = [] if skipped else [k0 + n]
        elif f.kind == "start-controller":
            self.absent.update(range(0, k0))
            self.controller_starts.add(k0)
        elif f.kind == "restart-controller":
            self.absent.update(range(k0, k0 + n))
            self.controller_starts.add(k0 + n)
        elif f.kind == "restart-plant":
            self.plant_down.update(range(k0, k0 + n))
            self.plant_starts.add(k0 + n)
        elif f.kind == "delay-command":
            self._command_delay.append((k0, n))

    def ground_delivery(self, k: int) -> list[int]:
        """The periods at which ground sample k reaches the controller (empty: lost)."""
        return self._delivery.get(k, [k])

    def command_delay(self, k: int) -> int:
        """Extra periods a command computed in period k takes to reach the plant (0: none;
        overlapping ``delay-command`` faults add)."""
        return sum(n for k0, n in self._command_delay if k >= k0)

    def frozen_source(self, k: int) -> int:
        """The sample whose accelerometer value sample k carries (k: not frozen)."""
        return self._frozen.get(k, k)
