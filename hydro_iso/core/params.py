"""The one parameter schema: every parameter of every node, declared once.

Each field of the frozen dataclasses below carries a :class:`Spec` (type, unit, description,
valid range or choices, read-only flag).  The physical and controller groups
(:class:`PlantParams`, :class:`ControllerParams`, :class:`SensorParams`, :class:`LoopParams`) are
what the core computes with; the node groups (:class:`PlantNodeParams`,
:class:`ControllerNodeParams`, :class:`GroundNodeParams`, :class:`ProcessParams`) hold the loop
nodes' own settings (modes, logs, watchdog and supervision thresholds, start-up, scheduling).
:data:`NODE_SCHEMA` says which groups each node declares.  The same specs give the YAML defaults
in ``config/``, the ROS 2 parameter descriptors of the nodes (:mod:`hydro_iso.nodes.params`),
``load_settings`` and the validation messages, and the tables of ``docs/parameters.md``
(:func:`parameters_markdown`).  All values are SI; pressures are gauge (relative to the tank
line at atmospheric pressure), so absolute vacuum is -1.013e5 Pa.

Sources: Tab. 1 and the text of Wabner, Law, Ihlenfeldt (HSM2014).  K_Q is converted from the
paper's 9.74e-5 m^3/s/mA to 9.74e-2 m^3/s/A.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import MISSING, dataclass, field, fields, replace
from typing import Any, TypeVar

from hydro_iso.core.watchdog import WATCHDOG_RAMP_S, WATCHDOG_TIMEOUT_S


class ParameterError(ValueError):
    """A parameter value is invalid; the message names the parameter, value and allowed range."""


KINDS: dict[type, str] = {float: "double", int: "integer", bool: "bool", str: "string"}
"""The parameter types and their ROS 2 names (DOUBLE, INTEGER, BOOL, STRING)."""


@dataclass(frozen=True)
class Spec:
    """Declaration of one parameter: unit, description, closed range ``[lo, hi]`` (numbers) or
    ``choices`` (strings; empty: any string), and its type ``kind`` (one of :data:`KINDS`)."""

    unit: str
    description: str
    lo: float = -math.inf
    hi: float = math.inf
    lo_open: bool = False
    read_only: bool = False
    kind: type = float
    choices: tuple[str, ...] = ()

    def check(self, name: str, value: Any) -> None:
        """Raise :class:`ParameterError` unless ``value`` has the type and is in range.

        A number is accepted for a float; for an int, a whole number (``2.0`` as well as ``2``).
        """
        if self.kind is bool:
            if not isinstance(value, bool):
                raise ParameterError(f"{name} = {value!r} is not a boolean; allowed: true, false")
            return
        if self.kind is str:
            if not isinstance(value, str):
                raise ParameterError(f"{name} = {value!r} is not a string")
            if self.choices and value not in self.choices:
                raise ParameterError(f"{name} = {value!r}; allowed: {', '.join(self.choices)}")
            return
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise ParameterError(f"{name} = {value!r} is not a number ({self.unit})")
        if not math.isfinite(value):
            raise ParameterError(f"{name} = {value} is not finite; allowed {self.range_text()}")
        below = value <= self.lo if self.lo_open else value < self.lo
        if below or value > self.hi:
            raise ParameterError(
                f"{name} = {value:g} {self.unit} is out of range; allowed {self.range_text()}"
            )
        if self.kind is int and value != int(value):
            raise ParameterError(f"{name} = {value:g} {self.unit} is not a whole number; "
                                 f"allowed integers in {self.range_text()}")

    def range_text(self) -> str:
        """The allowed values as text: ``[lo, hi] unit``, the choices, or the type."""
        if self.kind is bool:
            return "true, false"
        if self.kind is str:
            return ", ".join(self.choices) if self.choices else "any string"
        return f"{_interval(self)} {self.unit}"

    def coerce(self, value: Any) -> Any:
        """``value`` in the parameter's type where that loses nothing (an int for a float, a
        whole float for an int); anything else unchanged (:meth:`check` judges it)."""
        if isinstance(value, bool):
            return value
        if self.kind is float and isinstance(value, int):
            return float(value)
        if (self.kind is int and isinstance(value, float) and math.isfinite(value)
                and value == int(value)):
            return int(value)
        return value


def _bound(spec: Spec, value: float) -> str:
    return f"{int(value):d}" if spec.kind is int and math.isfinite(value) else f"{value:g}"


def _interval(spec: Spec) -> str:
    """``[lo, hi]`` or ``(lo, hi]`` of a number (integers written out in full)."""
    left = "(" if spec.lo_open else "["
    return f"{left}{_bound(spec, spec.lo)}, {_bound(spec, spec.hi)}]"


def p(default: float | str, unit: str, description: str, lo: float = -math.inf,
      hi: float = math.inf, *, lo_open: bool = False, read_only: bool = False,
      choices: tuple[str, ...] = ()) -> Any:
    """A dataclass field with its :class:`Spec` in the metadata; the type is the default's
    (``2.0``: float, ``2``: int, ``True``: bool, ``"x"``: str)."""
    kind = type(default)
    if kind not in KINDS:
        raise TypeError(f"parameter default {default!r}: expected one of float, int, bool, str")
    spec = Spec(unit, description, lo, hi, lo_open, read_only, kind, choices)
    spec.check("default", default)
    return field(default=default, metadata={"spec": spec})


def spec_of(cls: type, name: str) -> Spec:
    for f in fields(cls):
        if f.name == name:
            spec: Spec = f.metadata["spec"]
            return spec
    raise KeyError(name)


def specs(obj_or_cls: Any) -> dict[str, tuple[Spec, Any]]:
    """Name -> (spec, default) for every parameter of a parameter dataclass."""
    cls = obj_or_cls if isinstance(obj_or_cls, type) else type(obj_or_cls)
    out: dict[str, tuple[Spec, Any]] = {}
    for f in fields(cls):
        if "spec" in f.metadata and f.default is not MISSING:
            out[f.name] = (f.metadata["spec"], f.default)
    return out


class Validated:
    """Mixin: validate every field against its spec after construction."""

    def __post_init__(self) -> None:
        for f in fields(self):  # type: ignore[arg-type]
            if "spec" in f.metadata:
                f.metadata["spec"].check(f.name, getattr(self, f.name))
        self.check_consistency()

    def check_consistency(self) -> None:
        """Cross-parameter rules; override."""


T = TypeVar("T")


def from_mapping(cls: type[T], values: Mapping[str, Any], *, where: str = "") -> T:
    """Build a parameter dataclass from a mapping, rejecting unknown names."""
    declared = specs(cls)
    known = {f.name for f in fields(cls)}  # type: ignore[arg-type]
    unknown = sorted(set(values) - known)
    if unknown:
        ctx = f" in {where}" if where else ""
        raise ParameterError(
            f"unknown parameter(s){ctx}: {', '.join(unknown)}; known: {', '.join(sorted(known))}"
        )
    coerced = {k: declared[k][0].coerce(v) if k in declared else v for k, v in values.items()}
    return cls(**coerced)


def with_changes(obj: T, **changes: Any) -> T:
    """A validated copy with some parameters changed."""
    return replace(obj, **changes)  # type: ignore[type-var]


@dataclass(frozen=True)
class PlantParams(Validated):
    """Valve, chambers, piston, membrane spring and moving mass (Tab. 1, Sec. 3.5)."""

    mass_kg: float = p(856.0, "kg", "moving mass M: 1/3 of a 2500 kg machine + 56 kg actuator",
                       0.0, 1e6, lo_open=True)
    piston_area_m2: float = p(3.18e-4, "m^2", "active piston (annulus) area A_p", 0.0, 1.0,
                              lo_open=True)
    total_volume_m3: float = p(3.18e-6, "m^3", "total oil volume V_t = 2 V_1 (centred piston)",
                               0.0, 1.0, lo_open=True)
    load_stiffness_n_per_m: float = p(6.8e8, "N/m", "membrane spring / static stiffness K_L",
                                      0.0, 1e12, lo_open=True)
    friction_n_s_per_m: float = p(25000.0, "N*s/m", "viscous piston friction B (assumed)",
                                  0.0, 1e9)
    mount_damping_ratio: float = p(0.02, "1", "mount damping ratio zeta_m (C = 2 zeta_m w_m M)",
                                   0.0, 10.0)
    bulk_modulus_pa: float = p(1.4e9, "Pa", "oil bulk modulus beta (assumed)", 0.0, 1e11,
                               lo_open=True)
    flow_gain_m3_per_s_per_a: float = p(9.74e-2, "m^3/(s*A)",
                                        "valve flow gain K_Q (Eq. 12: 9.74e-5 m^3/s/mA)",
                                        0.0, 1e3, lo_open=True)
    flow_pressure_coeff_m3_per_s_per_pa: float = p(7.15e-11, "m^3/(s*Pa)",
                                                   "flow-pressure coefficient K_ce (Eq. 14)",
                                                   0.0, 1e-6, lo_open=True)
    valve_natural_freq_rad_s: float = p(1256.0, "rad/s", "valve apparent natural frequency w_n",
                                        0.0, 1e6, lo_open=True)
    valve_damping_ratio: float = p(0.48, "1", "valve apparent damping ratio zeta (assumed)",
                                   0.0, 10.0, lo_open=True)
    valve_max_current_a: float = p(0.020, "A", "valve full-scale current (20 mA, Eq. 12)",
                                   0.0, 10.0, lo_open=True)
    supply_pressure_pa: float = p(210e5, "Pa", "supply pressure P_S (210 bar, Eq. 14)",
                                  0.0, 1e9, lo_open=True)
    cavitation_pressure_pa: float = p(-1.0e5, "Pa",
                                      "lowest chamber pressure (gauge; vapour pressure ~ -1 bar)",
                                      -1.013e5, 0.0)
    laminar_pressure_pa: float = p(1.0e5, "Pa",
                                   "orifice pressure drop below which flow is regularised "
                                   "to laminar (linear) to keep the square root smooth",
                                   0.0, 1e7, lo_open=True)
    stroke_limit_m: float = p(100e-6, "m", "end stops: max |stroke| (+-100 um)", 0.0, 1.0,
                              lo_open=True)
    transducer_v_per_m: float = p(8000.0, "V/m", "position transducer sensitivity K_tp "
                                  "(8 mV/um)", 0.0, 1e9, lo_open=True)
    valve_driver_a_per_v: float = p(0.002, "A/V",
                                    "valve driver gain: controller output volts -> valve current "
                                    "(+-10 V -> +-20 mA)", 0.0, 10.0, lo_open=True)
    valve_input_limit_v: float = p(10.0, "V", "valve driver input range +-V_max (Tab. 1)",
                                   0.0, 1e3, lo_open=True)

    @property
    def natural_freq_rad_s(self) -> float:
        """w_m = sqrt(K_L / M) of the machine on the membrane spring."""
        return math.sqrt(self.load_stiffness_n_per_m / self.mass_kg)

    @property
    def mount_damping_n_s_per_m(self) -> float:
        """C = 2 zeta_m w_m M (Sec. 3.5)."""
        return 2.0 * self.mount_damping_ratio * self.natural_freq_rad_s * self.mass_kg

    @property
    def total_damping_n_s_per_m(self) -> float:
        """Mount damping C plus piston friction B, both acting on the stroke velocity."""
        return self.mount_damping_n_s_per_m + self.friction_n_s_per_m

    @property
    def hydraulic_pole_rad_s(self) -> float:
        """4 beta K_ce / V_t: the pressure relaxation rate of the linear model."""
        return (4.0 * self.bulk_modulus_pa * self.flow_pressure_coeff_m3_per_s_per_pa
                / self.total_volume_m3)

    @property
    def static_stroke_m_per_a(self) -> float:
        """Steady stroke per ampere of the linear plant: K_Q A_p / (K_ce K_L)."""
        return (self.flow_gain_m3_per_s_per_a * self.piston_area_m2
                / (self.flow_pressure_coeff_m3_per_s_per_pa * self.load_stiffness_n_per_m))

    @property
    def max_static_stroke_m(self) -> float:
        """A_p P_S / K_L: the most the piston can deflect the membrane spring quasi-statically."""
        return self.piston_area_m2 * self.supply_pressure_pa / self.load_stiffness_n_per_m

    @property
    def valve_underlap_a(self) -> float:
        """Underlap (in equivalent current) for which the 4-edge orifice valve, linearised at
        null with both chambers at P_S/2, has the paper's K_Q and K_ce: 2 P_S K_ce / K_Q."""
        return (2.0 * self.supply_pressure_pa * self.flow_pressure_coeff_m3_per_s_per_pa
                / self.flow_gain_m3_per_s_per_a)


