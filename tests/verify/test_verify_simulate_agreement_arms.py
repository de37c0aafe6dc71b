"""verify and simulate agree on the 6-joint UR5 example and a 5-joint arm (the UR5's first five joints, the issue's
own case): the claim of tests/verify/test_verify_simulate_agreement.py. Marked slow: verify's loop conditions (the
largest stable T by bisection, per joint) take 40-75 s and a 2-s run 15-20 s per arm on one core; a module of its
own, so that pytest-xdist's --dist loadfile runs it beside the 2-joint arms. One perturbation instead of two."""

from __future__ import annotations

from pathlib import Path

import pytest
from agreement_cases import case_files, check_agreement


@pytest.fixture(scope="module")
def files(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    return case_files(tmp_path_factory.mktemp("agreement_arms"))


@pytest.mark.slow
@pytest.mark.parametrize("name", ["ur5_6_joints", "ur5_5_joints"])
def test_verify_and_simulate_agree_on_urdf_arms(name: str, files: dict[str, Path]) -> None:
    check_agreement(name, files[name], n_perturbations=1)
