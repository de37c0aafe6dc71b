"""The Hypothesis profiles of tests/conftest.py: a test's count under ``ci`` is what it states, the others scale it."""

from __future__ import annotations

import os
from collections.abc import Iterator

import pytest
from hypothesis import settings
from hypothesis_budget import CI_EXAMPLES, ci_examples


@pytest.fixture
def profile() -> Iterator[object]:
    """Loads a profile for one test and puts back the one the run chose (MRM_HYPOTHESIS_PROFILE)."""
    yield settings.load_profile
    settings.load_profile(os.environ.get("MRM_HYPOTHESIS_PROFILE", "ci"))


def test_ci_runs_each_test_its_stated_count(profile) -> None:
    profile("ci")
    assert settings.default.max_examples == CI_EXAMPLES == 100  # an unsettled test's count before the profiles
    assert [ci_examples(n).max_examples for n in (3, 8, 60, 300, 400)] == [3, 8, 60, 300, 400]


def test_quick_runs_a_tenth_and_never_none(profile) -> None:
    profile("quick")
    assert settings.default.max_examples == 10
    # rounded up: the closed loop's 3 examples become 1, not 0 (which Hypothesis would refuse)
    assert [ci_examples(n).max_examples for n in (3, 8, 15, 60, 300)] == [1, 1, 2, 6, 30]


def test_dev_searches_ten_times_ci(profile) -> None:
    profile("dev")
    assert [ci_examples(n).max_examples for n in (3, 60)] == [30, 600]


@pytest.mark.parametrize("name", ["ci", "quick", "dev"])
def test_no_profile_has_a_deadline_and_other_settings_pass_through(profile, name: str) -> None:
    profile(name)
    assert settings.default.deadline is None
    assert ci_examples(8, database=None).database is None
