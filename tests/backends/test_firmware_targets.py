"""Cortex-M targets (issue 11, item 1): ``generate --target`` writes a CMake toolchain file and Makefile
rules for arm-none-eabi-gcc; every target builds with -Wall -Wextra -Wpedantic -Werror through both, the
host output is unchanged. Without the toolchain or QEMU (issue 22) the same files are written and only the
manifest's resource report is marked not measured, with a one-line note naming the missing package."""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import subprocess
from pathlib import Path

import pytest
from firmware_cases import CDIR, LIBRARIES, M4F, M7, ROOT, copy_library, require

from mrm_codegen import cli
from mrm_codegen.backends import cross
from mrm_codegen.backends.c import targets

pytestmark = [pytest.mark.cross, pytest.mark.cli]

WERROR = "-std=c99 -O2 -Wall -Wextra -Wpedantic -Werror -ffunction-sections -fdata-sections"


def _objects_arch(lib: Path) -> str:
    return subprocess.run([shutil.which("arm-none-eabi-readelf") or "readelf", "-A", str(lib)],
                          capture_output=True, text=True, check=True).stdout


@pytest.mark.parametrize("t", [M4F, M7], ids=lambda t: t.name)
def test_target_makefile_builds_with_werror(tmp_path, t):
    """``make -f <target>.mk`` with -Werror: the M4F library holds the float32 code only, the M7's both;
    the objects are for the core's FPU (the attributes readelf reports)."""
    require("arm-none-eabi-gcc", "make")
    d = copy_library(tmp_path / "c")
    for name, text in targets.target_files(t, LIBRARIES).items():
        (d / name).write_text(text)
    res = subprocess.run(["make", "-f", f"{t.name}.mk", f"CFLAGS={WERROR}"], cwd=d, capture_output=True, text=True)
    assert res.returncode == 0, res.stdout + res.stderr
    lib = d / f"libmrm_aci-{t.name}.a"
    members = subprocess.run(["arm-none-eabi-ar", "t", str(lib)], capture_output=True, text=True, check=True)
    expected = {"cortex-m4f": ["mrm_aci_f32.cortex-m4f.o"],
                "cortex-m7": ["mrm_aci.cortex-m7.o", "mrm_aci_f32.cortex-m7.o"]}[t.name]
    assert members.stdout.split() == expected
    attrs = _objects_arch(lib)
    assert "Tag_CPU_arch: v7E-M" in attrs and "Tag_THUMB_ISA_use: Thumb-2" in attrs
    assert "Tag_ABI_VFP_args: VFP registers" in attrs  # the hard-float ABI
    if t is M4F:  # FPv4-SP: single precision only
        assert "Tag_FP_arch: VFPv4-D16" in attrs and "Tag_ABI_HardFP_use: SP only" in attrs
    else:  # FPv5-D16: single and double
        assert "Tag_FP_arch: FPv5/FP-D16" in attrs and "SP only" not in attrs


@pytest.mark.parametrize("t", [M4F, M7], ids=lambda t: t.name)
def test_toolchain_file_builds_the_cmake_package_with_werror(tmp_path, t):
    require("arm-none-eabi-gcc", "cmake")
    d = copy_library(tmp_path / "c")
    shutil.copy(CDIR / "CMakeLists.txt", d)
    shutil.copy(CDIR / "main.c", d)
    (d / targets.toolchain_file_name(t)).write_text(targets.emit_toolchain_cmake(t))
    build = tmp_path / "build"
    toolchain = f"-DCMAKE_TOOLCHAIN_FILE={targets.toolchain_file_name(t)}"
    # CFLAGS from the environment is added to the toolchain file's CMAKE_C_FLAGS_INIT (a -DCMAKE_C_FLAGS
    # would replace it)
    cfg = subprocess.run(["cmake", "-S", str(d), "-B", str(build), toolchain, "-DCMAKE_BUILD_TYPE=Release",
                          "-DMRM_ACI_BUILD_EXAMPLE=OFF"], cwd=d, capture_output=True, text=True,
                         env={**os.environ, "CFLAGS": "-Werror"})
    assert cfg.returncode == 0, cfg.stdout + cfg.stderr
    assert "arm-none-eabi-gcc" in (build / "CMakeCache.txt").read_text()
    res = subprocess.run(["cmake", "--build", str(build), "--verbose"], capture_output=True, text=True)
    assert res.returncode == 0, res.stdout + res.stderr
    compiles = [line for line in res.stdout.splitlines() if "arm-none-eabi-gcc" in line and " -c " in line]
    assert len(compiles) == 2, res.stdout  # both libraries' sources
    for line in compiles:
        assert all(f in line.split() for f in (*t.arch_flags, "-Werror", "-Wall", "-Wextra", "-Wpedantic")), line
    assert not (build / "libmrm_aci.so").exists()  # bare metal: no shared library


