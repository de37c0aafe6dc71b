"""The fuzz harness (fuzz/) built with gcc sanitizers and run on a bounded corpus, inside the test suite.

The driver (fuzz/driver.c) runs the same properties as the libFuzzer target over the committed
generated C: the seed corpus (fuzz/corpus/), a fixed number of pseudo-random inputs and a long
in-range run. Any sanitizer report (ASan, UBSan incl. float-divide-by-zero) or violated property
aborts the driver. The self-tests show the harness can fail: a property that must not hold, a
run-time division by zero, and a generated controller with a broken saturation.
"""

from __future__ import annotations

import hashlib
import os
import re
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import pytest
from tests_paths import ROOT

from mrm_codegen.backends.toolchain import cache_root

pytestmark = [pytest.mark.compile, pytest.mark.cli]

FUZZ = ROOT / "fuzz"
GEN = Path(os.environ.get("MRM_FUZZ_GEN", ROOT / "generated" / "c"))  # another `generate --out DIR`/c
CC = os.environ.get("MRM_FUZZ_CC", "gcc")
SAN = "-fsanitize=address,undefined,float-divide-by-zero"


def _sanitizers_work(tmp: Path) -> bool:
    if shutil.which(CC) is None or shutil.which("make") is None:
        return False
    src = tmp / "probe.c"
    src.write_text("#include <stdio.h>\nint main(void) { volatile double z = 1.0; printf(\"%g\\n\", 1.0 / z); "
                   "return 0; }\n")
    exe = tmp / "probe"
    try:
        res = subprocess.run([CC, SAN, "-fno-sanitize-recover=all", str(src), "-o", str(exe)],
                             capture_output=True, timeout=120)
        return res.returncode == 0 and subprocess.run([str(exe)], capture_output=True, timeout=60).returncode == 0
    except (OSError, subprocess.TimeoutExpired):
        return False


def build_driver(gen: Path) -> Path:
    """The sanitizer driver for the generated C in ``gen``, cached by a hash of every source."""
    h = hashlib.sha256(CC.encode())
    for p in sorted(FUZZ.glob("*.[ch]")) + [FUZZ / "Makefile"] + sorted(gen.glob("mrm_aci*.[ch]")):
        h.update(p.name.encode() + b"\0" + p.read_bytes())
    target = cache_root() / f"fuzz-driver-{h.hexdigest()[:20]}"  # in the tool's cache folder, as another file
    if target.exists():
        return target
    target.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix="mrm-fuzz-") as tmp:
        res = subprocess.run(["make", "-s", "-C", str(FUZZ), "driver", f"BUILD={tmp}", f"GEN={gen}", f"CC={CC}"],
                             capture_output=True, text=True, timeout=600)
        if res.returncode != 0:
            raise RuntimeError(f"fuzz driver build failed:\n{res.stdout}{res.stderr}")
        staged = target.with_name(f".{target.name}.{os.getpid()}")
        shutil.copy2(Path(tmp) / "mrm_fuzz_driver", staged)
        os.replace(staged, target)
    return target


@pytest.fixture(scope="module")
def driver(tmp_path_factory) -> Path:
    if not _sanitizers_work(tmp_path_factory.mktemp("probe")):
        pytest.skip(f"{CC} cannot build and run programs with {SAN}")
    return build_driver(GEN)


def _run(exe: Path, *args: str, env: dict[str, str] | None = None) -> subprocess.CompletedProcess[str]:
    full_env = {**os.environ, "ASAN_OPTIONS": "detect_leaks=1:abort_on_error=1",
                "UBSAN_OPTIONS": "print_stacktrace=1:halt_on_error=1", **(env or {})}
    return subprocess.run([str(exe), *args], capture_output=True, text=True, timeout=600, env=full_env)


def test_tables_match_the_ir():
    """fuzz/mrm_fuzz_tables.h is generated from the IR, the schema and the contract: it must be current."""
    res = subprocess.run([sys.executable, str(FUZZ / "gen_tables.py"), "--check"], capture_output=True, text=True)
    assert res.returncode == 0, res.stderr


