"""The controller's command path and its supervision, without ROS.

One object, :class:`SupervisedController`, owns everything the controller node and the offline
loop (:func:`hydro_iso.core.loop.simulate`) do between a ground sample, a feedback sample and
the valve current: the command generator, the PID, and the fault state machine (lost, late,
duplicated, out-of-order, frozen ground samples; lost and resumed feedback; a command that left
its physical range).  Nobody else mutates its internals; the node passes messages in and
publishes what comes out, so ``simulate`` reproduces every fault behaviour of the node.

Command generator (:class:`StartupHighpass`): x'' + 2 zeta w x' + w^2 x = a, u_c = -K_tp x,
integrated on the samples' own stamps (trapezoidal rule = Tustin).  Its corner w relaxes after
every (re)start from ``restart_highpass_hz`` to ``highpass_hz``:

    w(tau) = c / (tau + tau0),   tau0 = c / w0,   until w = w_h at tau = restart_relax_s,

(c = restart_relax_s / (1/w_h - 1/w0)).  Started from rest while the ground already moves, the
estimate carries the unknown initial velocity v0 as a homogeneous solution; with a fixed 0.1 Hz
corner that is a drift of peak ~v0 / (e w_h) = 0.59 s * v0 (case 2: 1.26 mm/s -> 0.74 mm = 5.9 V,
the runaway the reviewer saw).  Under w(tau) = c/(tau + tau0) the homogeneous equation is an
Euler-Cauchy equation with the closed-form solution x = s^alpha (A cos(beta ln s) +
B sin(beta ln s)), s = tau + tau0, alpha = -(2 zeta c - 1)/2: the error starts at ~v0 / w0 and
decays as a power of time (see :func:`homogeneous_response`; the numbers for the defaults are in
docs/faults.md, "Offline fault injection", and the tests).

Ground samples (stamp [ns], acceleration [m/s^2]) are buffered until a feedback sample needs
the command at its stamp, then integrated in stamp order.  A repeated stamp is a duplicate, one
at or before the newest integrated stamp is out of order (both dropped and counted); a gap of up
to ``gap_fill_samples`` lost samples is filled by linear interpolation of the acceleration (the
trapezoidal rule across the gap); a longer gap restarts the generator from rest (bumpless: the
old command's residual fades out over ``ground_fade_s``).  A feedback sample whose ground sample
has not arrived yet (late) gets the command predicted from the state (x + v dt + a dt^2 / 2) up to
``gap_fill_samples + 1`` periods; after that the command fades to 0 V (the ground is unknown) and
the sensor is reported silent after ``ground_timeout_periods``.  Identical values for
``ground_frozen_samples`` samples: frozen, the generator is not fed and the command fades to 0 V;
it restarts from rest when the values change.

Range: |u_c| > K_tp * stroke_limit_m (more stroke than the actuator has) or the PID output at
its limit for longer than ``pinned_limit_s`` is a command that left its physical range: WARN and
a bumpless restart of the generator.

Feedback: lost when none has arrived for ``feedback_timeout_periods`` (the PID is reset and
nothing is commanded); when it resumes, or after a jump of the stamps, the PID restarts from rest
and the command ramps in from 0 V over ``ground_fade_s`` (no wind-up, no slam).  A feedback
sample older than the timeout when it arrives is not answered.
"""

from __future__ import annotations

import bisect
import math
from dataclasses import dataclass, field

from hydro_iso.core.control import PID
from hydro_iso.core.damping import MachineDamping
from hydro_iso.core.damping import enabled as damping_enabled
from hydro_iso.core.params import ControllerParams, PlantParams, SensorParams, with_changes

#: depth of the realtime sample queues (= hydro_iso.nodes.qos.SAMPLE_DEPTH; a test keeps them
#: equal): after a stall of the controller only this many feedback samples are left
QUEUE_DEPTH = 10
#: the controller's /ground/imu reader keeps this many samples (250 ms at 1 kHz): after a stall
#: of the controller the ground samples are all there and nothing needs a restart
GROUND_QUEUE_DEPTH = 250
#: after a stall the ground emulator publishes a backlog of up to this many samples at once,
#: beyond it skips ahead (its deadline loop's ``max_behind``).  It was 20 (the loop's default):
#: on a busy machine 21-58 ms stalls then skipped samples in 3 of 10 runs, and each skip
#: restarted the command generator (4 s to relax).  50 = the controller's default
#: ``ground_timeout_periods``: a backlog the controller would not call silent anyway.  Catching
#: up further was tried: on a loaded machine the emulator then stayed 100-250 ms behind for
#: good (stale samples, isolation 2-7 %).
GROUND_CATCH_UP_PERIODS = 50