@dataclass(frozen=True)
class ControllerParams(Validated):
    """Discrete PID of Eq. 16 with filters, saturation and anti-windup, plus feedforward.

    Defaults are the ``tuned`` preset (the paper's Tab. 2 gains are not a stable loop with this
    signal chain; they are the ``paper`` preset).

    Signal chain: command u_c = -K_tp * (estimated ground displacement) [V]; feedback
    u_f = K_tp * stroke [V]; error u_e = u_c - u_f [V]; controller output u_v [V] (the valve
    driver's +-10 V input); valve current = valve_driver_a_per_v * u_v [A].
    """

    kp: float = p(0.364, "V/V", "proportional gain K_p (paper Tab. 2: 0.981)", 0.0, 1e9)
    ki_per_s: float = p(13970.0, "1/s", "integral gain K_i (paper Tab. 2: 64776)", 0.0, 1e12)
    kd_s: float = p(0.0, "s", "derivative gain K_d (paper Tab. 2: 0)", 0.0, 1e3)
    derivative_filter_hz: float = p(200.0, "Hz", "first-order low-pass on the derivative term",
                                    0.0, 1e6, lo_open=True)
    notch_hz: float = p(160.0, "Hz", "notch filter centre on the error path (0 = off)", 0.0, 1e5)
    notch_width_hz: float = p(114.0, "Hz", "notch -3 dB bandwidth", 0.0, 1e5, lo_open=True)
    notch_depth: float = p(0.038, "1", "notch gain at its centre (0 = full notch)", 0.0, 1.0)
    feedforward_gain: float = p(80.6, "V/V", "feedforward of the command u_c to the output",
                                0.0, 1e6)
    feedforward_lead_s: float = p(0.00036, "s", "lead time of the feedforward (phase lead, "
                                  "filtered at the derivative filter corner)", 0.0, 1.0)
    output_limit_v: float = p(10.0, "V", "controller output saturation +-u_max", 0.0, 1e3,
                              lo_open=True)
    control_rate_hz: float = p(1000.0, "Hz", "control (and plant sample) rate", 1.0, 1e5,
                               read_only=True)
    pinned_limit_s: float = p(0.5, "s", "output at its limit for longer than this = a "
                              "command out of its physical range: WARN and a bumpless restart "
                              "of the command generator (a motion beyond the valve's reach "
                              "saturates it for up to half of each period: 0.1 s at 5 Hz)",
                              0.0, 1e3, lo_open=True)
    # active damping (hydro_iso.core.damping): band-limited machine-acceleration feedback
    damping_gain_v_per_m_s2: float = p(0.0, "V/(m/s^2)", "active damping: u_v -= gain * "
                                       "bandpass(machine acceleration from /machine/imu) "
                                       "(0 = off, no /machine/imu needed)", -1e3, 1e3)
    damping_hz: float = p(150.0, "Hz", "active damping: centre of the second-order band-pass "
                          "on the machine acceleration", 0.0, 1e5, lo_open=True)
    damping_ratio: float = p(0.7, "1", "active damping: damping ratio of the band-pass (its "
                             "-3 dB width is 2 x ratio x centre)", 0.01, 100.0)
    # the shaping section behind the band-pass (identity while zero and pole are equal)
    damping_zero_hz: float = p(150.0, "Hz", "active damping: natural frequency of the shaping "
                               "section's zeros (the section is 1 when zeros = poles)", 0.0, 1e5,
                               lo_open=True)
    damping_zero_ratio: float = p(0.7, "1", "active damping: damping ratio of the shaping "
                                  "section's zeros", 0.0, 100.0)
    damping_pole_hz: float = p(150.0, "Hz", "active damping: natural frequency of the shaping "
                               "section's poles (unity gain at DC)", 0.0, 1e5, lo_open=True)
    damping_pole_ratio: float = p(0.7, "1", "active damping: damping ratio of the shaping "
                                  "section's poles", 0.01, 100.0)

    def check_consistency(self) -> None:
        nyquist = 0.5 * self.control_rate_hz
        for name in ("damping_hz", "damping_zero_hz", "damping_pole_hz"):
            value = getattr(self, name)
            if self.damping_gain_v_per_m_s2 != 0.0 and value >= nyquist:
                raise ParameterError(
                    f"{name} = {value:g} Hz must be below the Nyquist frequency "
                    f"{nyquist:g} Hz of control_rate_hz = {self.control_rate_hz:g} Hz"
                )
        for name in ("derivative_filter_hz", "notch_hz"):
            value = getattr(self, name)
            if value >= nyquist:
                raise ParameterError(
                    f"{name} = {value:g} Hz must be below the Nyquist frequency "
                    f"{nyquist:g} Hz of control_rate_hz = {self.control_rate_hz:g} Hz"
                )


