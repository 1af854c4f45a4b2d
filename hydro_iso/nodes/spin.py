# mypy: disable-error-code="no-untyped-call"
"""The one ``main()`` of every loop node: set the process up, init, build, spin, shut down.

Process set-up, done by the node process itself so that a plain ``ros2 run`` gives the same
loop as ``hydro-iso run`` (which sets none of it):

* **Scheduling** by role: the process runs ``SCHED_FIFO`` at :data:`ROLE_RT_PRIORITY` (plant,
  the loop's clock, highest; then controller, then ground emulator) from before
  ``rclpy.init``, so the middleware's threads, the executor and the deadline thread all have it;
  the recorder and the player stay at normal scheduling, so they never take a core the loop
  needs.  The ``rt_priority`` parameter (read-only, 0-99, 0 = normal scheduling) overrides the
  role's priority (every thread of the process is then moved); ``HYDRO_ISO_RT_PRIORITY=N`` in
  the environment sets the default of every node at once.  Without the permission (no root,
  no ``CAP_SYS_NICE``, ``ulimit -r`` 0) the node logs one warning and runs normally.
* **CPUs** by role (:func:`role_cpus`, the ``cpus`` parameter, read-only): at SCHED_FIFO on 2
  or more CPUs the plant runs on the last CPU, the recorder (below every loop thread) on the
  first; the controller and the ground emulator may use any (see :func:`role_cpus` for what
  that changed).
* **Transport**: a realtime node uses Fast DDS's UDPv4 transport only, never shared memory
  (see :data:`REALTIME_TRANSPORTS`): unless ``FASTDDS_BUILTIN_TRANSPORTS`` or
  ``FASTRTPS_DEFAULT_PROFILES_FILE`` is set, it sets ``FASTDDS_BUILTIN_TRANSPORTS=UDPv4``, and
  under ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` (where rmw_fastrtps installs its own
  shared-memory + UDP transports and ignores that variable) it keeps discovery on this host with
  a Fast DDS profile of its own instead (:func:`localhost_udp_profile`: UDPv4 on 127.0.0.1 only,
  127.0.0.1 as the initial peer, no multicast) and sets the range to ``SYSTEM_DEFAULT`` so the
  profile applies.  A lockstep node (``mode: lockstep`` by ``-p`` or a ``--params-file``, read
  from the command line before ``rclpy.init``, when the transport is chosen) keeps the default
  shared memory.

Every executor call has a timeout (an EventsExecutor call without one busy-loops and ignores
signals).  SIGINT and SIGTERM are handled here, not by rclpy: the handler only sets a flag, the
spin loop ends at its next timeout (<= 0.1 s), the node is closed (its loop thread joined, its
log written) and its timing summary logged while the context is still valid, and only then is
rclpy shut down.  (With rclpy's handlers the context was shut down under running callbacks:
``[FATAL] ... Exception in 'subscriptions' callback`` with a traceback, and "Failed to publish
log message to rosout: publisher's context is invalid" for every line logged at exit.)

Garbage collection (``HYDRO_ISO_GC``): ``freeze`` (default) moves the start-up heap to the
permanent generation once the node is built (and :class:`~hydro_iso.nodes.timing.DeadlineLoop`
again when its loop starts), so the collector never rescans it; ``manual`` also disables the
automatic collector and runs a young-generation collection every ``GC_PERIOD_S`` from the
executor; ``default`` leaves Python's collector alone (for comparisons).
"""

from __future__ import annotations

import gc
import hashlib
import inspect
import os
import re
import signal
import sys
import tempfile
import threading
from collections.abc import Callable, Iterator, Mapping, MutableMapping, Sequence
from contextlib import contextmanager, suppress
from dataclasses import dataclass, replace
from pathlib import Path
from types import FrameType
from typing import Any, Protocol

import rclpy
import yaml
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.experimental.events_executor import EventsExecutor
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions
from rclpy.utilities import ok, remove_ros_args, try_shutdown

from hydro_iso.config import ConfigError, read_yaml, ros_parameters
from hydro_iso.core.params import ParameterError, ProcessParams, cpu_list
from hydro_iso.nodes.params import NodeParameterError, SchemaMixin
from hydro_iso.nodes.timing import PeriodStats, freeze_heap, steady_clock

