"""How a project consumes the committed generated C (docs/embedded.md): the Makefile's shared library,
the CMake package installed and found with find_package, the folder used with add_subdirectory, and a
bare-metal-like CMake configuration (no shared libraries, no host-only flags on the static library)."""

from __future__ import annotations

import ctypes
import json
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest
from tests_paths import ROOT

from mrm_codegen.backends.toolchain import GeneratedC, compile_shared
from mrm_codegen.spec import load_spec
from mrm_codegen.symbolic.parameters import param_values

pytestmark = [pytest.mark.compile]

CDIR = ROOT / "generated" / "c"
STRICT = "-std=c99 -O2 -Wall -Wextra -Wpedantic -Werror"
needs_cmake = pytest.mark.skipif(shutil.which("cmake") is None, reason="cmake not installed")

#: a consumer: init + one step of each precision on a fixed sample, u printed round-trip
CONSUMER_C = r"""#include <stdio.h>

#include "mrm_aci.h"
#include "mrm_aci_f32.h"

int main(void)
{
    mrm_params p;
    mrm_state s;
    mrm_meas m;
    mrm_ref r;
    mrm_output o;
    mrm_f32_params pf;
    mrm_f32_state sf;
    mrm_f32_meas mf;
    mrm_f32_ref rf;
    mrm_f32_output of;
    int k;
    mrm_default_params(&p);
    mrm_f32_default_params(&pf);
    for (k = 0; k < MRM_N_MEAS; ++k) {
        m.v[k] = 0.01 * (k + 1);
        mf.v[k] = (float)m.v[k];
    }
    for (k = 0; k < MRM_N_REF; ++k) {
        r.v[k] = 0.02 * (k + 1);
        rf.v[k] = (float)r.v[k];
    }
    if (mrm_aci_init(&p, &m, &r, &s) != MRM_OK || mrm_aci_step(&p, &s, &m, &r, &o) != MRM_OK) {
        return 1;
    }
    if (mrm_f32_aci_init(&pf, &mf, &rf, &sf) != MRM_F32_OK || mrm_f32_aci_step(&pf, &sf, &mf, &rf, &of) != MRM_F32_OK) {
        return 1;
    }
    for (k = 0; k < MRM_N_U; ++k) {
        printf("%.17g %.9g\n", o.v[k], (double)of.v[k]);
    }
    return 0;
}
"""


def _run(cmd: list[str], cwd: Path | None = None) -> subprocess.CompletedProcess[str]:
    res = subprocess.run(cmd, cwd=cwd, capture_output=True, text=True, timeout=600)
    assert res.returncode == 0, f"{' '.join(cmd)}\n{res.stdout}{res.stderr}"
    return res


def _expected_consumer_output(fns) -> str:
    """What CONSUMER_C prints, computed through ctypes on libraries built by compile_shared."""
    n_meas, n_ref = fns["step"].port("meas").size, fns["step"].port("ref").size
    lines = []
    for base, prefix, t in (("mrm_aci", "mrm_", np.float64), ("mrm_aci_f32", "mrm_f32_", np.float32)):
        src = {f"{base}{e}": (CDIR / f"{base}{e}").read_text() for e in (".c", ".h")}
        gen = GeneratedC(compile_shared(src, base), list(fns.values()),
                         "double" if t is np.float64 else "single", prefix)
        meas = (0.01 * np.arange(1, n_meas + 1)).astype(t)
        ref = (0.02 * np.arange(1, n_ref + 1)).astype(t)
        params = np.array(param_values(load_spec(None)), dtype=t)
        (s0,) = gen("init", meas, ref, params)
        u, _, _ = gen("step", s0, meas, ref, params)
        lines.append(u.astype(np.float64))
    rows = list(zip(*lines, strict=True))
    # a real control output, so that equal printouts mean something
    assert len(rows) == fns["step"].port("u").size and all(np.isfinite(v) and v != 0.0 for r in rows for v in r)
    return "".join(f"{a:.17g} {b:.9g}\n" for a, b in rows)


@pytest.fixture(scope="module")
def fns(reference_functions):
    return reference_functions  # tests/conftest.py


@pytest.fixture(scope="module")
def expected(fns) -> str:
    return _expected_consumer_output(fns)


# ---------------------------------------------------------------------------------------------
# Makefile


def test_makefile_shared_library_loads_with_ctypes(tmp_path):
    """`make shared` builds lib<base>.so (both precisions) from -fPIC objects; ctypes loads it and the
    default parameters it returns are the spec's; plain `make` (a firmware build) does not build it."""
    work = tmp_path / "c"
    shutil.copytree(CDIR, work)
    _run(["make", "-s", "libmrm_aci.a", f"CFLAGS={STRICT}"], cwd=work)
    assert not (work / "libmrm_aci.so").exists()
    _run(["make", "-s", "shared", f"CFLAGS={STRICT}"], cwd=work)
    lib = ctypes.CDLL(str(work / "libmrm_aci.so"))
    spec_params = param_values(load_spec(None))
    for prefix, t, c in (("mrm_", np.float64, ctypes.c_double), ("mrm_f32_", np.float32, ctypes.c_float)):
        p = np.zeros(len(spec_params), t)
        getattr(lib, prefix + "default_params")(p.ctypes.data_as(ctypes.POINTER(c)))
        assert np.array_equal(p, np.array(spec_params, dtype=t)), prefix


# ---------------------------------------------------------------------------------------------
# CMake


def _write_consumer(folder: Path, body: str) -> Path:
    folder.mkdir(parents=True)
    (folder / "consumer.c").write_text(CONSUMER_C)
    (folder / "CMakeLists.txt").write_text("cmake_minimum_required(VERSION 3.13)\nproject(consumer C)\n" + body)
    return folder