@dataclass(frozen=True)
class SensorParams(Validated):
    """Ground accelerometer and the command generator (acceleration -> displacement command)."""

    accel_sensitivity: float = p(1.0, "1", "accelerometer gain error (1 = ideal)", 0.0, 10.0,
                                 lo_open=True)
    accel_noise_m_s2: float = p(0.0, "m/s^2", "white noise RMS per sample", 0.0, 100.0)
    accel_bandwidth_hz: float = p(0.0, "Hz", "second-order accelerometer bandwidth "
                                  "(0 = ideal)", 0.0, 1e5)
    accel_rate_hz: float = p(1000.0, "Hz", "ground sensor sample rate", 1.0, 1e5,
                             read_only=True)
    highpass_hz: float = p(0.1, "Hz", "corner of the drift-suppressing high-pass of the "
                           "double integrator", 0.0, 100.0, lo_open=True)
    highpass_damping: float = p(0.7071, "1", "damping of the double-integrator high-pass",
                                0.05, 10.0)
    restart_highpass_hz: float = p(20.0, "Hz", "high-pass corner at every (re)start of the "
                                   "command generator; relaxes as 1/t to highpass_hz, so an "
                                   "unknown initial ground velocity decays fast (0 = off)",
                                   0.0, 1e4)
    restart_relax_s: float = p(4.0, "s", "time the (re)start corner takes to relax to "
                               "highpass_hz", 0.0, 1e4)
    restart_ramp_s: float = p(0.15, "s", "after every (re)start of the command generator and "
                              "every resumption of feedback its command ramps in linearly over "
                              "this time (0 = at once)", 0.0, 100.0)
    gap_fill_samples: int = p(1, "samples", "up to this many lost ground samples are "
                                "interpolated; a longer gap restarts the command generator",
                                0, 1000)
    seed: int = p(1, "1", "noise seed", 0, 2**31)