SPIN_TIMEOUT_S = 0.1

try:
    from rclpy._rclpy_pybind11 import RCLError as RCLError  # (the recorder's too)
except ImportError:  # pragma: no cover - other rclpy builds
    RCLError = RuntimeError


class RosArgumentsError(ValueError):
    """rcl refused the command line's ROS arguments (a ``--params-file`` that does not exist or
    does not parse, a malformed ``-p`` or ``-r``)."""

    def __init__(self, err: Exception) -> None:
        reason = re.sub(r",? at \S+:\d+", "", str(err)).strip()  # rcl's source locations
        super().__init__(f"ROS arguments refused: {reason}")


def strip_ros_args(argv: Sequence[str]) -> list[str]:
    """``rclpy.utilities.remove_ros_args(argv)``, refusing bad ROS arguments on one line.

    Raises:
        RosArgumentsError: rcl could not parse them.
    """
    try:
        return list(remove_ros_args(list(argv)))
    except RCLError as err:
        raise RosArgumentsError(err) from err


def init_ros(args: Sequence[str] | None, **kwargs: Any) -> None:
    """``rclpy.init(args=args, **kwargs)``; a refused argument raises :class:`RosArgumentsError`
    with rcl's reason on one line (without its source locations), not rclpy's traceback.

    Raises:
        RosArgumentsError: rcl could not parse the ROS arguments.
    """
    try:
        rclpy.init(args=list(args) if args else None, **kwargs)
    except RCLError as err:
        raise RosArgumentsError(err) from err

#: Fast DDS transports. Realtime runs use UDPv4 only.  With shared memory (what rmw_fastrtps
#: sets up under ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST) the plant's loop thread stopped for
#: 334 ms, each time the same, when a new participant (``ros2 param``, ``ros2 topic echo``)
#: joined, in 3 of 5 poked runs (142 ms once); none over UDPv4 in 6 (plant period max 6-8 ms;
#: issue 9).  It also held the plant's writer for its 1 s port health
#: check when the controller process was killed.  UDP on loopback costs no more CPU here.
#: Lockstep keeps shared memory: over UDP its many small reliable round trips fall from ~2500
#: to ~180 steps/s.
TRANSPORTS_ENV = "FASTDDS_BUILTIN_TRANSPORTS"
PROFILES_ENV = "FASTRTPS_DEFAULT_PROFILES_FILE"
RANGE_ENV = "ROS_AUTOMATIC_DISCOVERY_RANGE"
STATIC_PEERS_ENV = "ROS_STATIC_PEERS"
REALTIME_TRANSPORTS = "UDPv4"
#: rmw_fastrtps's LOCALHOST set-up tries this many participant ports on 127.0.0.1
LOCALHOST_PEERS_RANGE = 32
#: how often a participant with this project's profile announces itself [ns] (Fast DDS: 3 s).
#: A participant that joins answers the others' replies to its first announcements only
#: sometimes (seen on the wire: the recorder's reply 1 ms after a new ground emulator's first
#: announcement, the recorder's heartbeats and acknacks over the next second, all unanswered);
#: the pair then met at the older one's next announcement.  At 3 s the recorder took the
#: ground emulator's topics 2.1-2.9 s after its start in 15 of 21 trials (a bag without the
#: first ~2 s of a node started last); at 0.5 s within 0.14-0.83 s in 14 of 14.  Cost: one
#: announcement to each of the LOCALHOST_PEERS_RANGE ports twice a second.
ANNOUNCEMENT_PERIOD_NS = 500_000_000
#: UDP receive buffer of the recorder's sockets [B] (capped at ``net.core.rmem_max``).  With the
#: OS default (212992 B, a few hundred datagrams, ~30 ms of a realtime run's traffic) the
#: recorder, starved behind the SCHED_FIFO loop, overflowed it (the kernel's RcvbufErrors) and
#: lost samples that the KEEP_LAST 10 writers could no longer retransmit.
RECORDER_RECEIVE_BUFFER_BYTES = 4 * 1024 * 1024
RT_PRIORITY_ENV = "HYDRO_ISO_RT_PRIORITY"
#: SCHED_FIFO priority of each loop node's process by role.  The plant is the loop's clock (as
#: hardware would be) and above the others; the controller is on the critical path (it must
#: answer sample k before sample k+1); the ground emulator publishes its samples 0.5 ms ahead.
#: The recorder runs below every loop thread but above normal processes: at normal scheduling,
#: behind three SCHED_FIFO loop nodes on 2 cores, it lost 19-81 % of /joint_states whenever
#: anything else ran (its readers' queues overflow).  Roles not listed (player) run with normal
#: scheduling.
ROLE_RT_PRIORITY: Mapping[str, int] = {"plant": 30, "controller": 28, "ground_emulator": 26,
                                       "recorder": 20}
