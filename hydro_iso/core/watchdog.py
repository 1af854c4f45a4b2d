"""The plant's safety watchdog and the drop counts of the loop, without ROS or physics.

Used by the plant node and by the offline loop (:func:`hydro_iso.core.loop.simulate` with
faults), so both hold, time out and ramp the valve current the same way.

* :class:`CommandHold` (plant): latches the newest valve command at every sample instant (the
  DAC update) and holds it over the sample.  If no new command has arrived for more than
  ``timeout_periods`` sample periods, the latched current ramps linearly to zero at
  ``full_scale_a / ramp_s`` and stays there until commands resume; from there the output is
  the commands plus an offset that starts at (safe state - first command) and decays with time
  constant ``ramp_s`` / 5 (10 ms), so resumption is bumpless whatever the controller's first
  command after the gap is, while the output follows the commands' dynamics at once (a rate
  limit could not follow a 20 Hz command of 15 mA).  The first command after the start (0 A)
  and after a deactivation is approached the same way.  Labelled commands are taken newest
  first: one answering a sample older than the newest taken (a duplicate, out of order) or
  from before this run's first sample (it answers another plant process) is dropped; a late
  one that is the newest is taken.  With
  ``enabled = False`` (lifecycle state not ACTIVE) the output ramps to zero the same way and
  commands are ignored.
* :class:`Rejections`: counts of dropped messages per topic with the last reason.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

#: Watchdog defaults (the plant's ``watchdog_timeout_s`` and ``watchdog_ramp_s``), from the
#: physics (README, "Faults, bad input and safe state"; :mod:`hydro_iso.testing.hold_bound`):
#: a held full-scale current moves the stroke by at most 9 um (nonlinear plant; 12.7 um
#: linear) quasi-statically and 24 um (37 um) at the peak of a full reversal, against end
#: stops at +-100 um, and gets there within 3 ms, so no timeout could prevent it and none
#: needs to: the timeout only has to tell a dead controller from a late one (scheduler gaps
#: of 7-40 ms seen on this machine) -> 0.1 s.  The ramp spans 7 periods of the 142 Hz
#: machine mode (and 60 valve time constants), so it leaves <= 2 / (w_m T) = 4.5 % of the
#: stroke change as residual oscillation.
WATCHDOG_TIMEOUT_S = 0.1
WATCHDOG_RAMP_S = 0.05
MAX_EVENTS = 1000  # trips kept in CommandHold.events


@dataclass
class CommandHold:
    """Newest command, latched per sample, ramped to zero when commands stop.

    Args:
        period_ns: sample period [ns].
        timeout_periods: commands older than this many periods trip the watchdog (the plant
            node sets it from ``watchdog_timeout_s``: 0.1 s, i.e. 100 periods at 1 kHz; see
            the README, "Faults, bad input and safe state", for why).
        ramp_s: time to ramp a full-scale current to zero [s].
        full_scale_a: valve full-scale current [A]; commands are clamped to +-full scale.
    """

    period_ns: int
    timeout_periods: float = 100.0
    ramp_s: float = 0.05
    full_scale_a: float = 0.02
    newest_a: float = 0.0
    received_ns: int | None = None
    output_a: float = 0.0
    tripped: bool = False
    trips: int = 0
    enabled: bool = True
    clamped: int = 0
    #: stamp [ns] of the first sample of this run (labelled commands answering an earlier
    #: sample answer another plant process: dropped); None = no sample yet
    run_start_ns: int | None = None
    #: the stamp label of the newest command taken (None: none yet, or unlabelled)
    answers_ns: int | None = None
    #: steady-clock time of the latest trip and the latched current then [A]
    tripped_at_ns: int | None = None
    current_at_trip_a: float = 0.0
    #: the latest trip came this long after the last command [ns]
    trip_after_command_ns: int = 0
    #: steady-clock time the output reached zero after the latest trip (None: not yet)
    safe_at_ns: int | None = None
    #: steady-clock time of the latest resumption from the safe state (after a trip, a
    #: deactivation or at the start) and the current step it made [A]
    resumed_at_ns: int | None = None
    resume_step_a: float = 0.0
    resumptions: int = 0
    #: the latest trips (at most MAX_EVENTS): tripped_at_ns, after_command_ns, current_a,
    #: safe_at_ns, resumed_at_ns (0: not yet), resume_step_a - for the plant's log
    events: list[dict[str, float]] = field(default_factory=list)
    _last_latch_ns: int | None = None
    _offset_a: float = 0.0
    #: the output is (coming from) the safe state: the next fresh command resumes bumplessly
    _from_safe: bool = True
    #: latch time of the first sample after the newest command (it waits for an answer):
    #: commands are stale when samples have gone unanswered for the timeout, so a stall of
    #: the plant itself (no samples published) does not count against the controller
    _unanswered_since_ns: int | None = None

    def command(self, current_a: float, received_ns: int, answers_ns: int | None = None
                ) -> str:
        """A new command arrived at ``received_ns`` (steady clock), answering the sample
        stamped ``answers_ns`` (None: unlabelled).  Returns '' if it is taken (or ignored
        because the hold is disabled), else why it was dropped: it answers a sample from
        before this run, or it is not newer than the command already taken (a duplicate or
        out of order).  A late command that is the newest is taken."""
        if not self.enabled:
            return ""
        if answers_ns is not None:
            if self.run_start_ns is None or answers_ns < self.run_start_ns:
                return "answers a sample from before this plant's first sample"
            if self.answers_ns is not None and answers_ns <= self.answers_ns:
                return "not newer than the command already taken (duplicate or out of order)"
            self.answers_ns = answers_ns
        lim = self.full_scale_a
        if abs(current_a) > lim:
            self.clamped += 1
            current_a = lim if current_a > 0 else -lim
        self.newest_a = current_a
        self.received_ns = received_ns
        return ""

    def start_run(self, first_stamp_ns: int) -> None:
        """The plant's first sample is stamped ``first_stamp_ns``: labelled commands answering
        an earlier one answer another plant process (dropped)."""
        self.run_start_ns = first_stamp_ns

    def disable(self) -> None:
        """Force the safe state: ramp to zero, ignore commands until :meth:`enable`."""
        self.enabled = False
        self.received_ns = None

    def force_zero(self) -> None:
        """The sample loop stops (cleanup, shutdown): zero at once, commands ignored (without
        samples there is nothing to ramp with; a driver writes 0 A to its DAC here)."""
        self.disable()
        self.output_a = 0.0
        self._from_safe = True

    def enable(self) -> None:
        """Accept commands again (the output stays zero until the first one arrives)."""
        self.enabled = True

    def latch(self, now_ns: int) -> float:
        """The current [A] to hold over the sample starting at ``now_ns``.

        The ramp follows the steady clock (full scale per ``ramp_s``), not the sample count,
        so late or skipped samples do not slow it down."""
        last, self._last_latch_ns = self._last_latch_ns, now_ns
        elapsed_ns = self.period_ns if last is None else max(now_ns - last, 0)
        if self.received_ns is not None:
            since = self._unanswered_since_ns
            if since is None or since < self.received_ns:
                since = self._unanswered_since_ns = now_ns  # this sample awaits an answer
            stale = now_ns - since > self.timeout_periods * self.period_ns
            if not stale:
                before = self.output_a
                if self._from_safe:  # resumption: start from the safe state, never jump
                    self._from_safe = False
                    self.resumed_at_ns = now_ns
                    self.resumptions += 1
                    self._offset_a = before - self.newest_a
                self.tripped = False
                # bumpless transfer: the offset between the held output and the commands
                # decays with time constant ramp_s / 5, so the output follows the commands'
                # dynamics at once and converges in ~ramp_s
                if self._offset_a != 0.0:
                    self._offset_a *= math.exp(-elapsed_ns * 1e-9 / (0.2 * self.ramp_s))
                    if abs(self._offset_a) < 1e-6 * self.full_scale_a:
                        self._offset_a = 0.0
                # the offset decays towards a command that may sit at full scale: the sum
                # never leaves the valve's range
                lim = self.full_scale_a
                self.output_a = min(max(self.newest_a + self._offset_a, -lim), lim)
                if self.resumed_at_ns == now_ns:
                    self.resume_step_a = self.output_a - before
                    if self.events and not self.events[-1]["resumed_at_ns"]:
                        self.events[-1].update(resumed_at_ns=now_ns,
                                               resume_step_a=self.resume_step_a)
                return self.output_a
            if not self.tripped:
                self.tripped = True
                self.trips += 1
                self.tripped_at_ns = now_ns
                self.trip_after_command_ns = now_ns - self.received_ns
                self.current_at_trip_a = self.output_a
                self.safe_at_ns = None
                self.events = [*self.events[-(MAX_EVENTS - 1):], {
                    "tripped_at_ns": now_ns, "after_command_ns": self.trip_after_command_ns,
                    "current_a": self.output_a, "safe_at_ns": 0, "resumed_at_ns": 0,
                    "resume_step_a": 0.0}]
        self._from_safe = True
        step = self.full_scale_a * (elapsed_ns * 1e-9) / self.ramp_s
        out = self.output_a
        if abs(out) <= step * (1.0 + 1e-9):  # no rounding residue left to ramp away
            self.output_a = 0.0
        else:
            self.output_a = out - step if out > 0.0 else out + step
        if self.output_a == 0.0 and self.safe_at_ns is None and self.tripped_at_ns is not None:
            self.safe_at_ns = now_ns
            if self.events and self.tripped:
                self.events[-1]["safe_at_ns"] = now_ns
        return self.output_a


@dataclass
class Rejections:
    """Dropped messages: count per topic and the latest reason."""

    counts: dict[str, int] = field(default_factory=dict)
    last_reason: str = ""
    reported: int = 0

    def add(self, topic: str, reason: str) -> None:
        self.counts[topic] = self.counts.get(topic, 0) + 1
        self.last_reason = f"{topic}: {reason}"

    @property
    def total(self) -> int:
        return sum(self.counts.values())

    def new_since_report(self) -> int:
        """Rejections since the previous call (for a WARN per diagnostics period)."""
        n = self.total - self.reported
        self.reported = self.total
        return n
