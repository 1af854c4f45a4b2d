"""Fixtures for the user's-path tests: ROS domains 221-229 (this suite's range), one per test."""

from __future__ import annotations

import itertools
import os

import pytest

# Discovery stays on this machine; set before any node process or rclpy context starts.
os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"

_DOMAINS = itertools.cycle(range(221, 230))


def next_domain() -> int:
    """A ROS domain id from this suite's range 221-229 (distinct for consecutive uses)."""
    return next(_DOMAINS)


@pytest.fixture
def domain_id() -> int:
    return next_domain()