RT_PRIORITY_PARAM = "rt_priority"
CPUS_PARAM = "cpus"
EXECUTOR_ENV = "HYDRO_ISO_EXECUTOR"  # events (default) | single, for comparisons
GC_ENV = "HYDRO_ISO_GC"  # freeze (default) | manual | default
GC_PERIOD_S = 0.1
GC_POLICIES = ("freeze", "manual", "default")


class LoopNode(Protocol):
    """What :func:`run_node` needs of a node besides being a Node."""

    @property
    def finished(self) -> bool:
        """True when the node has done its work (e.g. the plant after ``duration_s``)."""
        ...

    def close(self) -> None:
        """Stop threads and write logs; safe to call twice."""
        ...


def spin_until(executor: rclpy.executors.Executor, done: Callable[[], bool],
               context: rclpy.context.Context | None = None,
               timeout_sec: float = SPIN_TIMEOUT_S) -> None:
    """Spin (with a timeout per call) until ``done()`` or the context shuts down."""
    alive = context.ok if context is not None else ok
    while alive() and not done():
        try:
            executor.spin_once(timeout_sec=timeout_sec)
        except RuntimeError:
            # EventsExecutor: a message taken while SIGINT shuts the context down fails to
            # convert ("Unable to convert call argument '0' to Python object"); only a
            # shutdown race if the context is gone
            if alive():
                raise
            break


def set_realtime_priority(priority: int) -> str | None:
    """Make the calling thread (and the threads it creates later) SCHED_FIFO ``priority``.

    Returns None on success, else the reason (e.g. no permission).
    """
    if priority <= 0:
        return "not requested"
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
    except (OSError, AttributeError) as err:
        return f"SCHED_FIFO {priority} not possible: {err}"
    return None


def process_threads() -> list[int]:
    """The thread ids of this process (``[0]``, the calling thread, if /proc is unreadable)."""
    try:
        return [int(t) for t in os.listdir("/proc/self/task")]
    except OSError:
        return [0]


@contextmanager
def thread_scheduling_kept() -> Iterator[None]:
    """Restore the calling thread's scheduling policy, priority and CPU affinity on exit; what
    it sets meanwhile is inherited by the threads it starts (e.g. the middleware's)."""
    before = os.sched_getscheduler(0), os.sched_getparam(0), os.sched_getaffinity(0)
    try:
        yield
    finally:
        with suppress(OSError):
            os.sched_setscheduler(0, before[0], before[1])
            os.sched_setaffinity(0, before[2])


def set_process_priority(priority: int) -> str | None:
    """Every thread of this process SCHED_FIFO ``priority`` (0: normal scheduling).

    Returns None on success, else the reason (the threads already moved keep the new policy).
    """
    policy = os.SCHED_FIFO if priority > 0 else os.SCHED_OTHER
    for tid in process_threads():
        try:
            os.sched_setscheduler(tid, policy, os.sched_param(max(priority, 0)))
        except ProcessLookupError:  # the thread ended meanwhile
            continue
        except (OSError, AttributeError) as err:
            return f"SCHED_FIFO {priority} not possible: {err}"
    return None