@dataclass(frozen=True)
class MachineAccelParams(Validated):
    """The emulated machine accelerometer (plant node): the ground sensor's model options."""

    machine_accel_sensitivity: float = p(1.0, "1", "machine accelerometer gain error (1 = "
                                         "ideal)", 0.0, 10.0, lo_open=True)
    machine_accel_noise_m_s2: float = p(0.0, "m/s^2", "machine accelerometer white noise RMS "
                                        "per sample", 0.0, 100.0)
    machine_accel_bandwidth_hz: float = p(0.0, "Hz", "second-order machine accelerometer "
                                          "bandwidth (0 = ideal)", 0.0, 1e5)
    machine_accel_seed: int = p(2, "1", "machine accelerometer noise seed", 0, 2**31)

    def sensor(self) -> SensorParams:
        """As :class:`SensorParams` for :class:`~hydro_iso.core.control.Accelerometer`."""
        return SensorParams(accel_sensitivity=self.machine_accel_sensitivity,
                            accel_noise_m_s2=self.machine_accel_noise_m_s2,
                            accel_bandwidth_hz=self.machine_accel_bandwidth_hz,
                            seed=self.machine_accel_seed)


PLANT_MODELS = ("linear", "nonlinear")
DEFAULT_PLANT_MODEL = "nonlinear"
"""The plant model of the plant node and of every command (``simulate``, ``run``, ``demo``)
unless chosen: nonlinear (the 210 bar supply limits the chamber pressures; the linear model,
the paper's Eq. (1)-(5) linearised, has no such limit)."""


