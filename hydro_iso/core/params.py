"""The one parameter schema: every physical and controller parameter, declared once.

Each field of the frozen dataclasses below carries a :class:`Spec` (unit, description, valid range,
read-only flag).  The same specs give the YAML defaults in ``config/``, the ROS 2 parameter
descriptors of the nodes and the validation messages.  All values are SI; pressures are gauge
(relative to the tank line at atmospheric pressure), so absolute vacuum is -1.013e5 Pa.

Sources: Tab. 1 and the text of Wabner, Law, Ihlenfeldt (HSM2014).  K_Q is converted from the
paper's 9.74e-5 m^3/s/mA to 9.74e-2 m^3/s/A.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import MISSING, dataclass, field, fields, replace
from typing import Any, TypeVar


class ParameterError(ValueError):
    """A parameter value is invalid; the message names the parameter, value and allowed range."""


@dataclass(frozen=True)
class Spec:
    """Declaration of one parameter: unit, description, closed range ``[lo, hi]``."""

    unit: str
    description: str
    lo: float = -math.inf
    hi: float = math.inf
    lo_open: bool = False
    read_only: bool = False

    def check(self, name: str, value: float) -> None:
        """Raise :class:`ParameterError` unless ``value`` is finite and in range."""
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise ParameterError(f"{name} = {value!r} is not a number ({self.unit})")
        if not math.isfinite(value):
            raise ParameterError(f"{name} = {value} is not finite; allowed {self.range_text()}")
        below = value <= self.lo if self.lo_open else value < self.lo
        if below or value > self.hi:
            raise ParameterError(
                f"{name} = {value:g} {self.unit} is out of range; allowed {self.range_text()}"
            )

    def range_text(self) -> str:
        left = "(" if self.lo_open else "["
        return f"{left}{self.lo:g}, {self.hi:g}] {self.unit}"


def p(default: float, unit: str, description: str, lo: float = -math.inf, hi: float = math.inf,
      *, lo_open: bool = False, read_only: bool = False) -> Any:
    """A dataclass field with its :class:`Spec` in the metadata."""
    spec = Spec(unit, description, lo, hi, lo_open, read_only)
    return field(default=default, metadata={"spec": spec})


def spec_of(cls: type, name: str) -> Spec:
    for f in fields(cls):
        if f.name == name:
            spec: Spec = f.metadata["spec"]
            return spec
    raise KeyError(name)


def specs(obj_or_cls: Any) -> dict[str, tuple[Spec, float]]:
    """Name -> (spec, default) for every parameter of a parameter dataclass."""
    cls = obj_or_cls if isinstance(obj_or_cls, type) else type(obj_or_cls)
    out: dict[str, tuple[Spec, float]] = {}
    for f in fields(cls):
        if "spec" in f.metadata and f.default is not MISSING:
            out[f.name] = (f.metadata["spec"], float(f.default))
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
    known = {f.name for f in fields(cls)}  # type: ignore[arg-type]
    unknown = sorted(set(values) - known)
    if unknown:
        ctx = f" in {where}" if where else ""
        raise ParameterError(
            f"unknown parameter(s){ctx}: {', '.join(unknown)}; known: {', '.join(sorted(known))}"
        )
    coerced = {k: float(v) if isinstance(v, int) and not isinstance(v, bool) else v
               for k, v in values.items()}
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

    def check_consistency(self) -> None:
        nyquist = 0.5 * self.control_rate_hz
        if self.damping_gain_v_per_m_s2 != 0.0 and self.damping_hz >= nyquist:
            raise ParameterError(
                f"damping_hz = {self.damping_hz:g} Hz must be below the Nyquist frequency "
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
    gap_fill_samples: float = p(1.0, "samples", "up to this many lost ground samples are "
                                "interpolated; a longer gap restarts the command generator",
                                0.0, 1000.0)
    seed: float = p(1.0, "1", "noise seed", 0.0, 2**31)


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
    substeps: float = p(2.0, "1", "nonlinear plant integration sub-steps per sample", 1.0, 1000.0)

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