def default_rt_priority(role: str, env: Mapping[str, str] | None = None) -> int:
    """The SCHED_FIFO priority a ``role`` process starts with: ``HYDRO_ISO_RT_PRIORITY`` if the
    environment sets it, else :data:`ROLE_RT_PRIORITY` (0 for other roles).

    Raises:
        ValueError: the environment's value is not an integer in 0-99.
    """
    env = os.environ if env is None else env
    text = env.get(RT_PRIORITY_ENV, "").strip()
    if not text:
        return ROLE_RT_PRIORITY.get(role, 0)
    try:
        value = int(text)
    except ValueError:
        value = -1
    if not 0 <= value <= 99:
        raise ValueError(f"{RT_PRIORITY_ENV}={text!r}: expected an integer in 0-99 "
                         "(0: normal scheduling)")
    return value


def _ros_arg_sections(argv: Sequence[str]) -> list[str]:
    """The words inside ``--ros-args`` ... [``--``] sections of ``argv``."""
    out: list[str] = []
    inside = False
    for word in argv:
        if word == "--ros-args":
            inside = True
        elif word == "--" and inside:
            inside = False
        elif inside:
            out.append(word)
    return out


def requested_parameter(argv: Sequence[str], node_name: str, name: str) -> Any:
    """The value the command line gives parameter ``name`` of node ``node_name`` (``-p``
    overrides, which win, then ``--params-file`` files in order, ``/**`` and the node's own
    section), or None.  For choices that must be made before ``rclpy.init`` (the transport);
    the node declares and validates the parameter itself later."""
    words = _ros_arg_sections(argv)
    node = node_name
    for i, word in enumerate(words[:-1]):  # -r [node:]__node:=NAME renames the node
        if word in ("-r", "--remap"):
            key, sep, value = words[i + 1].partition(":=")
            if sep and key.rpartition(":")[2] in ("__node", "__name"):
                node = value
    from_files: Any = None
    from_p: Any = None
    for i, word in enumerate(words[:-1]):
        arg = words[i + 1]
        if word == "--params-file":
            try:
                values = ros_parameters(read_yaml(Path(arg)), node)
            except ConfigError:
                continue  # rclpy reports the bad file itself
            if name in values:
                from_files = values[name]
        elif word in ("-p", "--param"):
            key, sep, text = arg.partition(":=")
            target, _, pname = key.rpartition(":")
            if sep and pname == name and target in ("", node):
                try:
                    from_p = yaml.safe_load(text)
                except yaml.YAMLError:
                    from_p = text
    return from_p if from_p is not None else from_files


@dataclass(frozen=True)
class ProcessSetup:
    """What :func:`prepare_process` did: the priority applied (0: normal), why not if it could
    not, and the Fast DDS transports chosen (None: the environment's or Fast DDS's default)."""

    role: str
    priority: int
    problem: str | None
    transports: str | None
    allowed_cpus: frozenset[int] = frozenset()
    """the CPUs the process was allowed to use when it started"""
    cpus: frozenset[int] | None = None
    """the CPUs it was pinned to (None: not pinned)"""

    @property
    def fifo(self) -> bool:
        return self.priority > 0 and self.problem is None

    def describe(self) -> str:
        sched = f"SCHED_FIFO {self.priority}" if self.fifo else "normal scheduling"
        transports = self.transports or os.environ.get(TRANSPORTS_ENV) or "Fast DDS default"
        cpus = (f"CPUs {','.join(map(str, sorted(self.cpus)))}" if self.cpus is not None
                else "any CPU")
        return f"process: {sched} ({self.role}), {cpus}, transports {transports}"


