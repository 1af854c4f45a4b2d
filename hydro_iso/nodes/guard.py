"""Drop-and-count of invalid input, shared by the loop nodes (a mixin for rclpy nodes)."""

from __future__ import annotations

from hydro_iso.core.watchdog import Rejections

#: /diagnostics: periodic rate, and the least spacing of the immediate reports of a change [s]
DIAG_PERIOD_S = 1.0
DIAG_MIN_SPACING_S = 0.5


class InputGuard:
    """A node that drops invalid messages: counts them per topic (``rejected``), logs at most
    one line per second and asks for an immediate ``/diagnostics`` report (``_diag_due``) on
    the first drop since the last report.  The node sets ``rejected`` and ``_diag_due``."""

    rejected: Rejections
    _diag_due: bool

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
