"""Which sample meets which: the loop nodes' pairing of samples and commands by stamp, without
ROS (stamps and values in, decisions out).

* :class:`PlantStepper`: the plant model, its state and the ground it was advanced to; one
  sample at a time (a non-finite step is refused, the state kept).
* :class:`StampedGround` (plant, realtime): ground samples in stamp order; the plant's sample at
  ``t`` takes the newest stamped at or before ``t``.
* :class:`LockstepPlant` (plant, lockstep): step k -> k+1 is taken once the ground sample
  stamped t_k+1 and the command answering sample k-1 (by its stamp label) are there, and (when
  paced by a recorder, :class:`RecorderPacing`) sample k+1 is at most ``window_steps`` ahead
  of the newest /clock the recorder has written.  The sequence of
  :func:`hydro_iso.core.loop.simulate`, sample for sample.
* :class:`LockstepController` (controller, lockstep): feedback samples are answered strictly in
  stamp order, each once its ground sample (same stamp) is there, and, with a machine
  accelerometer, its machine sample too.
"""

from __future__ import annotations

import math
import threading
import time
from collections import deque
from collections.abc import Callable, Iterator
from typing import Literal, NamedTuple

from hydro_iso.core.command import sample_stamp_ns
from hydro_iso.core.plant import GROUND_AT_REST, GroundSample, Plant, PlantOutput, PlantState


class PlantStepper:
    """The plant model and its state at sample ``k`` (-1: not started)."""

    def __init__(self, plant: Plant) -> None:
        self.plant = plant
        self.k = -1
        self.state: PlantState | None = None
        self.ground = GROUND_AT_REST  # the ground at t_k
        self.output: PlantOutput | None = None

    def start(self, k: int, ground: GroundSample) -> PlantOutput:
        """Sample ``k`` is the first: at rest on ``ground``."""
        self.state = self.plant.initial_state(ground)
        self.k, self.ground = k, ground
        self.output = self.plant.output(self.state)
        return self.output

    def advance(self, k: int, current_a: float, ground: GroundSample) -> bool:
        """From the current sample to sample ``k`` with ``current_a`` held and the ground
        ``ground`` at t_k.  False: the model gave a non-finite state, which is discarded (the
        sample counter and the ground still move on)."""
        assert self.state is not None, "start() first"
        new = self.plant.step(self.state, current_a, self.ground, ground)
        finite = all(map(math.isfinite, new))
        if finite:
            self.state = new
        self.k, self.ground = k, ground
        self.output = self.plant.output(self.state)
        return finite


class StampedGround:
    """Realtime ground samples by stamp (thread-safe: the executor pushes, the deadline thread
    reads).  Stamps must increase; :meth:`at` takes the newest at or before a stamp."""

    def __init__(self, depth: int = 32) -> None:
        self._recent: deque[tuple[int, GroundSample]] = deque(maxlen=depth)
        self._lock = threading.Lock()
        self.newest: GroundSample | None = None
        self.newest_stamp_ns: int | None = None

    def push(self, stamp_ns: int, ground: GroundSample) -> str:
        """Returns why the sample is dropped ('' = taken)."""
        if self.newest_stamp_ns is not None and stamp_ns <= self.newest_stamp_ns:
            return "stamp not after the previous sample (repeated or old)"
        self.newest_stamp_ns = stamp_ns
        with self._lock:
            self._recent.append((stamp_ns, ground))
        self.newest = ground
        return ""

    def at(self, stamp_ns: int) -> tuple[GroundSample | None, bool]:
        """(the newest sample stamped at or before ``stamp_ns`` or None, whether its stamp is
        ``stamp_ns`` itself)."""
        with self._lock:
            recent = tuple(self._recent)
        for stamp, g in reversed(recent):
            if stamp <= stamp_ns:
                return g, stamp == stamp_ns
        return None, False


class Started(NamedTuple):
    """Lockstep: sample 0 is there (report it)."""

    output: PlantOutput


class Stepped(NamedTuple):
    """Lockstep: the plant went from sample ``k`` (ground ``ground`` at t_k, output ``before``)
    to k + 1 with ``current_a`` held over the period (``finite``: see
    :meth:`PlantStepper.advance`)."""

    k: int
    ground: GroundSample
    current_a: float
    before: PlantOutput
    finite: bool


Wait = Literal["ground", "command", "recorder"]


class RecorderPacing:
    """Lockstep flow control with a recorder: paced while its progress is published
    (:meth:`matched`), until it makes no progress for ``stall_s`` while the steps wait for it
    (then unpaced for good: it may lose messages, the run goes on).  ``clock``: seconds."""

    def __init__(self, stall_s: float = 5.0,
                 clock: Callable[[], float] = time.monotonic) -> None:
        self.stall_s = stall_s
        self.clock = clock
        self.present = False  # a progress publisher is matched
        self.stalled = False
        self.waiting_since: float | None = None
        self.wait_s = 0.0  # time the steps waited for the recorder (a figure)

    @property
    def active(self) -> bool:
        return self.present and not self.stalled

    def matched(self, present: bool) -> bool:
        """Whether a progress publisher is matched; True if that changed."""
        if present == self.present:
            return False
        self.present, self.waiting_since = present, None
        return True

    def wait(self) -> None:
        """The next step waits for the recorder."""
        if self.waiting_since is None:
            self.waiting_since = self.clock()

    def progressed(self) -> None:
        if self.waiting_since is not None:
            self.wait_s += self.clock() - self.waiting_since
            self.waiting_since = None

    def check_stall(self) -> bool:
        """True once: the recorder has made no progress for ``stall_s`` while waited for."""
        since = self.waiting_since
        if since is None or self.stalled or self.clock() - since <= self.stall_s:
            return False
        self.stalled = True
        return True