# Why the plant and the recorder share the last CPU (``hydro-iso bench --only realtime_1khz
# --seconds 10``, 2 cores, a nice 19 optimiser and tests beside it, load 2-7, alternating runs;
# offline isolation 63.1 %):
#
# * unpinned: isolation 43.2/53.9/34.1 %, recorder drops 744/2786/4263, e2e p99 6.3-8.4 ms,
#   CPU 168-176 % (the plant alone: 76-83 %, its threads migrating between the cores);
# * plant on CPU 1, controller and ground emulator on CPU 0: 0 drops in 9 runs, CPU 143-162 %,
#   but isolation 38-58 %: the ground emulator, lowest on CPU 0, fell behind by 20+ samples
#   (command generator restarts) and with a driver in the plant's place it starved (the
#   controller reported it silent);
# * plant and recorder on CPU 1, controller and ground emulator free: 59.0/61.0/59.3 %,
#   0 drops, e2e p99 1.4-1.8 ms, CPU 149-152 % (recorder 13-18 % instead of 27 %).
#
# The recorder on the first CPU instead (2026-12-24, 20 s runs, alternating, quiet machine):
# on the plant's CPU it lost 1018-75 681 messages in 8 of 12 runs, in 0 of 6 here.  Its CPU
# was full (perf sched: the plant 55-62 %, the recorder's take thread 11-28 %, controller and
# ground emulator threads visiting ~10 %, loopback softirq), so the recorder's receive thread,
# the lowest thread there and pinned, waited 80 % of the time it was runnable; its UDP socket
# filled to the 8 MB limit for seconds and overflowed.  On CPU 0 it is still the lowest, but the
# controller and the ground emulator, free to move, go to the plant's CPU when the recorder
# holds CPU 0, so the two cores' idle time serves it.  Isolation 62.4-63.2 % (62.1-63.5 %
# before), plant on time 99.92-100 %, recorder 26-28 % of a core (21-24 % before).
#
# The plant and the controller on one CPU was worse than unpinned (e2e p99 15 ms): the
# controller answers while the plant publishes.


def role_cpus(role: str, allowed: frozenset[int], fifo: bool) -> frozenset[int] | None:
    """The CPUs of ``cpus: auto``: the plant on the last CPU, the recorder (below every loop
    thread) on the first (why: the comment above); None: no pinning (fewer than 2 CPUs, normal
    scheduling, or a role that may run anywhere: the controller, the ground emulator)."""
    if not fifo or len(allowed) < 2 or role not in ("plant", "recorder"):
        return None
    return frozenset({min(allowed) if role == "recorder" else max(allowed)})


def resolve_cpus(text: str, role: str, allowed: frozenset[int], fifo: bool
                 ) -> frozenset[int] | None:
    """The ``cpus`` parameter's value as a set of CPUs (None: not pinned).

    Raises:
        ParameterError: not a CPU list, or CPUs this process may not use.
    """
    cpus = cpu_list(text)
    if text.strip() == "auto":
        return role_cpus(role, allowed, fifo)
    if cpus is None:
        return None
    if not cpus <= allowed:
        raise ParameterError(
            f"{CPUS_PARAM} = {text!r}: this process may run on CPUs "
            f"{','.join(map(str, sorted(allowed)))} only")
    return cpus


def set_process_cpus(cpus: frozenset[int]) -> None:
    """Every thread of this process (and the threads it starts later) on ``cpus``."""
    for tid in process_threads():
        try:
            os.sched_setaffinity(tid, cpus)
        except ProcessLookupError:  # the thread ended meanwhile
            continue


