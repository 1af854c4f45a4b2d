"""Configuration edge: YAML files in ``config/`` -> the typed parameter objects of the core.

Files (all in the ROS 2 ``ros__parameters`` layout, so ``--ros-args --params-file`` takes them):
  config/hydro_iso.yaml          defaults for every node (generated from the schema; a test keeps
                                 it equal to the schema)
  config/controllers/<name>.yaml controller presets: ``paper`` (Tab. 2 gains), ``tuned``
  config/cases/<name>.yaml       ground-motion presets (``case1``, ``case2``, ...)

The folder is found in this order: $HYDRO_ISO_CONFIG, the ament index's share/hydro_iso/config
(colcon install), ``<sys.prefix>/share/hydro_iso/config`` (pip install), the source tree's
``config/`` (an editable install, which has no ament index entry).
"""

from __future__ import annotations

import difflib
import math
import os
import re
import sys
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any, Final, TypeVar

import yaml

from hydro_iso.core.ground import GroundMotion, GroundSpecError, from_dict
from hydro_iso.core.params import (
    NODE_SCHEMA,
    ControllerParams,
    LoopParams,
    MachineAccelParams,
    ParameterError,
    PlantParams,
    ProcessParams,
    SensorParams,
    from_mapping,
    node_specs,
    parameters_markdown,
)

T = TypeVar("T")

ROS_OWN_PARAMETERS: Final = frozenset({"use_sim_time", "start_type_description_service"})
"""Parameters rclpy declares on every node itself (not in the schema)."""


class ConfigError(ValueError):
    """A configuration file is missing or invalid; the message names the file."""


def config_dir() -> Path:
    env = os.environ.get("HYDRO_ISO_CONFIG")
    candidates = [Path(env)] if env else []
    try:  # a colcon install: <install>/hydro_iso/share/hydro_iso/config
        from ament_index_python.packages import get_package_share_directory

        candidates.append(Path(get_package_share_directory("hydro_iso")) / "config")
    except (ImportError, LookupError, ValueError, OSError):
        pass
    candidates += [Path(sys.prefix) / "share" / "hydro_iso" / "config",
                   Path(__file__).resolve().parent.parent / "config"]
    for c in candidates:
        if (c / "hydro_iso.yaml").is_file():
            return c
    raise ConfigError("config folder not found; looked in " + ", ".join(map(str, candidates)))


class _Loader(yaml.SafeLoader):  # type: ignore[misc]
    """PyYAML's safe loader with YAML 1.2 floats: ``1.0e9`` and ``1e9`` (no exponent sign)
    are numbers, as for yaml-cpp and rcl's parameter parser, not strings."""


_Loader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"^[-+]?(?:[0-9][0-9_]*(?:\.[0-9_]*)?|\.[0-9_]+)[eE][-+]?[0-9]+$"),
    list("-+0123456789."),
)


def load_yaml_text(text: str) -> Any:
    """Parse YAML text with :class:`_Loader` (raises ``yaml.YAMLError``)."""
    return yaml.load(text, Loader=_Loader)


def _one_line(text: object) -> str:
    return " ".join(str(text).split())


def read_yaml(path: Path) -> dict[str, Any]:
    """A YAML file whose top level is a mapping.

    Raises:
        ConfigError: unreadable, not UTF-8 text (a binary file), not YAML, or not a mapping.
    """
    try:
        raw = path.read_bytes()
    except OSError as err:
        raise ConfigError(f"{path}: cannot read: {err.strerror or err}") from err
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as err:
        raise ConfigError(f"{path}: not a YAML text file (byte {err.start} is not UTF-8; "
                          "a binary file?)") from err
    if "\x00" in text:
        raise ConfigError(f"{path}: not a YAML text file (it contains NUL bytes)")
    try:
        data = load_yaml_text(text)
    except yaml.YAMLError as err:
        mark = getattr(err, "problem_mark", None)
        where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark else ""
        problem = getattr(err, "problem", None) or err
        raise ConfigError(f"{path}: not valid YAML{where}: {_one_line(problem)}") from err
    if not isinstance(data, dict):
        raise ConfigError(f"{path}: expected a mapping at the top level, got "
                          f"{type(data).__name__}")
    return data


def did_you_mean(name: str, known: Sequence[str] | set[str]) -> str:
    """`` (did you mean 'x'?)`` for the closest known name, or ``""``."""
    close = difflib.get_close_matches(name, sorted(known), n=1, cutoff=0.6)
    return f" (did you mean {close[0]!r}?)" if close else ""