def sample_stamp_ns(k: int, rate_hz: float) -> int:
    """Stamp [ns] of sample ``k`` on the grid ``t_k = k / rate_hz`` (same as the nodes')."""
    return round(k * 1e9 / rate_hz)


def homogeneous_response(tau_s: float, v0_m_s: float, w0_rad_s: float, c: float,
                         zeta: float) -> float:
    """Closed form: x(tau) of x'' + 2 zeta w x' + w^2 x = 0 with w = c / (tau + c / w0),
    x(0) = 0, x'(0) = v0 (Euler-Cauchy; complex exponents, i.e. 4 c^2 > (2 zeta c - 1)^2)."""
    s0 = c / w0_rad_s
    s = tau_s + s0
    alpha = -(2.0 * zeta * c - 1.0) / 2.0
    disc = 4.0 * c * c - (2.0 * zeta * c - 1.0) ** 2
    if disc <= 0.0:
        raise ValueError("real exponents: use a larger c")
    beta = math.sqrt(disc) / 2.0
    return float(v0_m_s * s0 / beta * (s / s0) ** alpha * math.sin(beta * math.log(s / s0)))


class StartupHighpass:
    """Double integrator with a relaxing high-pass corner (module docstring), on stamps.

    State: displacement estimate ``x_m``, velocity ``v_m_s``, the last input ``a_prev`` and the
    time ``tau_s`` since the last restart.
    """

    def __init__(self, sensor: SensorParams) -> None:
        self.w_h = 2.0 * math.pi * sensor.highpass_hz
        self.zeta = sensor.highpass_damping
        f0, relax = sensor.restart_highpass_hz, sensor.restart_relax_s
        self.relax_s = relax if (f0 > sensor.highpass_hz and relax > 0.0) else 0.0
        self.w0 = 2.0 * math.pi * f0 if self.relax_s > 0.0 else self.w_h
        self.c = (self.relax_s / (1.0 / self.w_h - 1.0 / self.w0) if self.relax_s > 0.0
                  else math.inf)
        self.tau0 = self.c / self.w0 if self.relax_s > 0.0 else 0.0
        self.x_m = 0.0
        self.v_m_s = 0.0
        self.a_prev = 0.0
        self.tau_s = 0.0
        self.started = False

    def corner_rad_s(self, tau_s: float) -> float:
        """The high-pass corner w [rad/s] ``tau_s`` after the last restart."""
        if tau_s >= self.relax_s:
            return self.w_h
        return self.c / (tau_s + self.tau0)

    def restart(self, x_m: float = 0.0, v_m_s: float = 0.0) -> None:
        """From rest (or the given state): the next sample starts the integration and the
        corner schedule."""
        self.x_m, self.v_m_s, self.tau_s = x_m, v_m_s, 0.0
        self.started = False

    def first(self, a_m_s2: float) -> float:
        """The first sample after a restart: state kept, the schedule starts here."""
        self.a_prev = a_m_s2
        self.started = True
        return self.x_m

    def step(self, a_m_s2: float, dt_s: float) -> float:
        """Advance by ``dt_s`` to the sample ``a_m_s2`` (trapezoidal rule, the input linear
        over the step); returns the displacement estimate [m]."""
        h = 0.5 * dt_s
        z = self.zeta
        w0 = self.corner_rad_s(self.tau_s)
        self.tau_s += dt_s
        w1 = self.corner_rad_s(self.tau_s)
        x, v = self.x_m, self.v_m_s
        rx = x + h * v
        rv = v + h * (self.a_prev + a_m_s2 - w0 * w0 * x - 2.0 * z * w0 * v)
        d11 = 1.0 + 2.0 * z * w1 * h
        hw2 = h * w1 * w1
        det = d11 + h * hw2
        self.x_m = (d11 * rx + h * rv) / det
        self.v_m_s = (rv - hw2 * rx) / det
        self.a_prev = a_m_s2
        return self.x_m

    def predict(self, dt_s: float) -> float:
        """The displacement estimate ``dt_s`` after the last sample (no state change)."""
        return self.x_m + dt_s * (self.v_m_s + 0.5 * dt_s * self.a_prev)