def localhost_udp_profile(shared_memory: bool = False, receive_buffer_bytes: int = 0) -> str:
    """A Fast DDS XML profile (the default participant profile) equal to rmw_fastrtps's
    ``LOCALHOST`` discovery but with UDPv4 on 127.0.0.1 as the only transport: no multicast,
    127.0.0.1 as the initial peer over as many participant ports as rmw_fastrtps tries, so it
    finds and is found by every participant of this host that uses ``LOCALHOST``; announced
    every :data:`ANNOUNCEMENT_PERIOD_NS`.

    Args:
        shared_memory: also the shared-memory transport (as rmw_fastrtps's own set-up).
        receive_buffer_bytes: the UDP sockets' receive buffer (0: the OS default).
    """
    lo = "<locator><udpv4><address>127.0.0.1</address></udpv4></locator>"
    buffer = (f"\n      <receiveBufferSize>{receive_buffer_bytes}</receiveBufferSize>"
              if receive_buffer_bytes > 0 else "")
    shm_descriptor = ("""
    <transport_descriptor>
      <transport_id>hydro_iso_shm</transport_id>
      <type>SHM</type>
    </transport_descriptor>""" if shared_memory else "")
    shm_use = "<transport_id>hydro_iso_shm</transport_id>" if shared_memory else ""
    sec, nsec = divmod(ANNOUNCEMENT_PERIOD_NS, 1_000_000_000)
    return f"""<?xml version="1.0" encoding="UTF-8" ?>
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <transport_descriptors>{shm_descriptor}
    <transport_descriptor>
      <transport_id>hydro_iso_udp_localhost</transport_id>
      <type>UDPv4</type>
      <interfaceWhiteList><address>127.0.0.1</address></interfaceWhiteList>
      <maxInitialPeersRange>{LOCALHOST_PEERS_RANGE}</maxInitialPeersRange>{buffer}
    </transport_descriptor>
  </transport_descriptors>
  <participant profile_name="hydro_iso_udp_localhost" is_default_profile="true">
    <rtps>
      <userTransports>{shm_use}<transport_id>hydro_iso_udp_localhost</transport_id></userTransports>
      <useBuiltinTransports>false</useBuiltinTransports>
      <builtin>
        <discovery_config>
          <leaseAnnouncement><sec>{sec}</sec><nanosec>{nsec}</nanosec></leaseAnnouncement>
        </discovery_config>
        <metatrafficUnicastLocatorList>{lo}</metatrafficUnicastLocatorList>
        <initialPeersList>{lo}</initialPeersList>
      </builtin>
    </rtps>
  </participant>
</profiles>
"""


def write_localhost_udp_profile(folder: Path | None = None, shared_memory: bool = False,
                                receive_buffer_bytes: int = 0) -> Path:
    """:func:`localhost_udp_profile` in a file named after its content (written atomically)."""
    text = localhost_udp_profile(shared_memory, receive_buffer_bytes)
    digest = hashlib.sha1(text.encode()).hexdigest()[:12]
    folder = Path(tempfile.gettempdir()) if folder is None else folder
    path = folder / f"hydro_iso_fastdds_localhost_{digest}.xml"
    if not path.is_file() or path.read_text(encoding="utf-8") != text:
        tmp = path.with_name(f"{path.name}.{os.getpid()}.tmp")
        tmp.write_text(text, encoding="utf-8")
        os.replace(tmp, path)
    return path


def max_receive_buffer_bytes(wanted: int = RECORDER_RECEIVE_BUFFER_BYTES) -> int:
    """``wanted``, or the kernel's ``net.core.rmem_max`` if that is smaller (Fast DDS fails a
    transport whose buffer the kernel caps); 0 if it cannot be read."""
    try:
        limit = int(Path("/proc/sys/net/core/rmem_max").read_text().split()[0])
    except (OSError, ValueError, IndexError):
        return 0
    return min(wanted, limit)


def _user_chose_transports(env: Mapping[str, str]) -> bool:
    """The environment picks the transports itself (a variable or a profile file)."""
    return bool(env.get(TRANSPORTS_ENV) or env.get(PROFILES_ENV))


def _localhost_profile_applies(env: Mapping[str, str]) -> bool:
    """``LOCALHOST`` discovery without static peers: the case our own profile stands in for."""
    return env.get(RANGE_ENV, "").strip() == "LOCALHOST" and not env.get(STATIC_PEERS_ENV)


def _use_profile(env: MutableMapping[str, str], path: Path) -> None:
    """Make ``path`` the default participant profile, with the range that lets it apply."""
    env[PROFILES_ENV] = str(path)
    env[RANGE_ENV] = "SYSTEM_DEFAULT"


def choose_recorder_transports(env: MutableMapping[str, str]) -> str | None:
    """Under ``LOCALHOST`` (and unless the environment chooses transports or a profile), the
    recorder's participant is rmw_fastrtps's own (shared memory + UDP on this host) with a UDP
    receive buffer of :data:`RECORDER_RECEIVE_BUFFER_BYTES`; returns what was chosen."""
    if _user_chose_transports(env) or not _localhost_profile_applies(env):
        return None
    size = max_receive_buffer_bytes()
    if size <= 0:
        return None
    _use_profile(env, write_localhost_udp_profile(shared_memory=True, receive_buffer_bytes=size))
    return f"SHM + UDPv4 on 127.0.0.1 (LOCALHOST), UDP receive buffer {size} B"