def check_keys(values: Mapping[str, Any], known: set[str], where: str, what: str) -> None:
    """Raise :class:`ConfigError` naming the first unknown key, with a suggestion."""
    unknown = [str(k) for k in values if k not in known]
    if unknown:
        first = unknown[0]
        more = f" (and {len(unknown) - 1} more: {', '.join(unknown[1:])})" if unknown[1:] else ""
        raise ConfigError(f"{where}: unknown {what} {first!r}{did_you_mean(first, known)}"
                          f"{more}; known: {', '.join(sorted(known))}")


def number(value: Any, name: str, where: str, *, lo: float = -math.inf, hi: float = math.inf,
           lo_open: bool = False, hi_open: bool = False, unit: str = "") -> float:
    """``value`` as a finite float in the range, else :class:`ConfigError` naming ``name``."""
    u = f" {unit}" if unit else ""
    at = f"{where}: " if where else ""
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ConfigError(f"{at}{name} = {value!r} is not a number{u and f' ({unit})'}")
    v = float(value)
    rng = f"{'(' if lo_open else '['}{lo:g}, {hi:g}{')' if hi_open else ']'}{u}"
    if not math.isfinite(v):
        raise ConfigError(f"{at}{name} = {v} is not finite; allowed {rng}")
    if v < lo or v > hi or (lo_open and v == lo) or (hi_open and v == hi):
        raise ConfigError(f"{at}{name} = {v:g}{u} is out of range; allowed {rng}")
    return v


def ros_parameters(data: Mapping[str, Any], node: str, where: str = "") -> dict[str, Any]:
    """The ``ros__parameters`` of ``node`` (also accepts ``/node`` and ``/**``).

    With ``where`` (the file name), a section that is not ``{ros__parameters: {...}}`` is a
    :class:`ConfigError`.
    """
    out: dict[str, Any] = {}
    for key in ("/**", node, f"/{node}"):
        section = data.get(key)
        if section is None:
            continue
        if not isinstance(section, dict):
            if where:
                raise ConfigError(f"{where}: {key}: expected a mapping with ros__parameters, "
                                  f"got {type(section).__name__}")
            continue
        if where:
            check_keys(section, {"ros__parameters"}, where, f"key under {key}")
        params = section.get("ros__parameters", {}) or {}
        if not isinstance(params, dict):
            if where:
                raise ConfigError(f"{where}: {key}.ros__parameters: expected a mapping, got "
                                  f"{type(params).__name__}")
            continue
        out.update(params)
    return out


def check_sections(data: Mapping[str, Any], nodes: Sequence[str], where: str) -> None:
    """Every top-level key of a parameter file is one of ``nodes`` (or ``/node``, ``/**``),
    and at least one of them is there."""
    known = {"/**", *nodes, *(f"/{n}" for n in nodes)}
    check_keys(data, known, where, "node section")
    if not any(k in data for k in known):
        raise ConfigError(f"{where}: no parameters for {' or '.join(nodes)} (expected "
                          f"'{nodes[0]}: ros__parameters: ...')")


def pick(cls: type[T], values: Mapping[str, Any], where: str) -> T:
    names = {f.name for f in fields(cls)}  # type: ignore[arg-type]
    try:
        return from_mapping(cls, {k: v for k, v in values.items() if k in names}, where=where)
    except (ParameterError, TypeError) as err:
        raise ConfigError(f"{where}: {err}") from err


def check_known(values: Mapping[str, Any], node: str, where: str) -> None:
    """Every name in ``values`` is a parameter of ``node`` (:data:`NODE_SCHEMA`) and its value
    has the parameter's type and range.

    Raises:
        ConfigError: naming the file, the parameter and (for an unknown name) a suggestion.
    """
    declared = node_specs(node)
    check_keys(values, set(declared) | ROS_OWN_PARAMETERS, where, f"parameter of {node}")
    for name, value in values.items():
        if name in declared:
            try:
                spec = declared[name][0]
                spec.check(name, spec.coerce(value))
            except ParameterError as err:
                raise ConfigError(f"{where}: {err}") from err


@dataclass(frozen=True)
class Settings:
    plant: PlantParams
    sensor: SensorParams
    loop: LoopParams
    #: the plant node's emulated machine accelerometer (what active damping measures)
    machine: MachineAccelParams = field(default_factory=MachineAccelParams)


