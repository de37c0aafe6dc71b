"""cppcheck over the generated C: no errors and no warnings (style/performance/portability included).

The MISRA addon's findings are counted and listed in docs/misra.md (``python fuzz/cppcheck_report.py
--write``; about a minute, so not part of the test suite).
"""

from __future__ import annotations

import shutil
import sys

import pytest
from tests_paths import ROOT

sys.path.insert(0, str(ROOT / "fuzz"))
import cppcheck_report  # noqa: E402

pytestmark = pytest.mark.skipif(shutil.which("cppcheck") is None, reason="cppcheck not installed")


def test_generated_c_has_no_cppcheck_findings(tmp_path):
    src = tmp_path / "gen"
    shutil.copytree(ROOT / "generated" / "c", src)
    res = cppcheck_report.run(src, misra=False)
    assert res.version.startswith("Cppcheck")
    assert res.general == [], "\n".join("|".join(r) for r in res.general)


def test_cppcheck_reports_a_real_defect(tmp_path):
    """The same invocation does find an error: an out-of-bounds write added to the generated source."""
    src = tmp_path / "gen"
    shutil.copytree(ROOT / "generated" / "c", src)
    c = src / "mrm_aci.c"
    c.write_text(c.read_text() + "\nint mrm_oob_probe(void)\n{\n    double a[2];\n    a[2] = 1.0;\n"
                 "    return (int)a[0];\n}\n")
    res = cppcheck_report.run(src, misra=False, sources=["mrm_aci.c"])
    assert any(sev == "error" and "arrayIndexOutOfBounds" in fid for _, _, sev, fid, _ in res.general), res.general
