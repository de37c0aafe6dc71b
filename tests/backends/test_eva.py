"""Frama-C Eva over the generated C (tools/eva.py; docs/reliability.md, "Absence of run-time errors").

The recorded result (docs/eva/report.json) must belong to the committed generated/ C and hold no
unexplained alarm; Eva itself must prove a small function alarm-free over its contract box and must
find the alarm of a deliberately unsafe box (so a run that reports 0 alarms is not 0 by construction).
The full analysis (1-2 min on 2 cores) runs in CI through ``python tools/eva.py``.
"""

from __future__ import annotations

import hashlib
import json
import shutil

import pytest
from tests_paths import ROOT, load_tool

RECORD = ROOT / "docs" / "eva" / "report.json"
needs_frama_c = pytest.mark.skipif(shutil.which("frama-c") is None, reason="frama-c not installed (frama-c-base)")


def test_recorded_result_is_for_the_committed_c_and_has_no_unexplained_alarm() -> None:
    rec = json.loads(RECORD.read_text())
    for path, digest in rec["analysed"].items():
        actual = hashlib.sha256((ROOT / path).read_bytes()).hexdigest()
        assert actual == digest, f"{path} changed after the last Eva run: python tools/eva.py --write"
    contract = [r for r in rec["runs"] if not r["beyond"]]
    assert contract and all(not r["unsound"] for r in rec["runs"])
    assert rec["unexplained_alarms"] == 0
    assert all(a["explained"] for r in contract for a in r["alarms"])
    # the flat API is proved to return MRM_OK over the whole box, with |u| <= u_max = 1 Nm
    for r in contract:
        if r["function"].endswith("aci_step"):
            assert r["shown"]["status"] == "{0}" and r["shown"]["u"] == "[-1. .. 1.]", r["name"]
    # the prepared step (both precisions): aci_prepare on the spec's values, then aci_step_prepared from the
    # state box returns MRM_OK with |u| <= u_max, as aci_step does
    prepared = {r["name"]: r for r in contract if r["function"].endswith("aci_step_prepared")}
    for precision in ("double", "single"):
        r = prepared[f"step_prepared_{precision}"]
        assert r["shown"]["prepare_status"] == "{0}", r["name"]
        assert r["shown"]["status"] == "{0}" and r["shown"]["u"] == "[-1. .. 1.]", r["name"]
    # the degraded step (both precisions): from the state box and any counter m in [0, K + Rh + H + R] it
    # returns MRM_OK with |u| <= u_max; with T = 0 (ERR_PARAMS on every path) the hold/ramps/holding/safe rule
    # runs for every m in [1, K + Rh + H + R] = [1, 40 + 40 + 4000 + 400] without an alarm
    degraded = {r["name"]: r for r in contract if r["function"].endswith("aci_step_degraded")}
    for precision in ("double", "single"):
        ok, err = degraded[f"step_degraded_{precision}"], degraded[f"step_degraded_error_{precision}"]
        assert ok["shown"]["status"] == "{0}" and ok["shown"]["u"] == "[-1. .. 1.]", ok["name"]
        assert err["shown"]["status"] == "{2}" and err["shown"]["n_bad"] == "[1..4480]", err["name"]
        # the ramps are kept between their end points, so Eva's interval domain proves |u| <= u_max there too
        assert err["shown"]["u"] == "[-1. .. 1.]", err["name"]
        assert not err["alarms"], err["name"]
    # both precisions, the flat API and every component law of the manifest
    manifest = json.loads((ROOT / "generated" / "manifest.json").read_text())
    analysed = {r["function"] for r in contract}
    for fn in manifest["functions"]:
        for precision in ("double", "single"):
            name = fn["c_eval"][precision]
            flat = name.replace("_init_eval", "_aci_init").replace("_step_eval", "_aci_step")
            assert name in analysed or flat in analysed, name


def test_normalisation_bound_decides_both_ways() -> None:
    """eva_critic's decision on a fake split log: a small ldot bound holds, a huge one does not."""
    eva = load_tool("eva")
    critic = eva.eva_critic
    names, values = eva.default_params()
    fn = next(f for f in eva.manifest()["functions"] if f["name"] == "grad_sigma_c")
    log = "".join(f"[eva] d.c:1:\n  Frama_C_show_each_piece_{k}: [-30. .. 30.]\n" for k in range(5))
    ok = critic.bound("single", "float", 1, 2e4, 3.2e7, fn, names, values, lambda d: log)
    assert ok["holds"] and ok["grad_sigma_c_max"][0] == pytest.approx(30.0, rel=1e-3)
    bad = critic.bound("single", "float", 1, 2e4, 1e18, fn, names, values, lambda d: log)
    assert not bad["holds"]
    missing = critic.bound("single", "float", 1, 2e4, 1.0, fn, names, values, lambda d: "")
    assert not missing["holds"], "an output Eva did not show must not count as bounded"


