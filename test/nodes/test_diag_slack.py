"""When the loop nodes publish /diagnostics (hydro_iso.nodes.guard): a change at once, the
periodic report in the loop's slack (right after a sample's work) or after DIAG_SLACK_WAIT_S."""

from __future__ import annotations

import logging
import time

from hydro_iso.core.watchdog import Rejections
from hydro_iso.nodes import guard


class _Node(guard.InputGuard):
    def __init__(self) -> None:
        self.rejected = Rejections()
        self._diag_due = False
        self._diag_last = time.monotonic()
        self.published: list[float] = []

    def _publish_diagnostics(self) -> None:
        self._diag_last = time.monotonic()
        self.published.append(self._diag_last)

    def get_logger(self) -> logging.Logger:  # as rclpy's (accepts throttle_duration_sec)
        return _Logger()


class _Logger(logging.Logger):
    def __init__(self) -> None:
        super().__init__("test")

    def warning(self, msg: object, *args: object, **kwargs: object) -> None:
        pass


def _age(node: _Node, seconds: float) -> None:
    node._diag_last = time.monotonic() - seconds


def test_periodic_report_waits_for_the_slack() -> None:
    n = _Node()
    n._diagnostics_due(slack=True)
    assert n.published == []  # not due yet
    _age(n, guard.DIAG_PERIOD_S)
    n._diagnostics_due(slack=True)
    n._diagnostics_due(slack=True)
    assert n.published == []  # due, waiting for the loop's next slack
    n._diagnostics_slack()
    assert len(n.published) == 1
    n._diagnostics_slack()
    assert len(n.published) == 1  # nothing waiting any more


def test_periodic_report_goes_out_without_a_loop() -> None:
    n = _Node()
    _age(n, guard.DIAG_PERIOD_S)
    n._diagnostics_due(slack=False)
    assert len(n.published) == 1
    m = _Node()
    _age(m, guard.DIAG_PERIOD_S)
    m._diagnostics_due(slack=True)
    time.sleep(guard.DIAG_SLACK_WAIT_S)
    m._diagnostics_due(slack=True)  # no slack came within DIAG_SLACK_WAIT_S
    assert len(m.published) == 1


def test_a_change_is_reported_at_once() -> None:
    n = _Node()  # a periodic report just went out: the change does not wait behind it
    n._reject("/valve/commands", "NaN")
    n._diagnostics_due(slack=True)
    assert len(n.published) == 1 and not n._diag_due
    n._reject("/valve/commands", "NaN")  # the second since the report: no new request
    n._diagnostics_due(slack=True)
    assert len(n.published) == 1
    n._diag_due = True  # another change within DIAG_MIN_SPACING_S of the first: held back
    n._diagnostics_due(slack=True)
    assert len(n.published) == 1 and n._diag_due
    n._diag_change_last -= guard.DIAG_MIN_SPACING_S
    n._diagnostics_due(slack=True)
    assert len(n.published) == 2 and not n._diag_due