def test_committed_library_builds_for_the_m4f_as_documented(tmp_path):
    """The committed generated/c needs no --target to build for the M4F: the Makefile's static library
    with the cross compiler and the core flags, as docs/embedded.md shows (here with -Werror)."""
    require("arm-none-eabi-gcc", "make")
    d = copy_library(tmp_path / "c")
    shutil.copy(CDIR / "Makefile", d)
    flags = f"{WERROR} {' '.join(M4F.arch_flags)}"
    res = subprocess.run(["make", "libmrm_aci.a", "CC=arm-none-eabi-gcc", "AR=arm-none-eabi-ar", f"CFLAGS={flags}"],
                         cwd=d, capture_output=True, text=True)
    assert res.returncode == 0, res.stdout + res.stderr
    doc = (ROOT / "docs" / "embedded.md").read_text()
    assert "make -f cortex-m4f.mk" in doc and "generate --target cortex-m4f" in doc


def test_cli_targets_are_the_table():
    parser = cli.build_parser()
    gen = next(a for a in parser._subparsers._group_actions[0].choices["generate"]._actions if a.dest == "target")
    assert tuple(gen.choices) == tuple(targets.TARGETS) and gen.default == "host"


@pytest.fixture(scope="module")
def m4f_measured(tmp_path_factory) -> Path:
    """``generate --target cortex-m4f`` with the cross toolchain and QEMU: the output with the resource report."""
    require("arm-none-eabi-gcc", "arm-none-eabi-nm", "arm-none-eabi-objdump", "arm-none-eabi-size", "qemu-system-arm")
    out = tmp_path_factory.mktemp("measured") / "gen"
    assert cli.main(["generate", "--out", str(out), "--target", "cortex-m4f"]) == 0
    return out


def _files(out: Path) -> dict[str, bytes]:
    return {str(p.relative_to(out)): p.read_bytes() for p in sorted(out.rglob("*")) if p.is_file()}


#: the manifest fields that depend on whether the resource report could be measured (nothing else may)
RESOURCE_FIELDS = ("resources_status", "resources", "resources_not_measured")


def _without_resources(manifest: bytes) -> dict:
    m = json.loads(manifest)
    for key in RESOURCE_FIELDS:
        m["target"].pop(key, None)
    return m


def _path_with(tmp_path: Path, tools: tuple[str, ...] = ()) -> str:
    """A PATH of one folder holding links to ``tools`` only (no other arm-none-eabi-* or QEMU on it)."""
    bin_dir = tmp_path / "bin"
    bin_dir.mkdir()
    for name in tools:
        (bin_dir / name).symlink_to(shutil.which(name))
    return str(bin_dir)


def test_generate_target_adds_only_its_files(m4f_measured):
    """``--target cortex-m4f``: the host files byte for byte, plus the toolchain file and the Makefile
    rules, and the manifest's ``target`` entry with the resource report of the float32 library."""
    out = m4f_measured
    extra = {"c/toolchain-cortex-m4f.cmake", "c/cortex-m4f.mk"}
    names = {str(p.relative_to(out)) for p in out.rglob("*") if p.is_file()}
    committed = {str(p.relative_to(ROOT / "generated")) for p in (ROOT / "generated").rglob("*") if p.is_file()}
    assert names == committed | extra
    for name in committed - {"manifest.json"}:
        assert (out / name).read_bytes() == (ROOT / "generated" / name).read_bytes(), name
    m = json.loads((out / "manifest.json").read_text())
    assert m["target"]["name"] == "cortex-m4f" and m["target"]["libraries"] == ["c/mrm_aci_f32.c"]
    assert m["target"]["arch_flags"] == list(M4F.arch_flags)
    assert set(m["files"]) >= extra
    assert m["target"]["resources_status"] == "measured" and "resources_not_measured" not in m["target"]
    r = m["target"]["resources"]["mrm_aci_f32"]  # tests/backends/test_firmware_resources.py checks the measurements
    assert set(m["target"]["resources"]) == {"mrm_aci_f32"}
    assert r["linked"]["flash_bytes"] > 0 and r["stack"]["step_bytes"] > 0 and r["step"]["instructions_max"] > 0