def _configure_build(src: Path, build: Path, *args: str) -> None:
    _run(["cmake", "-S", str(src), "-B", str(build), "-DCMAKE_C_FLAGS=-Werror",
          "-DCMAKE_EXPORT_COMPILE_COMMANDS=ON", *args])
    _run(["cmake", "--build", str(build)])


@pytest.fixture(scope="module")
def installed(tmp_path_factory) -> Path:
    """The generated folder built at top level and installed to a fresh prefix."""
    if shutil.which("cmake") is None:
        pytest.skip("cmake not installed")
    tmp = tmp_path_factory.mktemp("cmake")
    build, prefix = tmp / "build", tmp / "prefix"
    _configure_build(CDIR, build, "-DCMAKE_INSTALL_LIBDIR=lib")
    _run(["cmake", "--install", str(build), "--prefix", str(prefix)])
    return build


@needs_cmake
def test_cmake_top_level_builds_static_shared_example_and_installs(installed):
    build, prefix = installed, installed.parent / "prefix"
    assert (build / "libmrm_aci.a").exists() and (build / "libmrm_aci.so").exists()
    assert _run([str(build / "mrm_aci_example")]).stdout.count("u1 =") == 8
    files = sorted(str(p.relative_to(prefix)) for p in prefix.rglob("*") if p.is_file())
    assert {"include/mrm_aci.h", "include/mrm_aci_f32.h", "lib/libmrm_aci.a", "lib/libmrm_aci.so",
            "lib/cmake/mrm_aci/mrm_aciConfig.cmake", "lib/cmake/mrm_aci/mrm_aciTargets.cmake"} <= set(files)
    assert not any("example" in f for f in files)
    assert (prefix / "include" / "mrm_aci.h").read_bytes() == (CDIR / "mrm_aci.h").read_bytes()
    # -fPIC only where CMake makes a shared library: the static objects are what a firmware links
    commands = json.loads((build / "compile_commands.json").read_text())
    pic = {c["file"].rsplit("/", 1)[-1] + (" shared" if "mrm_aci_shared.dir" in c["command"] else " static"):
           "-fPIC" in c["command"] for c in commands if "mrm_aci" in Path(c["file"]).name}
    assert pic == {"mrm_aci.c static": False, "mrm_aci_f32.c static": False,
                   "mrm_aci.c shared": True, "mrm_aci_f32.c shared": True}
    # the package records no path of this machine (libm by name)
    targets = (prefix / "lib" / "cmake" / "mrm_aci" / "mrm_aciTargets.cmake").read_text()
    assert str(build) not in targets and str(CDIR) not in targets and "/usr/lib" not in targets


@needs_cmake
def test_cmake_find_package_consumer_links_and_runs(installed, expected, tmp_path):
    prefix = installed.parent / "prefix"
    src = _write_consumer(tmp_path / "src", "find_package(mrm_aci CONFIG REQUIRED)\n"
                          "add_executable(consumer consumer.c)\n"
                          "target_link_libraries(consumer PRIVATE mrm_aci::mrm_aci)\n"
                          "add_executable(consumer_shared consumer.c)\n"
                          "target_link_libraries(consumer_shared PRIVATE mrm_aci::mrm_aci_shared)\n")
    build = tmp_path / "build"
    _configure_build(src, build, f"-DCMAKE_PREFIX_PATH={prefix}")
    for exe in ("consumer", "consumer_shared"):
        assert _run([str(build / exe)]).stdout == expected, exe
    dynamic = _run(["readelf", "-d", str(build / "consumer_shared")]).stdout
    assert "libmrm_aci.so" in dynamic
    assert "libmrm_aci.so" not in _run(["readelf", "-d", str(build / "consumer")]).stdout


@needs_cmake
def test_cmake_add_subdirectory_consumer_gets_the_static_library_only(expected, tmp_path):
    shutil.copytree(CDIR, tmp_path / "third_party" / "mrm_aci")
    src = _write_consumer(tmp_path / "src", "add_subdirectory(../third_party/mrm_aci mrm_aci)\n"
                          "add_executable(consumer consumer.c)\n"
                          "target_link_libraries(consumer PRIVATE mrm_aci::mrm_aci)\n")
    build = tmp_path / "build"
    _configure_build(src, build)
    assert _run([str(build / "consumer")]).stdout == expected
    built = {p.name for p in (build / "mrm_aci").iterdir()}
    assert "libmrm_aci.a" in built and "libmrm_aci.so" not in built and "mrm_aci_example" not in built
    # the subproject adds no install rules to the consumer's
    _run(["cmake", "--install", str(build), "--prefix", str(tmp_path / "prefix")])
    assert not (tmp_path / "prefix").exists() or not any((tmp_path / "prefix").rglob("*"))


@needs_cmake
def test_cmake_bare_metal_configuration_builds_the_static_library(tmp_path):
    """CMAKE_SYSTEM_NAME=Generic (what a firmware toolchain file sets; here with the host compiler):
    no shared library is attempted, the static library and the example build, libm is linked by name."""
    build = tmp_path / "build"
    _configure_build(CDIR, build, "-DCMAKE_SYSTEM_NAME=Generic", "-DCMAKE_TRY_COMPILE_TARGET_TYPE=STATIC_LIBRARY")
    built = {p.name for p in build.iterdir()}
    assert "libmrm_aci.a" in built and "mrm_aci_example" in built and "libmrm_aci.so" not in built
    commands = json.loads((build / "compile_commands.json").read_text())
    assert commands and not any("-fPIC" in c["command"] for c in commands)