@dataclass
class Fade:
    """A residual that ramps linearly to zero over ``duration_s`` (sample by sample)."""

    dt_s: float
    duration_s: float = 0.1
    value: float = 0.0
    _step: float = 0.0

    def start(self, value: float) -> None:
        self.value = value
        self._step = abs(value) * self.dt_s / self.duration_s

    def next(self) -> float:
        """The residual for this sample (then one step closer to zero)."""
        out = v = self.value
        self.value = max(v - self._step, 0.0) if v > 0.0 else min(v + self._step, 0.0)
        return out


@dataclass
class FeedbackSupervisor:
    """Is feedback arriving, and does the next sample follow the last one?

    Args:
        period_ns: feedback sample period [ns].
        timeout_periods: no feedback for this many periods = lost; a stamp more than this many
            periods after the previous one = a gap.
    """

    period_ns: int
    timeout_periods: float = 50.0
    last_arrival_ns: int | None = None
    last_stamp_ns: int | None = None
    lost: bool = False
    losses: int = 0
    gaps: int = 0

    @property
    def timeout_ns(self) -> float:
        return self.timeout_periods * self.period_ns

    def check(self, now_ns: int) -> bool:
        """True exactly when feedback has just been found lost."""
        if self.lost or self.last_arrival_ns is None:
            return False
        if now_ns - self.last_arrival_ns > self.timeout_ns:
            self.lost = True
            self.losses += 1
            return True
        return False

    def arrived(self, stamp_ns: int, now_ns: int) -> bool:
        """A feedback sample; True if the controller must re-initialise before using it."""
        gap = self.lost or (self.last_stamp_ns is not None
                            and stamp_ns - self.last_stamp_ns > self.timeout_ns)
        self.gaps += gap
        self.lost = False
        self.last_arrival_ns, self.last_stamp_ns = now_ns, stamp_ns
        return gap


@dataclass(frozen=True)
class Supervision:
    """Fault thresholds of the controller (the node's parameters of the same names)."""

    feedback_timeout_periods: float = 50.0
    ground_timeout_periods: float = 50.0
    ground_frozen_samples: int = 20
    ground_fade_s: float = 0.1


@dataclass
class Counts:
    """What the command path met (all since start)."""

    ground_samples: int = 0
    duplicates: int = 0
    out_of_order: int = 0
    lost: int = 0  # ground samples never received (stamp gaps)
    filled: int = 0  # of those, interpolated
    late: int = 0  # feedback samples whose ground sample was not there: command predicted
    held: int = 0  # feedback samples with no ground beyond the prediction horizon (faded)
    restarts: int = 0  # command generator restarted from rest
    range_restarts: int = 0  # of those, because the command left its physical range
    reinitialisations: int = 0  # PID and command re-initialised after a feedback gap
    stale_feedback: int = 0  # feedback samples too old to answer
    reasons: dict[str, int] = field(default_factory=dict)

    def restart(self, reason: str) -> None:
        self.restarts += 1
        self.reasons[reason] = self.reasons.get(reason, 0) + 1


