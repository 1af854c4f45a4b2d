"""Fixtures shared by every suite that starts ROS 2 nodes.

Each suite's ``conftest.py`` provides ``domain_id`` from its own ROS_DOMAIN_ID range, so
concurrent suites never share a domain: analysis 20-39, bag 40-59, nodes 60-99 (realtime process
test 105-109), bench 100-119, faults 120-159, replay 160-179, wire 180-199, user 221-229.
Discovery stays on this host.
"""

from __future__ import annotations

import os
import sys
from collections.abc import Iterator

import pytest

# numpy starts its BLAS thread pool at import, and hydro_iso (imported first) keeps it to one
# thread; with two, ``tune`` lands on another design (test/core/test_damping.py), so a plugin
# that imported numpy before this file would change results: refused
_NUMPY_FIRST = "numpy" in sys.modules and "OPENBLAS_NUM_THREADS" not in os.environ
import hydro_iso  # noqa: E402,F401  (hydro_iso/__init__.py)

if _NUMPY_FIRST:
    raise pytest.UsageError("numpy was imported before hydro_iso: its BLAS pool is not "
                            "single-threaded (set OPENBLAS_NUM_THREADS=1)")

os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")

#: Rerun policy (issue 10): no module gets reruns.  A test that measures the scheduler (the
#: realtime loop as processes on this 2-core machine, judged on timing or on what timing
#: spoils) may carry ``@pytest.mark.flaky(reruns=2, reruns_delay=1, reason=...)`` itself, with
#: the reason it measures the scheduler; lockstep, offline, bag and parameter tests never rerun.
#: A rerun marker without a reason is refused at collection.  (A rerun does not run a
#: module-scoped fixture again unless the fixture itself raised: a marker on a test that only
#: checks a module fixture's output is useless.)


@pytest.fixture(autouse=True)
def _keep_this_process_scheduling() -> Iterator[None]:
    """Every test leaves the test process's scheduling and CPU affinity as it found them
    (restored, with a warning naming the test): node processes started by later tests inherit
    both, and a test process left on one CPU put every later loop on one core."""
    before = os.sched_getscheduler(0), os.sched_getparam(0), os.sched_getaffinity(0)
    yield
    after = os.sched_getscheduler(0), os.sched_getparam(0), os.sched_getaffinity(0)
    if after != before:
        os.sched_setscheduler(0, before[0], before[1])
        os.sched_setaffinity(0, before[2])
        import warnings
        warnings.warn(f"the test changed this process's scheduling or CPUs: {before} -> "
                      f"{after}; restored", stacklevel=1)


#: environment variables that change how a node process started by a later test runs
_NODE_ENV_PREFIXES = ("FASTDDS_", "FASTRTPS_", "ROS_", "RMW_", "HYDRO_ISO_", "OPENBLAS_", "OMP_")


def _node_env() -> dict[str, str]:
    return {k: v for k, v in os.environ.items() if k.startswith(_NODE_ENV_PREFIXES)}


@pytest.fixture(autouse=True)
def _keep_this_process_environment() -> Iterator[None]:
    """Every test leaves the variables of :data:`_NODE_ENV_PREFIXES` as it found them (restored,
    with a warning naming the change): node processes started by later tests inherit them, and
    a ``FASTDDS_BUILTIN_TRANSPORTS=UDPv4`` left by the transport test made every later
    recorder run without the project's Fast DDS profile (2026-12-24)."""
    before = _node_env()
    yield
    after = _node_env()
    if after != before:
        for key in after.keys() - before.keys():
            del os.environ[key]
        os.environ.update(before)
        import warnings
        changed = sorted(k for k in before.keys() | after.keys()
                         if before.get(k) != after.get(k))
        warnings.warn(f"the test changed this process's environment: {changed}; restored",
                      stacklevel=1)


#: why each rerun test failed (its ``E`` lines), printed in the run's summary
RERUN_REASONS: list[str] = []


def pytest_runtest_logreport(report: pytest.TestReport) -> None:
    """Keep the failure of every rerun attempt: a fresh-clone CI log showed only ``R`` for the
    controller-restart scenario's reruns, never why (2026-12-24)."""
    outcome: str = report.outcome  # "rerun" is pytest-rerunfailures' own
    if outcome == "rerun":
        text = report.longreprtext
        errors = [line[1:].strip() for line in text.splitlines() if line.startswith("E ")]
        RERUN_REASONS.append(f"{report.nodeid} ({report.when}): "
                             f"{' '.join(errors) if errors else text[-400:]}"[:3000])


def pytest_terminal_summary(terminalreporter: pytest.TerminalReporter) -> None:
    if RERUN_REASONS:
        terminalreporter.section("why tests reran")
        for reason in RERUN_REASONS:
            terminalreporter.write_line(reason)


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    for item in items:
        for mark in item.iter_markers("flaky"):
            if not str(mark.kwargs.get("reason", "")).strip():
                raise pytest.UsageError(
                    f"{item.nodeid}: a rerun (flaky) marker needs a reason= saying why the "
                    "test measures the scheduler")


@pytest.fixture
def ros_context(domain_id: int) -> Iterator[object]:
    """A fresh, initialised rclpy Context on the suite's domain; shut down afterwards."""
    import rclpy
    from rclpy.context import Context

    ctx = Context()
    rclpy.init(context=ctx, domain_id=domain_id)
    try:
        yield ctx
    finally:
        ctx.try_shutdown()