@dataclass(frozen=True)
class LoopParams(Validated):
    """Rates and lengths of a closed-loop run."""

    rate_hz: float = p(1000.0, "Hz", "plant sample and control rate", 1.0, 1e5, read_only=True)
    duration_s: float = p(3.0, "s", "simulated time", 0.0, 1e5, lo_open=True)
    steady_start_s: float = p(1.5, "s", "start of the steady-state window for isolation", 0.0)
    substeps: int = p(2, "1", "nonlinear plant integration sub-steps per sample", 1, 1000)

    def check_consistency(self) -> None:
        if self.steady_start_s >= self.duration_s:
            raise ParameterError(
                f"steady_start_s = {self.steady_start_s:g} s must be below "
                f"duration_s = {self.duration_s:g} s"
            )


def check_rate(rate_hz: float, plant: PlantParams, name: str = "rate_hz") -> None:
    """A sample rate must be at least twice the valve bandwidth (w_n / 2 pi)."""
    valve_hz = plant.valve_natural_freq_rad_s / (2 * math.pi)
    if rate_hz < 2 * valve_hz:
        raise ParameterError(
            f"{name} = {rate_hz:g} Hz is below twice the valve bandwidth "
            f"({valve_hz:.0f} Hz); allowed [{2 * valve_hz:.0f}, 1e+05] Hz"
        )


