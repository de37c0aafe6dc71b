"""The recorded step campaign of the fuzz harness (fuzz/campaign.py; docs/reliability.md, "Step campaign").

The campaign itself (>= 10^7 checked flat-API steps per precision, several minutes) is a documented
command, not part of the suite; this checks that its record belongs to the committed generated C and
harness (sha256, as docs/eva/ does), that it reached the target with 0 findings, that the degraded step
and every branch of its rule were exercised, and that docs/reliability.md shows the record.
"""

from __future__ import annotations

import hashlib
import importlib.util
import json
import sys
from types import ModuleType

import pytest
from tests_paths import ROOT

pytestmark = [pytest.mark.cli]

RECORD = ROOT / "docs" / "fuzz" / "campaign.json"


def load_campaign() -> ModuleType:
    spec = importlib.util.spec_from_file_location("mrm_fuzz_campaign", ROOT / "fuzz" / "campaign.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    spec.loader.exec_module(module)
    return module


def test_record_is_for_the_committed_c_and_harness() -> None:
    rec = json.loads(RECORD.read_text())
    campaign = load_campaign()
    # a new harness file or generated source not in the record makes it stale as well
    assert set(rec["sha256"]) == set(campaign.digests()), "python fuzz/campaign.py --write"
    for path, digest in rec["sha256"].items():
        actual = hashlib.sha256((ROOT / path).read_bytes()).hexdigest()
        assert actual == digest, f"{path} changed after the last campaign: nice -n 10 python fuzz/campaign.py --write"


def test_record_reached_the_target_with_no_finding() -> None:
    rec = json.loads(RECORD.read_text())
    assert rec["findings"] == 0 and not rec["finding_logs"]
    assert rec["target_steps_per_precision"] >= 10**7
    for precision in ("double", "float32"):
        s = rec["steps"][precision]
        assert s["total"] == s["aci_step"] + s["aci_step_degraded"] >= rec["target_steps_per_precision"], precision
        assert s["aci_step_degraded"] > 0.2 * s["total"], precision  # the degraded step is fuzzed, not a token
    assert min(rec["degraded_torques_checked"].values()) > 0, rec["degraded_torques_checked"]
    for precision in ("double", "float32"):  # the prepared step: run, and refused when stale
        s = rec["prepared_steps"][precision]
        assert s["aci_step_prepared"] > s["stale_refused"] > 0, precision


def test_reliability_page_shows_the_record() -> None:
    assert load_campaign().main(["--check"]) == 0