class LockstepPlant:
    """The plant's lockstep sequence (module docstring).  ``ground_input=False``: the ground is
    at rest, no ground samples are awaited."""

    def __init__(self, plant: Plant, rate_hz: float, ground_input: bool = True,
                 window_steps: int = 50, pacing: RecorderPacing | None = None) -> None:
        self.stepper = PlantStepper(plant)
        self.rate_hz = rate_hz
        self.period_ns = round(1e9 / rate_hz)
        self.ground_input = ground_input
        self.window_steps = window_steps
        self._ground: dict[int, GroundSample] = {}
        self._commands: dict[int, float] = {}
        self.recorded_ns = -self.period_ns  # newest /clock the recorder has written
        self.pacing = pacing or RecorderPacing()

    @property
    def k(self) -> int:
        """The sample the plant is at (-1: not started)."""
        return self.stepper.k

    def ground(self, stamp_ns: int, ground: GroundSample) -> None:
        if self.ground_input:
            self._ground[stamp_ns] = ground

    def command(self, answers_ns: int, current_a: float) -> None:
        """The command answering the sample stamped ``answers_ns``."""
        self._commands[answers_ns] = current_a

    def recorded(self, stamp_ns: int) -> None:
        """The recorder has written the /clock of ``stamp_ns``."""
        self.recorded_ns = stamp_ns
        self.pacing.progressed()

    def _ground_at(self, k: int) -> GroundSample | None:
        if not self.ground_input:
            return GROUND_AT_REST
        return self._ground.get(sample_stamp_ns(k, self.rate_hz))

    def advance(self) -> Started | Stepped | Wait:
        """Take the next step if its inputs are there, else say what it waits for."""
        st = self.stepper
        if st.k < 0:
            g0 = self._ground_at(0)
            if g0 is None:
                return "ground"
            return Started(st.start(0, g0))
        k = st.k
        if self.pacing.active and (sample_stamp_ns(k + 1, self.rate_hz) - self.recorded_ns
                                   > self.window_steps * self.period_ns):
            self.pacing.wait()
            return "recorder"
        g1 = self._ground_at(k + 1)
        if g1 is None:
            return "ground"
        if k >= 1:
            current = self._commands.pop(sample_stamp_ns(k - 1, self.rate_hz), None)
            if current is None:
                return "command"
        else:
            current = 0.0
        before, g0 = st.output, st.ground
        assert before is not None
        finite = st.advance(k + 1, current, g1)
        self._ground.pop(sample_stamp_ns(k, self.rate_hz), None)
        return Stepped(k, g0, current, before, finite)


class LockstepController:
    """The controller's lockstep order: feedback samples in stamp order, each with the ground
    sample of its stamp (and with ``machine``, the machine accelerometer's sample of its stamp).
    A feedback sample not after the newest answered one is dropped."""

    def __init__(self, machine: bool = False) -> None:
        self._ground: dict[int, float] = {}
        self._feedback: dict[int, float] = {}
        self._machine: dict[int, float] | None = {} if machine else None
        self.answered_ns: int | None = None

    def ground(self, stamp_ns: int, accel_m_s2: float) -> None:
        self._ground[stamp_ns] = accel_m_s2

    def machine(self, stamp_ns: int, accel_m_s2: float) -> None:
        """The machine acceleration measured at the feedback sample ``stamp_ns`` (ignored
        without ``machine``)."""
        if self._machine is not None:
            self._machine[stamp_ns] = accel_m_s2

    def feedback(self, stamp_ns: int, stroke_m: float) -> bool:
        """False: dropped (not after the newest answered sample)."""
        if self.answered_ns is not None and stamp_ns <= self.answered_ns:
            return False
        self._feedback[stamp_ns] = stroke_m
        return True

    def ready(self) -> Iterator[tuple[int, float, float, float | None]]:
        """(stamp, ground acceleration, stroke, machine acceleration or None without
        ``machine``) of each feedback sample that can be answered now, in stamp order; older
        ground and machine samples than an answered one are dropped."""
        machine = self._machine
        while self._feedback:
            stamp = min(self._feedback)
            if stamp not in self._ground or (machine is not None and stamp not in machine):
                return
            accel = self._ground.pop(stamp)
            macc = None if machine is None else machine.pop(stamp)
            stroke = self._feedback.pop(stamp)
            self.answered_ns = stamp
            for buf in (self._ground, machine or {}):
                for old in [s for s in buf if s < stamp]:
                    del buf[old]
            yield stamp, accel, stroke, macc
