"""Drop-and-count of invalid input, shared by the loop nodes (a mixin for rclpy nodes)."""

from __future__ import annotations

import math
import time

from hydro_iso.core.watchdog import Rejections

#: /diagnostics: periodic rate, and the least spacing of the immediate reports of a change [s]
DIAG_PERIOD_S = 1.0
DIAG_MIN_SPACING_S = 0.5
#: the periodic report waits at most this long for the loop's slack (right after the node's
#: work for a sample, ~1 ms before the next) and then goes out anyway (no loop: nothing to
#: delay).  Built and published from the timer (0.3-1 ms), it made the command of the sample
#: arriving meanwhile late once a second: a stale sample at the plant (demo, 2026-12-24: the
#: controller's and the plant's reports at 0.83/1.84/2.84 s and 2.00 s, e2e 1.25-1.33 ms, a
#: 6.2 mA step in the applied current)
DIAG_SLACK_WAIT_S = 0.05


class InputGuard:
    """A node that drops invalid messages: counts them per topic (``rejected``), logs at most
    one line per second and asks for an immediate ``/diagnostics`` report (``_diag_due``) on
    the first drop since the last report.  The node sets ``rejected`` and ``_diag_due``."""

    rejected: Rejections
    _diag_due: bool
    _diag_last: float  # time.monotonic() of the latest report (set by _publish_diagnostics)
    _diag_slack_since: float | None = None
    _diag_change_last = -math.inf  # time.monotonic() of the latest report of a change

    def _publish_diagnostics(self) -> None:
        raise NotImplementedError

    def _diagnostics_due(self, slack: bool) -> None:
        """Timer: a change is reported at once (at most every DIAG_MIN_SPACING_S, however
        recent the periodic report: a dead peer's ERROR must not wait behind it); the periodic
        report, with ``slack`` (a realtime loop running), in the loop's next slack
        (:meth:`_diagnostics_slack`) or DIAG_SLACK_WAIT_S later, else at once."""
        now = time.monotonic()
        since = now - self._diag_last
        if self._diag_due and now - self._diag_change_last >= DIAG_MIN_SPACING_S:
            self._diag_change_last = now
            self._send_diagnostics()
        elif since >= DIAG_PERIOD_S and not slack:
            self._send_diagnostics()
        elif since >= DIAG_PERIOD_S:
            if self._diag_slack_since is None:
                self._diag_slack_since = now
            elif now - self._diag_slack_since >= DIAG_SLACK_WAIT_S:
                self._send_diagnostics()

    def _diagnostics_slack(self) -> None:
        """The node has just done its work for a sample: a waiting report goes out now."""
        if self._diag_slack_since is not None:
            self._send_diagnostics()

    def _send_diagnostics(self) -> None:
        self._diag_due = False
        self._diag_slack_since = None
        self._publish_diagnostics()

    @property
    def bad_messages(self) -> int:
        """Messages dropped as invalid (all topics)."""
        return self.rejected.total

    def _reject(self, topic: str, reason: str) -> None:
        if self.rejected.total == self.rejected.reported:
            self._diag_due = True  # the first since the last report: say so at once
        self.rejected.add(topic, reason)
        self.get_logger().warning(  # type: ignore[attr-defined]
            f"ignoring {topic}: {reason}", throttle_duration_sec=1.0)
