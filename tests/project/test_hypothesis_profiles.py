"""The Hypothesis profiles of tests/conftest.py: a test's count under ``ci`` is what it states, the others scale it.

Read through ``settings.get_profile``: loading another profile here would change the run's for the tests after."""

from __future__ import annotations

import pytest
from hypothesis import settings
from hypothesis_budget import CI_EXAMPLES, ci_examples, scaled


def test_ci_runs_each_test_its_stated_count() -> None:
    ci = settings.get_profile("ci")
    assert ci.max_examples == CI_EXAMPLES == 100  # what a test without settings ran before the profiles
    assert [scaled(n, ci) for n in (3, 8, 60, 300, 400)] == [3, 8, 60, 300, 400]


def test_quick_runs_a_tenth_and_never_none() -> None:
    quick = settings.get_profile("quick")
    assert quick.max_examples == 10
    # rounded up: the closed loop's 3 examples become 1, not 0 (which Hypothesis would refuse)
    assert [scaled(n, quick) for n in (3, 8, 15, 60, 300)] == [1, 1, 2, 6, 30]


def test_dev_searches_ten_times_ci() -> None:
    assert [scaled(n, settings.get_profile("dev")) for n in (3, 60)] == [30, 600]


@pytest.mark.parametrize("name", ["ci", "quick", "dev"])
def test_no_profile_has_a_deadline(name: str) -> None:
    assert settings.get_profile(name).deadline is None


def test_ci_examples_scales_the_active_profile_and_passes_the_rest_through() -> None:
    got = ci_examples(60, database=None)
    assert got.max_examples == scaled(60, settings.default) and got.database is None