def choose_transports(mode: Any, env: MutableMapping[str, str]) -> str | None:
    """Set ``env`` up so that a realtime node uses UDPv4 only (see the module docstring);
    returns what was chosen (None: left to the environment or to Fast DDS)."""
    if mode == "lockstep" or _user_chose_transports(env):
        return None
    if _localhost_profile_applies(env):
        _use_profile(env, write_localhost_udp_profile())
        return f"{REALTIME_TRANSPORTS} on 127.0.0.1 (LOCALHOST)"
    env[TRANSPORTS_ENV] = REALTIME_TRANSPORTS
    return REALTIME_TRANSPORTS


def prepare_process(role: str, argv: Sequence[str]) -> ProcessSetup:
    """Before ``rclpy.init``: this process's SCHED_FIFO priority by role and its Fast DDS
    transports (see the module docstring).

    Raises:
        ValueError: ``HYDRO_ISO_RT_PRIORITY`` is not an integer in 0-99.
    """
    priority = default_rt_priority(role)
    problem = set_realtime_priority(priority) if priority > 0 else None
    transports = choose_transports(requested_parameter(argv, role, "mode"), os.environ)
    allowed = frozenset(os.sched_getaffinity(0))
    setup = ProcessSetup(role, priority, problem, transports, allowed)
    text = requested_parameter(argv, role, CPUS_PARAM)
    try:
        cpus = resolve_cpus(text if isinstance(text, str) else "auto", role, allowed,
                            setup.fifo)
    except ParameterError:
        return setup  # the node declares the parameter and reports it
    if cpus is not None:  # before rclpy.init: every thread started later inherits it
        set_process_cpus(cpus)
    return replace(setup, cpus=cpus)


class StopRequest:
    """SIGINT/SIGTERM handlers that only record the request (no exception in a callback, no
    context shut down under running callbacks); :meth:`install` returns self."""

    def __init__(self) -> None:
        self.event = threading.Event()
        self.signum: int | None = None
        self._previous: dict[int, Any] = {}

    def install(self) -> StopRequest:
        for sig in (signal.SIGINT, signal.SIGTERM):
            self._previous[sig] = signal.signal(sig, self._handle)
        return self

    def uninstall(self) -> None:
        """The handlers from before :meth:`install` again (for code that runs inside another
        program, e.g. ``hydro-iso record`` in a test process)."""
        for sig, handler in self._previous.items():
            signal.signal(sig, handler)
        self._previous.clear()

    def _handle(self, signum: int, frame: FrameType | None) -> None:
        self.signum = signum
        self.event.set()

    def is_set(self) -> bool:
        return self.event.is_set()


def make_executor(kind: str = "events", context: rclpy.context.Context | None = None
                  ) -> rclpy.executors.Executor:
    """``events`` (rclpy's EventsExecutor, the default: about half the latency and a third of
    the CPU of the single-threaded one here) or ``single`` (SingleThreadedExecutor)."""
    if kind == "single":
        return SingleThreadedExecutor(context=context)
    if kind != "events":
        raise ValueError(f"{EXECUTOR_ENV}={kind!r}: expected 'events' or 'single'")
    return EventsExecutor(context=context)


def apply_gc_policy(node: Node, policy: str) -> None:
    """``freeze``, ``manual`` or ``default`` (see the module docstring)."""
    if policy not in GC_POLICIES:
        raise ValueError(f"{GC_ENV}={policy!r}: expected one of {', '.join(GC_POLICIES)}")
    if policy == "default":
        return
    freeze_heap()
    if policy == "manual":
        gc.disable()
        node.create_timer(GC_PERIOD_S, lambda: gc.collect(0), clock=steady_clock())


def timing_report(node: Node) -> list[str]:
    """The exit summary: one line per loop statistics the node keeps (``stats``) and the
    end-to-end latency if the node reports it (``timing_summary()``)."""
    lines = []
    stats = getattr(node, "stats", None)
    if isinstance(stats, PeriodStats):
        lines.append(f"timing: {stats.snapshot().summary_line()}")
    summary = getattr(node, "timing_summary", None)
    if callable(summary):
        t = summary()
        if "e2e_p50_us" in t:
            lines.append(f"e2e latency (sample -> command at the plant) p50/p99/max "
                         f"{t['e2e_p50_us']:.0f}/{t['e2e_p99_us']:.0f}/{t['e2e_max_us']:.0f} us"
                         f", answered {100 * t['e2e_answered']:.1f} %")
    return lines