def test_generate_without_the_toolchain_writes_the_same_files(tmp_path, monkeypatch, capsys, m4f_measured):
    """Issue 22: with no arm-none-eabi-* and no QEMU on PATH, ``generate --target cortex-m4f`` still writes
    every file (exit 0, one note on stderr), and every byte but the manifest's resource fields is the one
    the run with the toolchain wrote: one machine can generate the sources another builds."""
    monkeypatch.setenv("PATH", _path_with(tmp_path))
    out = tmp_path / "gen"
    assert cli.main(["generate", "--out", str(out), "--target", "cortex-m4f"]) == 0
    err = capsys.readouterr().err.strip()
    assert err.splitlines() == [
        "mrm-codegen: note: --target cortex-m4f: resource report not measured: arm-none-eabi-gcc not found; "
        "install the Debian package gcc-arm-none-eabi"], err
    bare, measured = _files(out), _files(m4f_measured)
    assert bare.keys() == measured.keys()
    for name in bare.keys() - {"manifest.json"}:
        assert bare[name] == measured[name], name
    assert _without_resources(bare["manifest.json"]) == _without_resources(measured["manifest.json"])
    target = json.loads(bare["manifest.json"])["target"]
    assert target["resources_status"] == "not measured" and "resources" not in target
    assert target["resources_not_measured"]["missing"] == "arm-none-eabi-gcc"
    assert target["resources_not_measured"]["debian_package"] == "gcc-arm-none-eabi"


@pytest.mark.parametrize("precision", ["both", "single"])
def test_m7_without_the_toolchain_writes_its_build_files(tmp_path, monkeypatch, capsys, precision):
    """The other target and precisions: the build files are those ``targets.target_files`` gives for the
    generated libraries, and the manifest's file hashes cover them."""
    monkeypatch.setenv("PATH", _path_with(tmp_path))
    out = tmp_path / "gen"
    assert cli.main(["generate", "--out", str(out), "--target", "cortex-m7", "--precision", precision]) == 0
    assert "resource report not measured: arm-none-eabi-gcc not found" in capsys.readouterr().err
    libraries = LIBRARIES if precision == "both" else LIBRARIES[1:]
    m = json.loads((out / "manifest.json").read_text())
    for name, text in targets.target_files(M7, libraries).items():
        assert (out / "c" / name).read_text() == text, name
        assert m["files"][f"c/{name}"] == hashlib.sha256(text.encode()).hexdigest()
    assert m["target"]["resources_status"] == "not measured"


def test_missing_newlib_is_named_in_the_note(tmp_path, monkeypatch, capsys):
    """A cross compiler without newlib (it cannot give libm.a's path) is the libm package's note."""
    bin_dir = Path(_path_with(tmp_path))
    fake = bin_dir / "arm-none-eabi-gcc"
    fake.write_text("#!/bin/sh\necho libm.a\n")  # what gcc prints for a file it does not have
    fake.chmod(0o755)
    monkeypatch.setenv("PATH", str(bin_dir))
    out = tmp_path / "gen"
    assert cli.main(["generate", "--out", str(out), "--target", "cortex-m4f"]) == 0
    err = capsys.readouterr().err
    assert "newlib's libm.a not found" in err and "libnewlib-arm-none-eabi" in err, err
    entry = json.loads((out / "manifest.json").read_text())["target"]["resources_not_measured"]
    assert entry["missing"] == "libm.a" and entry["debian_package"] == "libnewlib-arm-none-eabi"


def test_m4f_refuses_a_double_only_generation(tmp_path, capsys):
    assert cli.main(["generate", "--out", str(tmp_path / "gen"), "--target", "cortex-m4f", "--precision",
                     "double"]) == 2
    assert "--precision single or both" in capsys.readouterr().err


def test_toolchain_version_is_read():
    require("arm-none-eabi-gcc")
    assert cross.toolchain_version().startswith("arm-none-eabi-gcc")


def test_missing_qemu_is_named_in_the_note(tmp_path, monkeypatch, capsys):
    """With the cross compiler and its binutils but no QEMU (the resource report counts instructions on it):
    the sources are written and the note names QEMU's package."""
    require("arm-none-eabi-gcc", "arm-none-eabi-nm", "arm-none-eabi-objdump", "arm-none-eabi-size")
    tools = tuple(f"arm-none-eabi-{name}" for name in ("gcc", *cross.MEASUREMENT_BINUTILS))
    monkeypatch.setenv("PATH", _path_with(tmp_path, tools))
    out = tmp_path / "gen"
    assert cli.main(["generate", "--out", str(out), "--target", "cortex-m4f"]) == 0
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "qemu-system-arm not found" in err, err
    assert json.loads((out / "manifest.json").read_text())["target"]["resources_not_measured"]["missing"] == \
        "qemu-system-arm"
