"""A Hypothesis test's number of examples, stated once for the ``ci`` profile and scaled by the active one.

tests/conftest.py registers the profiles (``ci``, ``quick``, ``dev``; docs/testing.md) and loads the one named by
``MRM_HYPOTHESIS_PROFILE``. A test whose examples cost what most do runs the profile's ``max_examples`` and needs
no settings of its own. One whose examples are dear (a closed loop, a compiled library's sweep) or cheap (a spec
mutation) states its count under ``ci`` with ``ci_examples(n)``: a bare ``@settings(max_examples=n)`` would pin that
count under every profile, and the quick tier would run the dearest tests in full.
"""

from __future__ import annotations

import math
from typing import Any

from hypothesis import settings

CI_EXAMPLES = 100  # the ci profile's max_examples (Hypothesis's default, what an unsettled test ran before)


def scaled(count: int, profile: settings) -> int:
    """The examples a test with ``count`` under ``ci`` runs under ``profile``: the same share of its
    ``max_examples``, rounded up (every test runs at least one generated example)."""
    return max(1, math.ceil(count * profile.max_examples / CI_EXAMPLES))


def ci_examples(count: int, **kwargs: Any) -> settings:
    """Settings that run ``count`` examples under ``ci`` and ``scaled(count, ·)`` under the active profile.
    ``kwargs`` are the other settings a test needs for a reason of its own (a health check, no example
    database)."""
    return settings(max_examples=scaled(count, settings.default), **kwargs)