def role_of(make: Callable[..., Any]) -> str:
    """A node class's role: the default of its ``node_name`` argument (``plant``, ...)."""
    try:
        param = inspect.signature(make).parameters.get("node_name")
    except (TypeError, ValueError):
        param = None
    default = param.default if param is not None else None
    return default if isinstance(default, str) else "node"


def declare_rt_priority(node: Node, setup: ProcessSetup) -> None:
    """Declare the read-only ``rt_priority`` parameter (default: what the process started
    with), move every thread of the process to it if it differs, and log the set-up.

    Raises:
        NodeParameterError: the value is not an integer in 0-99.
    """
    if isinstance(node, SchemaMixin):
        params = node.declare_schema(ProcessParams,
                                     defaults={RT_PRIORITY_PARAM: setup.priority})
        value, cpus_text = params.rt_priority, params.cpus
    else:
        value = int(node.declare_parameter(RT_PRIORITY_PARAM, setup.priority).value)
        cpus_text = "auto"
    problem = setup.problem
    if value != setup.priority or (value > 0 and problem is None):
        # also the threads started before (e.g. numpy's BLAS threads at import)
        problem = set_process_priority(value)
        setup = replace(setup, priority=value, problem=problem)
    if problem is not None and value > 0:
        node.get_logger().warning(f"{problem}; running with normal scheduling")
    allowed = setup.allowed_cpus or frozenset(os.sched_getaffinity(0))
    try:
        cpus = resolve_cpus(cpus_text, setup.role, allowed, setup.fifo)
    except ParameterError as err:
        raise NodeParameterError(str(err)) from None
    set_process_cpus(allowed if cpus is None else cpus)  # also threads started since
    setup = replace(setup, allowed_cpus=allowed, cpus=cpus)
    node.get_logger().info(setup.describe())


def run_node(make: Callable[[], Node], args: Sequence[str] | None = None,
             role: str | None = None) -> int:
    """Set the process up (:func:`prepare_process`), init rclpy with ``args`` (argv incl.
    ``--ros-args``), build the node, spin until SIGINT/SIGTERM or the node is finished, close
    it, log its timing summary, shut down.

    Returns 0 (also when stopped by a signal), or 2 if the node's parameters are invalid (the
    message goes to stderr).
    """
    stop = StopRequest().install()
    argv = list(args) if args is not None else list(sys.argv)
    role = role or role_of(make)
    try:
        setup = prepare_process(role, argv)
    except ValueError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    gc_policy = os.environ.get(GC_ENV, "freeze") or "freeze"
    if gc_policy not in GC_POLICIES:
        print(f"error: {GC_ENV}={gc_policy!r}: expected one of {', '.join(GC_POLICIES)}",
              file=sys.stderr)
        return 2
    try:
        init_ros(argv, signal_handler_options=SignalHandlerOptions.NO)
    except RosArgumentsError as err:
        print(f"error: {role}: {err}", file=sys.stderr)
        return 2
    try:
        node = make()
        declare_rt_priority(node, setup)
    except (NodeParameterError, ConfigError, ValueError) as err:
        print(f"error: {err}", file=sys.stderr)
        try_shutdown()
        return 2
    executor = make_executor(os.environ.get(EXECUTOR_ENV, "events"))
    executor.add_node(node)
    apply_gc_policy(node, gc_policy)
    loop: LoopNode | None = node if hasattr(node, "finished") else None  # type: ignore[assignment]
    try:
        spin_until(executor, lambda: stop.is_set() or (loop is not None and loop.finished))
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if loop is not None:
            loop.close()
        if ok():
            for line in timing_report(node):
                node.get_logger().info(line)
        executor.shutdown(timeout_sec=1.0)
        node.destroy_node()
        try_shutdown()
    return 0