def load_settings(path: Path | None = None) -> Settings:
    path = path or config_dir() / "hydro_iso.yaml"
    data = read_yaml(path)
    check_sections(data, tuple(NODE_SCHEMA), str(path))
    plant_vals = ros_parameters(data, "plant", str(path))
    ctrl_vals = ros_parameters(data, "controller", str(path))
    ground_vals = ros_parameters(data, "ground_emulator", str(path))
    for node, vals in (("plant", plant_vals), ("controller", ctrl_vals),
                       ("ground_emulator", ground_vals)):
        check_known(vals, node, str(path))
    return Settings(pick(PlantParams, plant_vals, str(path)),
                    pick(SensorParams, ctrl_vals, str(path)),
                    pick(LoopParams, plant_vals, str(path)),
                    pick(MachineAccelParams, plant_vals, str(path)))


def _resolve(name: str, folder: str) -> Path:
    p = Path(name)
    if p.suffix in (".yaml", ".yml") or p.exists():
        return p
    return config_dir() / folder / f"{name}.yaml"


def preset_names(folder: str) -> list[str]:
    return sorted(p.stem for p in (config_dir() / folder).glob("*.yaml"))


def load_controller(name: str, rate_hz: float | None = None) -> ControllerParams | None:
    """A controller preset (``none``, ``paper``, ``tuned``, ...) or a YAML file path."""
    if name == "none":
        return None
    path = _resolve(name, "controllers")
    if not path.is_file():
        raise ConfigError(f"controller {name!r}: no such preset or file ({path}); presets: "
                          + ", ".join(["none", *preset_names("controllers")]))
    data = read_yaml(path)
    check_sections(data, ("controller",), str(path))
    vals = ros_parameters(data, "controller", str(path))
    check_known(vals, "controller", str(path))
    if rate_hz is not None:
        vals["control_rate_hz"] = float(rate_hz)
    return pick(ControllerParams, vals, str(path))


@dataclass(frozen=True)
class Case:
    name: str
    motion: GroundMotion
    duration_s: float
    steady_start_s: float


CASE_KEYS: Final = {"description", "duration_s", "steady_start_s", "ramp_s", "components",
                    "name"}
COMPONENT_KEYS: Final = {
    "sine": ({"amplitude_m", "frequency_hz"}, {"phase_rad"}),
    "random": ({"max_amplitude_m"}, {"band_hz", "seed", "duration_s"}),
    "chirp": ({"amplitude_m", "f0_hz", "f1_hz", "sweep_s"}, set()),
}
"""Component type -> (required keys, optional keys), besides ``type``."""
MAX_AMPLITUDE_M: Final = 1e-2
"""Largest ground amplitude accepted: 1 cm, 100 times the actuator's 100 um stroke (beyond it
the isolator only saturates; a larger value is a unit mistake, e.g. um written as m)."""
MAX_DURATION_S: Final = 1e5
"""The schema's limit of ``duration_s`` (LoopParams); memory usually limits first."""
MIN_SAMPLES: Final = 10
"""A run needs this many samples at least (a steady-state window and a spectrum)."""
SIMULATE_BYTES_PER_SAMPLE: Final = 12_000
"""Peak memory of ``hydro-iso simulate`` (controlled and passive runs) per sample, with
margin: measured 5.1 kB (case2) and 10.2 kB (random) per 1 kHz sample from the peak RSS
of 20 s and 60 s runs (nonlinear plant, 2 substeps)."""
MEMORY_FRACTION: Final = 0.8
"""Fraction of the machine's available memory a run may plan to use."""


def available_memory_bytes() -> int:
    """``MemAvailable`` of /proc/meminfo, else the physical memory."""
    try:
        with open("/proc/meminfo", encoding="ascii") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    return int(os.sysconf("SC_PHYS_PAGES") * os.sysconf("SC_PAGE_SIZE"))


