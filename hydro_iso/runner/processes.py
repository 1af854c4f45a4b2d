"""Start node executables as processes and stop them cleanly (no rclpy needed here).

Used by ``hydro-iso run`` and the multi-process tests.  A node is stopped with SIGINT (rclpy
shuts down, the node writes its log), then SIGTERM, then SIGKILL, each after a timeout.
"""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO


def executable(name: str) -> list[str]:
    """The command line of console script ``name`` (e.g. ``hydro_iso_plant``).

    Looks beside the running interpreter (the venv's ``bin/``), then on ``PATH``; falls back to
    ``python -m hydro_iso.nodes.<node>``.
    """
    beside = Path(sys.executable).parent / name
    if beside.is_file() and os.access(beside, os.X_OK):
        return [str(beside)]
    found = shutil.which(name)
    if found:
        return [found]
    node = name.removeprefix("hydro_iso_")
    return [sys.executable, "-m", f"hydro_iso.nodes.{node}"]


@dataclass
class NodeProcess:
    """One started node process; its output goes to ``log_path``."""

    name: str
    argv: list[str]
    log_path: Path
    popen: subprocess.Popen[bytes]
    _log: IO[bytes] | None = field(default=None, repr=False)

    @property
    def returncode(self) -> int | None:
        return self.popen.poll()

    def running(self) -> bool:
        return self.popen.poll() is None

    def cpu_s(self) -> float | None:
        """User + system CPU time [s] the running process has used so far (Linux /proc)."""
        try:
            fields = Path(f"/proc/{self.popen.pid}/stat").read_text().rsplit(")", 1)[1].split()
        except (OSError, IndexError):
            return None
        return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")

    def wait(self, timeout_s: float) -> int | None:
        """Wait up to ``timeout_s``; the exit code or None if still running."""
        try:
            return self.popen.wait(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            return None

    def stop(self, int_timeout_s: float = 5.0, term_timeout_s: float = 2.0) -> int:
        """SIGINT, then SIGTERM, then SIGKILL; returns the exit code."""
        for sig, timeout in ((signal.SIGINT, int_timeout_s), (signal.SIGTERM, term_timeout_s)):
            if not self.running():
                break
            self.popen.send_signal(sig)
            if self.wait(timeout) is not None:
                break
        if self.running():
            self.popen.kill()
            self.popen.wait()
        self.close_log()
        return int(self.popen.returncode)

    def close_log(self) -> None:
        if self._log is not None:
            self._log.close()
            self._log = None

    def output(self, tail_chars: int = 4000) -> str:
        """The last ``tail_chars`` characters the process wrote."""
        try:
            return self.log_path.read_text(errors="replace")[-tail_chars:]
        except OSError:
            return ""


def start(name: str, argv: Sequence[str], log_dir: Path,
          env: Mapping[str, str] | None = None) -> NodeProcess:
    """Start ``argv`` with stdout and stderr to ``log_dir/<name>.log``."""
    log_dir.mkdir(parents=True, exist_ok=True)
    log_path = log_dir / f"{name}.log"
    log = log_path.open("wb")
    popen = subprocess.Popen(list(argv), stdout=log, stderr=subprocess.STDOUT,
                             stdin=subprocess.DEVNULL, env=dict(env) if env else None)
    return NodeProcess(name, list(argv), log_path, popen, log)


def stop_all(processes: Sequence[NodeProcess], int_timeout_s: float = 5.0) -> dict[str, int]:
    """SIGINT every running process at once, then escalate per process; name -> exit code."""
    for p in processes:
        if p.running():
            p.popen.send_signal(signal.SIGINT)
    deadline = time.monotonic() + int_timeout_s
    codes = {}
    for p in processes:
        p.wait(max(deadline - time.monotonic(), 0.0))
        codes[p.name] = p.stop(int_timeout_s=0.0)
    return codes
