"""verify and simulate agree (issue 22): on a set of arms (tests/agreement_cases.py), when the simulation loses
tracking or misses the paper's steady |e| bound, some required condition other than T1a/T1b is not PROVED —
equivalently, when every required condition other than T1a/T1b is PROVED, the simulation tracks.

"Tracks" here: no divergence, and |e| < 2e-3 rad (the paper's steady bound of the proposed method, Section IV)
on every joint over 1 s <= t < 2 s of a 2-s run (past the start-up transient, before the first collision pulse
at 2 s). Each run is one draw of a chaotic loop (tests/closed_loop_cases.py): the arms with every condition
PROVED are run on this machine's parameters and on 1-4 ulp perturbations, and must track on all. The variants
built to violate must be not PROVED and must indeed lose the band (so the claim is not vacuous here).

Left out of the claim, and why:

* T1a/T1b: DISPROVED on every shipped spec (docs/conditions.md §1); the arms track in spite of them.
* the paper's steady |ė| bound 1e-3 rad/s: Q's steady |ė| floor (docs/conditions.md §8) predicts that the
  encoders alone can exceed it on every arm here (a prediction, not a verdict): missing it breaks the paper's
  assumption of exact measurements, not a condition of verify. The test asserts that prediction.
* a not-PROVED arm that tracks is allowed (the conditions are sufficient, not necessary): the quantisation
  condition bounds every admissible error sequence, so it can be DISPROVED where the real quantiser's errors
  do not chatter (docs/conditions.md §8).
"""

from __future__ import annotations

from pathlib import Path

import pytest
from agreement_cases import case_files, check_agreement

TWO_JOINT = ("reference", "paper", "coarse_encoder_12bit_seed3", "slow_sample_1ms", "high_gain_beta_x6")


@pytest.fixture(scope="module")
def files(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    return case_files(tmp_path_factory.mktemp("agreement"))


@pytest.mark.slow
@pytest.mark.parametrize("name", TWO_JOINT)
def test_verify_and_simulate_agree(name: str, files: dict[str, Path]) -> None:
    check_agreement(name, files[name])
