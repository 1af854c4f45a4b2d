"""A rerun (``@pytest.mark.flaky``) says why in the run's summary (test/conftest.py)."""

from __future__ import annotations

from pathlib import Path

import pytest

pytest_plugins = ["pytester"]


def test_a_rerun_reports_the_failure_that_caused_it(pytester: pytest.Pytester) -> None:
    pytester.makeconftest((Path(__file__).parent / "conftest.py").read_text(encoding="utf-8"))
    pytester.makepyfile(test_once="""
        import pytest
        ATTEMPTS = []

        @pytest.mark.flaky(reruns=1, reason="measures nothing: fails on its first attempt")
        def test_fails_once():
            ATTEMPTS.append(1)
            assert len(ATTEMPTS) > 1, "first attempt: 12.5 ms late"
    """)
    result = pytester.runpytest("-p", "rerunfailures", "-p", "no:cacheprovider")
    outcomes = result.parseoutcomes()
    assert (outcomes.get("passed"), outcomes.get("rerun")) == (1, 1), outcomes
    result.stdout.fnmatch_lines(["*why tests reran*",
                                 "test_once.py::test_fails_once (call): *12.5 ms late*"])


def test_no_section_without_reruns(pytester: pytest.Pytester) -> None:
    pytester.makeconftest((Path(__file__).parent / "conftest.py").read_text(encoding="utf-8"))
    pytester.makepyfile(test_fine="def test_fine():\n    assert True\n")
    result = pytester.runpytest("-p", "rerunfailures", "-p", "no:cacheprovider")
    result.assert_outcomes(passed=1)
    assert "why tests reran" not in result.stdout.str()