RUN_MODES = ("realtime", "lockstep")
"""``mode`` of every loop node: realtime (own deadline threads, wall clock) or lockstep (the
plant publishes /clock; each node acts on the sample of the same stamp)."""


@dataclass(frozen=True)
class PlantNodeParams(Validated):
    """The plant node's own settings: model, mode, watchdog, start-up, logs (all read-only)."""

    plant: str = p(DEFAULT_PLANT_MODEL, "", "plant model: nonlinear (the supply pressure "
                   "limits the chambers) | linear", choices=PLANT_MODELS)
    mode: str = p("realtime", "", "realtime (deadline thread) | lockstep (publishes /clock)",
                  choices=RUN_MODES)
    ground_input: str = p("sim", "", "sim: ground from /sim/ground | none: ground at rest",
                          choices=("sim", "none"))
    stop_at_duration: bool = p(False, "", "end the node after duration_s")
    log_file: str = p("", "", "write the per-sample log (.npz) here at exit ('' = none)")
    keep_log: bool = p(False, "", "keep the per-sample log in memory (implied by log_file; "
                       "off for long runs: memory grows ~0.6 kB per sample)")
    watchdog_timeout_s: float = p(WATCHDOG_TIMEOUT_S, "s", "watchdog: a held valve command "
                                  "older than this is taken for a dead controller and the "
                                  "current ramps to 0 A (a held current only offsets the stroke "
                                  "by <= 13 um, so this need only exceed the scheduler's worst "
                                  "gaps)", 0.0, 3600.0, lo_open=True)
    watchdog_ramp_s: float = p(WATCHDOG_RAMP_S, "s", "watchdog: time to ramp full-scale "
                               "current to 0 A (>> the 7 ms period of the machine mode: no "
                               "transient)", 0.0, 100.0, lo_open=True)
    start_timeout_s: float = p(3.0, "s", "realtime: start without a /valve/commands publisher "
                               "after this long", 0.0, 1e6)
    min_subscribers: int = p(-1, "1", "matched /joint_states subscriptions to wait for before "
                             "the first sample; -1: the loop's own readers (the controller, "
                             "and in realtime with ground_input sim the ground emulator); add "
                             "one for a recorder that must have the first sample", -1, 1000)
    start_delay_s: float = p(0.3, "s", "wait this long once the peers are there (their other "
                             "endpoints match meanwhile)", 0.0, 1e6)
    spin_wait_us: float = p(50.0, "us", "busy-wait before each deadline", 0.0, 1e5)
    max_stamp_skew_s: float = p(1.0, "s", "realtime: drop ground samples stamped further than "
                                "this from the wall clock (0 = off)", 0.0, 1e9)
    autostart: bool = p(True, "", "configure and activate at start-up (false: wait for "
                        "lifecycle transitions)")


@dataclass(frozen=True)
class ControllerNodeParams(Validated):
    """The controller node's own settings: mode, logs, fault supervision (all read-only)."""

    enabled: bool = p(True, "", "false: passive mount, the controller commands 0 A")
    mode: str = p("realtime", "", "realtime (newest ground sample) | lockstep (same stamp)",
                  choices=RUN_MODES)
    log_file: str = p("", "", "write the per-sample log (.npz) here at exit ('' = none)")
    keep_log: bool = p(False, "", "keep the per-sample log in memory (implied by log_file; "
                       "off for long runs: memory grows ~0.6 kB per sample)")
    feedback_timeout_periods: float = p(50.0, "periods", "no /joint_states for this long = "
                                        "feedback lost (PID reset, ERROR)", 1.0, 1e6)
    ground_timeout_periods: float = p(50.0, "periods", "newest /ground/imu sample older than "
                                      "this at a feedback sample = ground sensor silent",
                                      1.0, 1e6)
    ground_frozen_samples: int = p(20, "samples", "this many identical /ground/imu values = "
                                   "frozen sensor (0 = off)", 0, 10**9)
    ground_fade_s: float = p(0.1, "s", "ground fault, restart or resumption: the command ramps "
                             "over this time", 0.0, 100.0, lo_open=True)
    max_stamp_skew_s: float = p(1.0, "s", "realtime: drop samples stamped further than this "
                                "from the wall clock (0 = off)", 0.0, 1e9)