def check_samples(duration_s: float, rate_hz: float, where: str,
                  bytes_per_sample: float = SIMULATE_BYTES_PER_SAMPLE) -> int:
    """The number of samples of a run, checked against :data:`MIN_SAMPLES` and the memory
    the machine has (estimated before anything is allocated).

    Raises:
        ConfigError: too short, or more samples than :data:`MEMORY_FRACTION` of the available
            memory holds at ``bytes_per_sample``.
    """
    n = duration_s * rate_hz
    if n < MIN_SAMPLES:
        raise ConfigError(f"{where}: {duration_s:g} s at {rate_hz:g} Hz is {n:.3g} samples; "
                          f"a run needs at least {MIN_SAMPLES} (>= {MIN_SAMPLES / rate_hz:g} s)")
    avail = available_memory_bytes()
    limit = MEMORY_FRACTION * avail / bytes_per_sample
    if n > limit:
        raise ConfigError(
            f"{where}: {duration_s:g} s at {rate_hz:g} Hz needs about "
            f"{n * bytes_per_sample / 2**30:.3g} GiB ({bytes_per_sample / 1e3:.0f} kB per "
            f"sample); this machine has {avail / 2**30:.3g} GiB available: at most "
            f"{limit / rate_hz:.4g} s")
    return round(n)


def _component(comp: Any, i: int, where: str, nyquist_hz: float) -> dict[str, Any]:
    """One validated ``components`` entry (numbers as floats)."""
    w = f"{where}: components[{i}]"
    if not isinstance(comp, dict):
        raise ConfigError(f"{w}: expected a mapping with a type, got {type(comp).__name__}")
    kind = comp.get("type")
    if kind not in COMPONENT_KEYS:
        raise ConfigError(f"{w}: type = {kind!r} is not one of {', '.join(COMPONENT_KEYS)}"
                          + (did_you_mean(kind, set(COMPONENT_KEYS))
                             if isinstance(kind, str) else ""))
    required, optional = COMPONENT_KEYS[kind]
    check_keys(comp, required | optional | {"type"}, f"{w} ({kind})", "key")
    missing = sorted(required - set(comp))
    if missing:
        raise ConfigError(f"{w} ({kind}): missing key {missing[0]!r}")
    def below_nyquist(key: str, f: float) -> float:
        if f >= nyquist_hz:
            raise ConfigError(f"{w}: {key} = {f:g} Hz is not below the Nyquist frequency "
                              f"{nyquist_hz:g} Hz of the {2 * nyquist_hz:g} Hz sample rate")
        return f

    out: dict[str, Any] = {"type": kind}
    for key in sorted(set(comp) - {"type"}):
        v = comp[key]
        if key in ("amplitude_m", "max_amplitude_m"):
            out[key] = number(v, key, w, lo=0.0, hi=MAX_AMPLITUDE_M, unit="m")
        elif key in ("frequency_hz", "f0_hz", "f1_hz"):
            out[key] = below_nyquist(key, number(v, key, w, lo=0.0, lo_open=True, unit="Hz"))
        elif key == "phase_rad":
            out[key] = number(v, key, w, unit="rad")
        elif key in ("sweep_s", "duration_s"):
            out[key] = number(v, key, w, lo=0.0, hi=MAX_DURATION_S, lo_open=True, unit="s")
        elif key == "seed":
            seed = number(v, key, w, lo=0, hi=2**32 - 1)
            if seed != int(seed):
                raise ConfigError(f"{w}: seed = {v!r} is not an integer")
            out[key] = int(seed)
        elif key == "band_hz":
            if not isinstance(v, list) or len(v) != 2:
                raise ConfigError(f"{w}: band_hz = {v!r} is not a pair [low_hz, high_hz]")
            lo = number(v[0], "band_hz[0]", w, lo=0.0, unit="Hz")
            hi = below_nyquist("band_hz[1]", number(v[1], "band_hz[1]", w, lo=0.0,
                                                    lo_open=True, unit="Hz"))
            if not lo < hi:
                raise ConfigError(f"{w}: band_hz = [{lo:g}, {hi:g}] Hz is empty (low < high)")
            out[key] = [lo, hi]
    return out