def test_weight_step_bound_is_the_peak_of_the_normalised_regressor() -> None:
    """|T a (U + psi.w) psi_k / (1 + |psi|^2)^2| <= T a (0.3248 |U| + ||w||/4): sampled psi never beat it,
    and the decision flips when the limit is below the bound."""
    import numpy as np
    critic = load_tool("eva").eva_critic
    rng = np.random.default_rng(3)
    T, a, U, w = 2.5e-4, 0.85, 7.0, np.array([3.0, -1.0, 0.5, 2.0, -4.0])
    b = critic.update_bound(T, a, abs(U), float(np.linalg.norm(w)), 3.4e38)
    worst = 0.0
    for scale in (1e-3, 0.3, 0.577, 1.0, 3.0, 1e3):
        for _ in range(2000):
            psi = rng.normal(size=5) * scale
            worst = max(worst, float(np.max(np.abs(T * a * (U + psi @ w) * psi / (1 + psi @ psi) ** 2))))
    assert b["holds"] and worst <= b["step_max"] and worst > 0.25 * b["step_max"]
    assert not critic.update_bound(T, a, abs(U), float(np.linalg.norm(w)), b["step_max"] / 2)["holds"]


@needs_frama_c
def test_eva_proves_the_torque_estimate_over_the_contract_box() -> None:
    eva = load_tool("eva")
    (driver, S), = [(d, s) for d, s in eva.drivers(eva.STATE_BOUND, beyond=False) if d.name == "torque_estimate_double"]
    result = eva.run_one(driver, S, None)
    assert not result.unsound and result.alarms == []
    # the tan model's bound 8193 over c_F: finite, and what Eva concluded
    assert critic_magnitude(eva, result.shown["torque"]) < 1e5


def critic_magnitude(eva, text: str) -> float:
    return eva.eva_critic.magnitude(text)


@needs_frama_c
def test_eva_finds_a_division_by_zero_on_an_unsafe_box() -> None:
    """c_F in [0, 1] (the flat API's check_params would reject 0): Eva must flag 1/c_F. A float division
    by zero is an infinity, so Eva names it a non-finite value, on the line of the reciprocal."""
    eva = load_tool("eva")
    (driver, S), = [(d, s) for d, s in eva.drivers(eva.STATE_BOUND, beyond=False) if d.name == "torque_estimate_double"]
    line = next(t for t in driver.text.splitlines() if "/* default params j1_c_F */" in t)
    unsafe = line.split("=")[0] + "= Frama_C_double_interval(0.0, 1.0);"
    bad = eva.Driver(driver.name, driver.precision, driver.function, driver.source,
                     driver.text.replace(line, unsafe), driver.boxes)
    result = eva.run_one(bad, S, None)
    assert not result.unsound
    source = (ROOT / "generated" / "c" / "mrm_aci.c").read_text().splitlines()
    flagged = {source[a.line - 1].strip() for a in result.alarms
               if a.kind == "non-finite double value" and a.file == "generated/c/mrm_aci.c"}
    assert any("(1.0/c_F)" in text for text in flagged), flagged


@needs_frama_c
def test_the_tan_model_checks_that_its_argument_is_capped() -> None:
    """The libm model of tan holds only on the E9 cap; with a narrower cap in the model's assertion,
    Eva must report it unproved (the generated clamp lets the argument reach 1.19 rad)."""
    eva = load_tool("eva")
    (driver, S), = [(d, s) for d, s in eva.drivers(eva.STATE_BOUND, beyond=False) if d.name == "torque_estimate_double"]
    cap = "-1.5706742564823966 <= x <= 1.5706742564823966"
    assert cap in driver.text
    narrow = eva.Driver(driver.name, driver.precision, driver.function, driver.source,
                        driver.text.replace(cap, "-1.0 <= x <= 1.0"), driver.boxes)
    result = eva.run_one(narrow, S, None)
    assert not result.unsound
    assert [a.kind for a in result.alarms] == ["libm model assertion tan_argument_capped unknown"]