@dataclass(frozen=True)
class GroundNodeParams(Validated):
    """The ground emulator's own settings: the motion, mode and publishing (all read-only)."""

    case: str = p("case2", "", "ground-motion preset (config/cases) or YAML file")
    duration_s: float = p(0.0, "s", "length the random components are scaled over (0: the "
                          "case's own duration_s)", 0.0, 1e5)
    mode: str = p("realtime", "", "realtime (own deadline thread) | lockstep (follows /clock)",
                  choices=RUN_MODES)
    motion_start: str = p("first_joint_state", "", "realtime: t = 0 of the motion on the "
                          "plant's grid once the first /joint_states sample has arrived "
                          "(first_joint_state) or at start-up (immediate)",
                          choices=("first_joint_state", "immediate"))
    spin_wait_us: float = p(0.0, "us", "busy-wait before each deadline", 0.0, 1e5)
    sample_lead_us: float = p(500.0, "us", "realtime, phase-locked: publish each sample this "
                              "long before its stamp", 0.0, 1e6)
    ground_bag: str = p("", "", "replay the ground motion and accelerometer samples recorded "
                        "in this bag instead of the case ('' = emulate the case)")


@dataclass(frozen=True)
class ExcitationNodeParams(Validated):
    """The excitation node's settings: an open-loop multisine on the valve (all read-only)."""

    mode: str = p("realtime", "", "realtime | lockstep (answers every sample in stamp order)",
                  choices=RUN_MODES)
    rate_hz: float = p(1000.0, "Hz", "the plant's sample rate", 1.0, 1e5)
    duration_s: float = p(5.0, "s", "excite this long, then answer 0 A", 0.0, 1e5, lo_open=True)
    excitation_amplitude_a: float = p(0.0004, "A", "peak valve current of the multisine",
                                      0.0, 1.0, lo_open=True)
    excitation_f_lo_hz: float = p(2.0, "Hz", "lowest line", 0.0, 1e5, lo_open=True)
    excitation_f_hi_hz: float = p(450.0, "Hz", "highest line", 0.0, 1e5, lo_open=True)
    excitation_period_s: float = p(1.0, "s", "multisine period (a whole number of samples)",
                                   0.0, 1e3, lo_open=True)
    excitation_lines_per_octave: float = p(12.0, "1", "log-spaced lines per octave (0 = every "
                                           "line of the period)", 0.0, 1e4)


@dataclass(frozen=True)
class ProcessParams(Validated):
    """Scheduling of a loop node's process (read-only; its default depends on the role)."""

    rt_priority: int = p(0, "1", "SCHED_FIFO priority of this process's threads (0: normal "
                         "scheduling); default by role: plant 30, controller 28, "
                         "ground_emulator 26, or $HYDRO_ISO_RT_PRIORITY", 0, 99)
    cpus: str = p("auto", "", "CPUs this process's threads may run on: a list such as "
                  "'0,2-3' or '1' (a string: -p cpus:=\"'1'\"), 'all' (no pinning) or "
                  "'auto' (by role, with SCHED_FIFO "
                  "on 2 or more CPUs: the plant on the last CPU, the controller and ground "
                  "emulator on any; the recorder, below them, on the first)")

    def check_consistency(self) -> None:
        cpu_list(self.cpus)


def cpu_list(text: str) -> frozenset[int] | None:
    """``'0,2-3'`` -> {0, 2, 3}; ``'all'`` and ``'auto'`` -> None (chosen elsewhere).

    Raises:
        ParameterError: not such a list.
    """
    word = text.strip()
    if word in ("all", "auto"):
        return None
    cpus: set[int] = set()
    for part in word.split(","):
        lo, sep, hi = part.strip().partition("-")
        try:
            first, last = int(lo), int(hi if sep else lo)
        except ValueError:
            first, last = -1, -2
        if not 0 <= first <= last:
            raise ParameterError(f"cpus = {text!r}: expected 'auto', 'all' or a list of CPU "
                                 "numbers such as '1' or '0,2-3'")
        cpus.update(range(first, last + 1))
    return frozenset(cpus)