def load_case(name: str, duration_s: float | None = None, rate_hz: float | None = None,
              *, bytes_per_sample: float = SIMULATE_BYTES_PER_SAMPLE) -> Case:
    """A ground-motion preset from ``config/cases`` or a YAML file path, validated.

    Every key is checked against the schema (:data:`CASE_KEYS`, :data:`COMPONENT_KEYS`):
    unknown keys (with a suggestion), non-numbers, non-finite values, amplitudes beyond
    :data:`MAX_AMPLITUDE_M`, ``steady_start_s`` not below the file's ``duration_s``; with
    ``rate_hz``, frequencies at or above Nyquist and runs the memory cannot hold
    (:func:`check_samples`).  ``duration_s`` overrides the file's; when it is shorter than
    the file's ``steady_start_s``, the steady state starts at half the duration.

    Raises:
        ConfigError: the file is missing or invalid; the message names the file and the key.
    """
    path = _resolve(name, "cases")
    if not path.is_file():
        raise ConfigError(f"case {name!r}: no such preset or file ({path}); presets: "
                          + ", ".join(preset_names("cases")))
    data = read_yaml(path)
    where = str(path)
    check_keys(data, CASE_KEYS, where, "key")
    for key in ("description", "name"):
        if key in data and not isinstance(data[key], str):
            raise ConfigError(f"{where}: {key} = {data[key]!r} is not a string")
    file_dur = number(data.get("duration_s", 3.0), "duration_s", where, lo=0.0,
                      hi=MAX_DURATION_S, lo_open=True, unit="s")
    if duration_s is not None:
        dur = number(duration_s, "--duration", "", lo=0.0, hi=MAX_DURATION_S,
                     lo_open=True, unit="s")
    else:
        dur = file_dur
    steady_default = min(1.5, 0.5 * file_dur)
    steady = number(data.get("steady_start_s", steady_default), "steady_start_s", where,
                    lo=0.0, unit="s")
    if steady >= file_dur:
        raise ConfigError(f"{where}: steady_start_s = {steady:g} s is not before the end "
                          f"of the run (duration_s = {file_dur:g} s)")
    if steady >= dur:
        steady = 0.5 * dur
    ramp = number(data.get("ramp_s", 0.1), "ramp_s", where, lo=0.0, hi=MAX_DURATION_S,
                  unit="s")
    comps = data.get("components", []) or []
    if not isinstance(comps, list):
        raise ConfigError(f"{where}: components = {comps!r:.60} is not a list")
    nyquist = 0.5 * rate_hz if rate_hz is not None else math.inf
    clean = [_component(c, i, where, nyquist) for i, c in enumerate(comps)]
    if rate_hz is not None:
        check_samples(dur, rate_hz, "--duration" if duration_s is not None else where,
                      bytes_per_sample)
    try:
        motion = from_dict({"name": path.stem, **data, "ramp_s": ramp, "components": clean},
                           duration_s=dur)
    except (GroundSpecError, ValueError, TypeError) as err:
        raise ConfigError(f"{path}: {err}") from err
    return Case(path.stem, motion, dur, steady)


def defaults_document(*, everything: bool = False) -> dict[str, Any]:
    """The content of ``config/hydro_iso.yaml`` generated from the schema: every parameter of
    every node (:data:`NODE_SCHEMA`) with its default, except ``rt_priority`` (its default
    depends on the role; ``everything=True`` includes it, at 0)."""
    doc: dict[str, Any] = {}
    for node, groups in NODE_SCHEMA.items():
        vals: dict[str, Any] = {}
        for group in groups:
            if group.cls is ProcessParams and not everything:
                continue
            vals.update({k: d for k, (_, d) in group.specs().items()})
        doc[node] = {"ros__parameters": vals}
    return doc


DEFAULTS_HEADER = """\
# Defaults for every node, generated from the parameter schema (hydro_iso/core/params.py);
# docs/parameters.md describes each.  A test keeps this file equal to the schema: change the
# schema, then regenerate with
#   .venv/bin/python -c 'import hydro_iso.config as c; c.write_defaults()'
"""

PACKAGE_ROOT: Final = Path(__file__).resolve().parent.parent
PARAMETER_DOCS_COMMAND: Final = (
    ".venv/bin/python -c 'import hydro_iso.config as c; c.write_parameter_docs()'")


def write_defaults(path: Path | None = None) -> Path:
    """Regenerate ``config/hydro_iso.yaml`` from the schema."""
    path = path or PACKAGE_ROOT / "config" / "hydro_iso.yaml"
    path.write_text(DEFAULTS_HEADER + yaml.safe_dump(defaults_document(), sort_keys=False))
    return path


def write_parameter_docs(path: Path | None = None) -> Path:
    """Regenerate ``docs/parameters.md`` from the schema (:func:`parameters_markdown`)."""
    path = path or PACKAGE_ROOT / "docs" / "parameters.md"
    path.write_text(parameters_markdown(PARAMETER_DOCS_COMMAND))
    return path
