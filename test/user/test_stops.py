# mypy: disable-error-code="no-untyped-call"
"""Issue 9's clean stops: 50 SIGINT stops of each node of the user's path (the recorder and the
README's three loop nodes) while the loop runs: exit 0, no traceback, no FATAL line, no
"Failed to publish log message to rosout", and each loop node's timing summary at exit.

Each cycle starts the four processes (recorder first), waits until the plant's loop runs, then
stops one node alone while its peers keep running (rotating, so each node is stopped alone in a
quarter of the cycles: the case of Ctrl-C in one terminal) and the other three at once (Ctrl-C
in a launch).  Cycles run one after the other: on 2 cores a second loop would only stretch the
start-ups.
"""

from __future__ import annotations

import shutil
import time
from collections import Counter
from pathlib import Path

import pytest

from hydro_iso.runner import processes

from .harness import LOOP_NODES, README_ENV, log_problems, readme_commands, user_env, wait_for_text

pytestmark = [pytest.mark.ros, pytest.mark.slow, pytest.mark.acceptance]

CYCLES = 50
NODES = ("recorder", *LOOP_NODES)
#: each node's log line once it runs: the plant's loop, the emulated motion, the controller
#: built, the recorder taking /joint_states (the plant may start without the controller after
#: its start timeout, so each is waited for)
READY = {"plant": "loop started", "ground_emulator": "ground motion starts",
         "controller": "realtime: ", "recorder": "recording /joint_states"}
START_TIMEOUT_S = 60.0
STOP_TIMEOUT_S = 20.0  # SIGINT to exit, before SIGTERM (a loaded machine is slow to stop)
TIMING_SUMMARY = "timing: "  # each loop node's exit summary (nodes.spin.timing_report)


def test_fifty_sigint_stops_of_each_node_are_clean(domain_id: int, tmp_path: Path) -> None:
    commands = readme_commands()
    env = user_env(domain_id)
    problems: dict[str, Counter[str]] = {n: Counter() for n in NODES}
    examples: dict[str, str] = {}
    not_started = 0
    t0 = time.monotonic()
    for cycle in range(CYCLES):
        work = tmp_path / f"cycle{cycle}"
        procs = {"recorder": processes.start(
            "recorder", [*processes.executable("hydro_iso_recorder"), str(work / "bag")],
            work, env)}
        for name in LOOP_NODES:
            procs[name] = processes.start(name, commands[name], work,
                                          {**env, **README_ENV.get(name, {})})
        # every node up: the plant's loop runs (its peers are matched) and the recorder
        # records it; a SIGINT before that (Python still importing) is not a node's stop
        up = all(wait_for_text(procs[name], text, START_TIMEOUT_S)
                 for name, text in READY.items())
        time.sleep(0.3)  # the loop's traffic flows when the signal comes
        alone = NODES[cycle % len(NODES)]
        rest = [procs[n] for n in NODES if n != alone]
        codes = {alone: procs[alone].stop(int_timeout_s=STOP_TIMEOUT_S)}
        codes.update(processes.stop_all(rest, int_timeout_s=STOP_TIMEOUT_S))  # one SIGINT each
        if not up:
            not_started += 1
            shutil.rmtree(work, ignore_errors=True)
            continue
        for name, proc in procs.items():
            text = proc.output(1_000_000)
            found = log_problems(text)
            if codes[name] != 0:
                found.append(f"exit {codes[name]}")
            if name in LOOP_NODES and TIMING_SUMMARY not in text:
                found.append("no timing summary")
            for f in found:
                problems[name][f] += 1
                examples.setdefault(f"{name}: {f}", f"cycle {cycle}:\n{text[-3000:]}")
        shutil.rmtree(work, ignore_errors=True)
    elapsed = time.monotonic() - t0
    table = {n: dict(c) for n, c in problems.items()}
    print(f"{CYCLES} cycles in {elapsed:.0f} s; not up within {START_TIMEOUT_S:g} s in "
          f"{not_started} (not counted); "
          f"problems per node: {table}")
    for what, text in examples.items():  # the first output of each kind of problem
        print(f"--- {what}, {text}")
    assert not_started == 0, table
    assert all(not c for c in problems.values()), table