class CommandPath:
    """Ground samples -> command u_c [V] at feedback stamps (see the module docstring)."""

    def __init__(self, sensor: SensorParams, plant: PlantParams, control_period_s: float,
                 supervision: Supervision, counts: Counts, events: list[tuple[str, str]]
                 ) -> None:
        self.gen = StartupHighpass(sensor)
        self.gain = -plant.transducer_v_per_m
        self.range_v = plant.transducer_v_per_m * plant.stroke_limit_m
        #: a restart for a command out of range keeps at most this much of it (fading out)
        self.residual_limit_v = self.range_v
        self.period_ns = round(1e9 / sensor.accel_rate_hz)
        self.fill = int(sensor.gap_fill_samples)
        self.horizon_ns = (self.fill + 1) * self.period_ns
        self.sup = supervision
        self.counts = counts
        self.events = events
        self.fade = Fade(control_period_s, supervision.ground_fade_s)
        self._stamps: list[int] = []  # pending (not yet integrated) samples, sorted
        self._values: list[float] = []
        self.last_stamp_ns: int | None = None  # newest integrated sample
        self.newest_ns: int | None = None  # newest sample received
        self._last_value: float | None = None
        self._same = 0
        self.fault = ""  # '' | 'silent' | 'frozen'
        self.faults = 0
        self._unknown = False  # beyond the prediction horizon: the command is faded out
        #: the generator's output is ramped in, 0 -> 1 over restart_ramp_s, after every
        #: (re)start and resumption: its start-up transient never meets a full-gain loop
        self.ramp_gain = 0.0
        self._ramp_step = (control_period_s / sensor.restart_ramp_s
                           if sensor.restart_ramp_s > 0.0 else 1.0)
        self.generator_v = 0.0
        self.command_v = 0.0

    # -- input --------------------------------------------------------------------------------

    def push(self, stamp_ns: int, accel_m_s2: float) -> str:
        """A ground sample (finite; the caller checks values).  Returns why it was dropped
        ('' = accepted)."""
        c = self.counts
        last = self.last_stamp_ns
        stamps = self._stamps
        if (not stamps or stamp_ns > stamps[-1]) and (last is None or stamp_ns > last):
            i = len(stamps)  # the usual case: the newest sample, in order
        else:
            i = bisect.bisect_left(stamps, stamp_ns)
        if (i < len(stamps) and stamps[i] == stamp_ns) or stamp_ns == last:
            c.duplicates += 1
            return "duplicate stamp"
        if last is not None and stamp_ns < last:
            c.out_of_order += 1
            return "stamp before the newest sample used (out of order)"
        c.ground_samples += 1
        self._stamps.insert(i, stamp_ns)
        self._values.insert(i, accel_m_s2)
        if self.newest_ns is None or stamp_ns > self.newest_ns:
            self.newest_ns = stamp_ns
            # exact zeros do not count: they integrate to nothing (and an emulated ground at
            # rest publishes them)
            self._same = (self._same + 1 if accel_m_s2 == self._last_value and accel_m_s2 != 0.0
                          else 0)
            self._last_value = accel_m_s2
        return ""

    @property
    def pending(self) -> int:
        """Ground samples received, not yet integrated."""
        return len(self._stamps)

    def flush(self, up_to_ns: int | None = None) -> None:
        """Integrate the pending samples stamped at or before ``up_to_ns`` (all: None)."""
        stamps, values = self._stamps, self._values
        if not stamps or (up_to_ns is not None and stamps[0] > up_to_ns):
            return
        if len(stamps) == 1:  # the usual case: one sample per feedback sample
            self._integrate(stamps[0], values[0])
            stamps.clear()
            values.clear()
            return
        n = len(stamps) if up_to_ns is None else bisect.bisect_right(stamps, up_to_ns)
        for s, a in zip(stamps[:n], values[:n], strict=True):
            self._integrate(s, a)
        del stamps[:n], values[:n]

    def _integrate(self, stamp_ns: int, a: float) -> None:
        gen, last = self.gen, self.last_stamp_ns
        self.last_stamp_ns = stamp_ns
        if self.fault == "frozen":
            return  # not fed; restarted when the values change
        if last is None or not gen.started:
            gen.first(a)
            return
        n = max(1, round((stamp_ns - last) / self.period_ns))
        dt = (stamp_ns - last) * 1e-9
        if n == 1:
            gen.step(a, dt)
            return
        self.counts.lost += n - 1
        if n - 1 <= self.fill:
            self.counts.filled += n - 1
            a0, h = gen.a_prev, dt / n
            for j in range(1, n + 1):
                gen.step(a0 + (a - a0) * j / n, h)
            return
        self.restart(f"{n - 1} ground samples lost")
        gen.first(a)

    def restart(self, reason: str, level: str = "warn", limit_v: float = math.inf) -> None:
        """The generator from rest, bumpless: the present command's residual (at most
        ``limit_v`` in magnitude) fades out."""
        self.fade.start(max(-limit_v, min(limit_v, self.command_v)))
        self.gen.restart()
        self.generator_v = 0.0
        self.ramp_gain = 0.0
        self.counts.restart(reason)
        self.events.append((level, f"command generator restarted: {reason}"))

    def ramp_in(self) -> None:
        """The next command is 0 V; it ramps in to the generator's over
        ``restart_ramp_s``."""
        self.command_v = 0.0
        self.fade.start(0.0)
        self.ramp_gain = 0.0

    # -- output -------------------------------------------------------------------------------

    def _ground_fault(self, stamp_ns: int) -> str:
        newest = self.newest_ns
        if newest is None:
            return ""  # never had a sample: nothing to compensate yet
        if stamp_ns - newest > self.sup.ground_timeout_periods * self.period_ns:
            return "silent"
        frozen = self.sup.ground_frozen_samples
        if frozen > 0 and self._same >= frozen:
            return "frozen"
        return ""

    def command(self, stamp_ns: int) -> float:
        """u_c [V] for the feedback sample stamped ``stamp_ns``."""
        fault = self._ground_fault(stamp_ns)
        if fault != self.fault:
            if fault and not self.fault:
                self.faults += 1
                self.events.append(("warn", f"ground sensor {fault}: command ramps to 0 V"))
            if self.fault == "frozen" and not fault:
                self.fault = fault
                self.restart("ground sensor values change again", "info")
            elif not fault:
                self.events.append(("info", "ground sensor back"))
            self.fault = fault
        self.flush(stamp_ns)
        gen, last = self.gen, self.last_stamp_ns
        if self.fault == "frozen" or last is None:
            x = None
        elif stamp_ns <= last:
            x = gen.x_m if stamp_ns == last else gen.predict((stamp_ns - last) * 1e-9)
        elif stamp_ns - last <= self.horizon_ns:
            self.counts.late += stamp_ns - last >= self.period_ns
            x = gen.predict((stamp_ns - last) * 1e-9)
        else:
            self.counts.held += 1
            x = None
        if x is None:  # the ground is unknown: what is left of the command fades out
            if not self._unknown:
                self._unknown = True
                self.fade.start(self.command_v)
            self.command_v = self.fade.next()
            return self.command_v
        u = self.gain * x
        if self._unknown:  # known again: from the faded value to the generator's, bumpless
            self._unknown = False
            self.fade.start(self.command_v - u * min(1.0, self.ramp_gain))
        if abs(u) > self.range_v:
            self.counts.range_restarts += 1
            self.command_v = u + self.fade.value
            self.restart(f"|u_c| = {abs(u):.3g} V implies more stroke than the "
                         f"{self.range_v:.3g} V stroke limit", limit_v=self.residual_limit_v)
            u = 0.0
        self.generator_v = u
        r = self.ramp_gain
        if r < 1.0:
            u *= r
            self.ramp_gain = min(1.0, r + self._ramp_step)
        self.command_v = u + self.fade.next()
        return self.command_v