def test_corpus_random_and_long_run(driver):
    corpus = FUZZ / "corpus"
    args = ["--random", "3000", "--seed", "20261213", "--long", "100000"]
    if corpus.is_dir() and any(corpus.iterdir()):
        args.append(str(corpus))
    res = _run(driver, *args)
    assert res.returncode == 0, res.stdout + res.stderr
    m = re.search(r"executions: (\d+), seconds: ([0-9.]+), exec/s: (\d+)", res.stdout)
    assert m and int(m.group(1)) >= 3002, res.stdout
    steps = re.search(r"steps by status: OK (\d+), ERR_NULL \d+, ERR_PARAMS (\d+), ERR_INPUT (\d+), "
                      r"ERR_STATE (\d+), ERR_RESULT (\d+)", res.stdout)
    assert steps, res.stdout
    ok, params, inputs, state, result = map(int, steps.groups())
    # every branch of the contract was exercised, not just the happy path
    assert min(ok, params, inputs, state, result) > 0, res.stdout
    assert "long run: 100000 in-range steps per precision: all MRM_OK" in res.stdout
    # the step counters of the campaign (fuzz/campaign.py): both precisions, both step functions, and
    # every branch of the degraded rule (hold, ramps, holding torque, safe torque, corrupted struct, the
    # holding-torque filter)
    for precision in ("double", "float32"):
        m = re.search(rf"mrm-fuzz steps {precision}: (\d+) \(aci_step (\d+), aci_step_degraded (\d+)\)", res.stdout)
        assert m and int(m.group(1)) == int(m.group(2)) + int(m.group(3)) and int(m.group(3)) > 0, res.stdout
    # the prepared step (fuzz/harness_prepared.h): run, and refused after a parameter changed
    for precision in ("double", "float32"):
        m = re.search(rf"mrm-fuzz prepared steps {precision}: (\d+) \(stale refused (\d+)\)", res.stdout)
        assert m and int(m.group(1)) > int(m.group(2)) > 0, res.stdout
    phases = re.search(r"degraded torques checked: hold (\d+), ramp (\d+), holding (\d+), safe (\d+), "
                       r"corrupted struct (\d+); holding-torque updates (\d+)", res.stdout)
    assert phases and min(map(int, phases.groups())) > 0, res.stdout


def test_harness_fails_on_a_violated_property(driver):
    """Self-test: |u| <= u_max / 2 must be violated by in-contract samples (u saturates)."""
    res = _run(driver, "--random", "300", "--seed", "5", env={"MRM_FUZZ_SELFTEST": "saturation"})
    assert res.returncode != 0
    assert "property violated" in res.stderr and "> (self-test) 0.5 u_max" in res.stderr


def test_harness_fails_when_a_stale_prepared_would_run(driver):
    """Self-test: expecting the prepared step to run on params changed since prepare must fail (it refuses)."""
    res = _run(driver, "--random", "300", "--seed", "5", env={"MRM_FUZZ_SELFTEST": "prepared"})
    assert res.returncode != 0
    assert "property violated" in res.stderr and "step_prepared:" in res.stderr and "status 6" in res.stderr


def test_sanitizer_catches_a_division_by_zero(driver):
    """Self-test: UBSan float-divide-by-zero is enabled and fatal in this build."""
    res = _run(driver, "--random", "1", env={"MRM_FUZZ_SELFTEST": "ubsan"})
    assert res.returncode != 0
    assert "division by zero" in res.stderr


def test_harness_catches_a_broken_saturation(driver, tmp_path):
    """A generated controller whose joint-1 saturation uses 2 u_max is caught (|u| > u_max)."""
    del driver  # only for the sanitizer skip
    gen = tmp_path / "gen"
    gen.mkdir()
    for p in GEN.glob("mrm_aci*.[ch]"):
        text = p.read_text()
        if p.suffix == ".c":
            lines = text.splitlines(keepends=True)
            hits = [k for k, ln in enumerate(lines) if "applied torque (saturated)" in ln and "j1_u =" in ln]
            # one in step_eval, one in step_prepared_eval (the prepared step's copy of the law)
            assert len(hits) == 2, f"{p.name}: the saturation lines of joint 1 not found"
            for k in hits:
                lines[k] = lines[k].replace("j1_u_max", "(2*j1_u_max)")
            text = "".join(lines)
        (gen / p.name).write_text(text)
    broken = build_driver(gen)
    res = _run(broken, "--random", "500", "--seed", "11")
    assert res.returncode != 0
    assert "|u_1|" in res.stderr and "> u_max =" in res.stderr


def test_harness_catches_a_broken_degraded_hold(driver, tmp_path):
    """A generated degraded step that holds u_last one period too long (m <= K + 1) is caught: the
    harness checks the header's hold/ramp rule, not just finiteness."""
    del driver  # only for the sanitizer skip
    gen = tmp_path / "gen"
    gen.mkdir()
    for p in GEN.glob("mrm_aci*.[ch]"):
        text = p.read_text()
        if p.suffix == ".c":
            assert text.count("if (m <= K) {") == 1, f"{p.name}: the hold branch of the degraded step not found"
            text = text.replace("if (m <= K) {", "if (m <= K + 1) {")
        (gen / p.name).write_text(text)
    broken = build_driver(gen)
    res = _run(broken, "--random", "3000", "--seed", "1")
    assert res.returncode != 0
    assert "step_degraded: ramp" in res.stderr and "property violated" in res.stderr