@dataclass(frozen=True)
class Group:
    """A parameter dataclass as a node declares it: all fields or only ``names``, writable
    (live changes through ``ros2 param set``) or read-only."""

    cls: type
    names: tuple[str, ...] | None = None
    writable: bool = False

    def specs(self) -> dict[str, tuple[Spec, Any]]:
        """Name -> (spec, default) of the declared fields (read-only ones marked so)."""
        out = {}
        for name, (spec, default) in specs(self.cls).items():
            if self.names is None or name in self.names:
                out[name] = (spec if self.writable else replace(spec, read_only=True), default)
        return out


CONTROLLER_PLANT_CONSTANTS = ("transducer_v_per_m", "valve_driver_a_per_v", "stroke_limit_m")
"""The plant parameters the controller needs (its signal chain and the stroke range)."""

NODE_SCHEMA: dict[str, tuple[Group, ...]] = {
    "plant": (Group(PlantParams), Group(LoopParams), Group(MachineAccelParams),
              Group(PlantNodeParams), Group(ProcessParams)),
    "controller": (Group(ControllerParams, writable=True), Group(SensorParams),
                   Group(PlantParams, CONTROLLER_PLANT_CONSTANTS), Group(ControllerNodeParams),
                   Group(ProcessParams)),
    "ground_emulator": (Group(SensorParams), Group(GroundNodeParams), Group(ProcessParams)),
    "excitation": (Group(PlantParams), Group(ExcitationNodeParams), Group(ProcessParams)),
}
"""Every ROS parameter of each node of the loop (and of the excitation node that replaces the
controller for identification) (besides rclpy's own ``use_sim_time``), by group.
The writable fields of a writable group stay writable; every other parameter is read-only."""


def node_specs(node: str) -> dict[str, tuple[Spec, Any]]:
    """Name -> (spec, default) of every parameter of ``node`` (a key of :data:`NODE_SCHEMA`)."""
    out: dict[str, tuple[Spec, Any]] = {}
    for group in NODE_SCHEMA[node]:
        out.update(group.specs())
    return out


def _cell(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return f"`{value!r}`" if value == "" else f"`{value}`"
    return str(value) if isinstance(value, int) else f"{value:g}"


def _range_cell(spec: Spec) -> str:
    if spec.kind is str:
        return " \\| ".join(f"`{c}`" for c in spec.choices) if spec.choices else "any"
    if spec.kind is bool:
        return "true \\| false"
    return _interval(spec)


def parameters_markdown(regenerate: str) -> str:
    """The parameter tables of ``docs/parameters.md``, one per node and group, from the schema;
    ``regenerate`` is the command that rewrites the file (named in its header)."""
    lines = [
        "# Parameters",
        "",
        "<!-- Generated from the schema (hydro_iso/core/params.py) by",
        f"     {regenerate}",
        "     A test fails when this file differs from the schema: do not edit it by hand. -->",
        "",
        "Every ROS parameter of the three loop nodes, from the one schema in",
        "`hydro_iso/core/params.py`. The same schema gives `config/hydro_iso.yaml`, the",
        "parameter descriptors (`ros2 param describe`: type, description with the unit, range,",
        "read-only) and the checks of `load_settings` and of every node at start-up. A value out",
        "of range or of the wrong type is refused with the parameter, the value and the range.",
        "An integer is accepted for a double; a whole double (`2.0`) for an integer at start-up.",
        "Only the controller gains (`writable`) change live (`ros2 param set`, bumpless); every",
        "other parameter is read-only and needs a restart. rclpy's own `use_sim_time` is not",
        "listed. `rt_priority` is not in `config/hydro_iso.yaml`: its default depends on the",
        "role (see [realtime.md](realtime.md)).",
    ]
    for node, groups in NODE_SCHEMA.items():
        lines += ["", f"## {node}"]
        for group in groups:
            doc = (group.cls.__doc__ or "").strip().splitlines()[0]
            subset = " (only the fields listed)" if group.names is not None else ""
            lines += ["", f"### {group.cls.__name__}{subset}", "", doc, "",
                      "| name | type | default | unit | range | access | description |",
                      "|---|---|---|---|---|---|---|"]
            for name, (spec, default) in group.specs().items():
                access = "read-only" if spec.read_only else "writable"
                desc = spec.description.replace("|", "\\|")
                lines.append(f"| `{name}` | {KINDS[spec.kind]} | {_cell(default)} | "
                             f"{spec.unit or '-'} | {_range_cell(spec)} | {access} | {desc} |")
    return "\n".join(lines) + "\n"