class SupervisedController:
    """The controller: command path + PID + feedback supervision (module docstring).

    ``ctrl=None``: passive, 0 A.  Call :meth:`ground` per ground sample, :meth:`feedback` per
    feedback sample (returns the valve current [A] or None: not answered), :meth:`check`
    periodically (feedback lost?).  ``now_ns`` is on the stamps' clock.  Messages for the log
    collect in :attr:`events` as (level, text); the caller drains them.
    """

    def __init__(self, plant: PlantParams, ctrl: ControllerParams | None, sensor: SensorParams,
                 supervision: Supervision | None = None) -> None:
        self.plant = plant
        self.sup = supervision or Supervision()
        period_s = 1.0 / (ctrl.control_rate_hz if ctrl is not None else sensor.accel_rate_hz)
        self.period_ns = round(1e9 * period_s)
        self.counts = Counts()
        self.events: list[tuple[str, str]] = []
        self.path = CommandPath(sensor, plant, period_s, self.sup, self.counts, self.events)
        self.pid = PID(ctrl, period_s) if ctrl is not None else None
        # active damping (core.damping): fed by feedback(..., machine_accel_m_s2)
        self.damping = (MachineDamping(ctrl, period_s)
                        if ctrl is not None and damping_enabled(ctrl) else None)
        self.feedback_sup = FeedbackSupervisor(self.period_ns, self.sup.feedback_timeout_periods)
        self.pinned_limit_s = ctrl.pinned_limit_s if ctrl is not None else math.inf
        if ctrl is not None and ctrl.feedforward_gain > 0.0:
            # the largest command the feedforward passes without saturating the output
            self.path.residual_limit_v = min(self.path.range_v,
                                             ctrl.output_limit_v / ctrl.feedforward_gain)
        self._pinned = 0
        self.command_v = 0.0
        self.feedback_v = 0.0
        self.output_v = 0.0
        self.saturated = False

    def set_params(self, ctrl: ControllerParams) -> None:
        """Live gain change (bumpless, :meth:`PID.set_params`)."""
        if self.pid is not None:
            self.pid.set_params(ctrl)
            self.pinned_limit_s = ctrl.pinned_limit_s
        if self.damping is not None:
            self.damping.set_params(ctrl)

    def ground(self, stamp_ns: int, accel_m_s2: float) -> str:
        """A ground sample [ns, m/s^2]; returns why it was dropped ('' = accepted)."""
        why = self.path.push(stamp_ns, accel_m_s2)
        if self.feedback_sup.lost or self.path.pending > QUEUE_DEPTH * 100:
            self.path.flush()  # no feedback to wait for: keep the generator current
        return why

    def check(self, now_ns: int) -> bool:
        """Feedback lost just now?  Then the PID is reset (no wind-up while nothing answers)."""
        if self.feedback_sup.check(now_ns):
            if self.pid is not None:
                self.pid.reset()
            self.path.flush()
            self.events.append(("error", "no feedback on /joint_states: PID reset, no "
                                         "commands"))
            return True
        return False

    def feedback(self, stamp_ns: int, stroke_m: float, now_ns: int,
                 machine_accel_m_s2: float | None = None) -> float | None:
        """The valve current [A] answering the feedback sample ``stamp_ns`` (None: too old to
        answer: the next fresh sample re-initialises).  With active damping,
        ``machine_accel_m_s2`` is the machine acceleration of the same sample (None: none
        there, the damping adds nothing this sample)."""
        fs = self.feedback_sup
        if now_ns - stamp_ns > fs.timeout_ns:
            self.counts.stale_feedback += 1
            if not fs.lost:
                fs.lost = True
                fs.losses += 1
            return None
        if fs.arrived(stamp_ns, now_ns):
            self._reinitialise()
        path = self.path
        self.command_v = path.command(stamp_ns)
        self.feedback_v = self.plant.transducer_v_per_m * stroke_m
        pid = self.pid
        if pid is None:
            self.output_v = 0.0
            self.saturated = False
        else:
            self.output_v = pid.update(self.command_v, self.feedback_v)
            self.saturated = pid.saturated
            if self.damping is not None and machine_accel_m_s2 is not None:
                lim = pid.params.output_limit_v
                self.output_v = min(max(self.output_v - self.damping.update(machine_accel_m_s2),
                                        -lim), lim)
            # (not while a restart's residual still fades: one restart at a time)
            self._pinned = self._pinned + 1 if self.saturated and path.fade.value == 0.0 else 0
            if self._pinned * self.period_ns * 1e-9 > self.pinned_limit_s:
                self._pinned = 0
                self.counts.range_restarts += 1
                path.restart(f"controller output at its limit for more than "
                             f"{self.pinned_limit_s:g} s", limit_v=path.residual_limit_v)
        return self.plant.valve_driver_a_per_v * self.output_v

    def _reinitialise(self) -> None:
        """Feedback resumed after a gap: the PID from rest, the command ramps in from 0 V (the
        valve is at its safe state by now; a restarted plant or driver is not slammed)."""
        if self.pid is not None:
            self.pid.reset()
        if self.damping is not None:
            self.damping.reset()
        self.path.ramp_in()
        self._pinned = 0
        self.counts.reinitialisations += 1
        self.events.append(("warn", "feedback resumed after a gap: PID from rest, command "
                                    "ramps in from 0 V"))

    def drain_events(self) -> list[tuple[str, str]]:
        out = list(self.events)
        self.events.clear()
        return out


class ControllerStep:
    """The controller of the fault-free loop, one ground and one feedback sample per step
    (sample k stamped k / rate): a :class:`SupervisedController` fed in lockstep order.

    The accelerometer model runs where the sensor is (the ground emulator); this step takes the
    measured acceleration.
    """

    def __init__(self, plant: PlantParams, ctrl: ControllerParams | None, sensor: SensorParams,
                 dt_s: float) -> None:
        self.rate_hz = 1.0 / dt_s
        self.core = SupervisedController(plant, ctrl,
                                         with_changes(sensor, accel_rate_hz=self.rate_hz))
        self.k = 0

    @property
    def pid(self) -> PID | None:
        return self.core.pid

    @property
    def command_v(self) -> float:
        return self.core.command_v

    @property
    def feedback_v(self) -> float:
        return self.core.feedback_v

    @property
    def output_v(self) -> float:
        return self.core.output_v

    def update(self, measured_accel_m_s2: float, stroke_m: float,
               machine_accel_m_s2: float | None = None) -> float:
        """Returns the valve current [A] to apply from the next sample on (the measured machine
        acceleration is used with active damping)."""
        stamp = sample_stamp_ns(self.k, self.rate_hz)
        self.k += 1
        self.core.ground(stamp, measured_accel_m_s2)
        current = self.core.feedback(stamp, stroke_m, stamp, machine_accel_m_s2)
        return 0.0 if current is None else current
