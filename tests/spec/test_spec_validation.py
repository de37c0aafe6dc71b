"""Spec validation: the malformed-spec corpus and malformed CLI arguments through the real CLI, Hypothesis
mutations of both shipped specs, the file-level cases, and the spec dump round trip.

The one-line contract (issue 2 item 3, issue 6): exit 2, nothing on stdout, exactly one stderr line
naming the field path, the value and what was expected, no traceback, nothing written.
"""

from __future__ import annotations

import copy
import hashlib
import importlib.util
import json
import math
import os
import subprocess
import sys
import tomllib
from pathlib import Path
from typing import Any

import pytest
from hypothesis import HealthCheck, given
from hypothesis import strategies as st
from hypothesis_budget import ci_examples
from tests_paths import ROOT, SPECS, load_tool

from mrm_codegen.cli import main
from mrm_codegen.errors import SpecError
from mrm_codegen.spec import load_spec, parse_spec
from mrm_codegen.spec.dump import dump_spec, toml_value
from mrm_codegen.spec.loader import MAX_SPEC_BYTES, spec_from_dict
from mrm_codegen.spec.relations import TAN_PRODUCT_MAX
from mrm_codegen.spec.schema import field_at, iter_fields
from mrm_codegen.spec.units import UNITS
from mrm_codegen.validation import load_valid_spec, parse_valid_spec

pytestmark = [pytest.mark.cli]

corpus = load_tool("malformed_corpus")
CASES = corpus.spec_cases(ROOT / "tests" / "malformed_specs")
SHIPPED = {name: tomllib.loads((SPECS / name).read_text(encoding="utf-8")) for name in ("reference.toml", "paper.toml")}


def _generate_missing() -> bool:
    try:
        return importlib.util.find_spec("mrm_codegen.generate") is None
    except ImportError:
        return True


GENERATE_MISSING = _generate_missing()


def run(argv: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, str, str]:
    """The CLI in-process: (exit code, stdout, stderr); argparse errors arrive as SystemExit."""
    try:
        rc = main(argv)
    except SystemExit as exc:
        rc = exc.code if isinstance(exc.code, int) else 1
    out, err = capsys.readouterr()
    return rc, out, err


def assert_one_line_error(rc: int, out: str, err: str, *needles: str) -> None:
    assert rc == 2, err
    assert out == ""
    assert err.endswith("\n") and err.count("\n") == 1, repr(err)
    assert err.startswith("mrm-codegen: error: ")
    assert "Traceback" not in err
    for needle in needles:
        assert needle in err, f"{needle!r} not in {err!r}"


def snapshot(folder: Path) -> dict[str, tuple[str, int]]:
    """Every entry under ``folder`` with its content hash and mtime: any write shows up."""
    out: dict[str, tuple[str, int]] = {}
    for p in sorted(folder.rglob("*")):
        digest = hashlib.sha256(p.read_bytes()).hexdigest() if p.is_file() else "dir"
        out[str(p.relative_to(folder))] = (digest, p.stat().st_mtime_ns)
    return out


# --- the corpus --------------------------------------------------------------------------------------

def test_corpus_is_large_and_every_case_has_an_expectation() -> None:
    assert len(CASES) >= 40
    for path in CASES:
        expect, _ = corpus.read_header(path)
        assert expect, f"{path.name}: first line must be '# expect: <field path>'"


@pytest.mark.parametrize("case", CASES, ids=lambda p: p.stem)
def test_spec_rejects_corpus_case(case: Path, capsys: pytest.CaptureFixture[str]) -> None:
    expect, shows = corpus.read_header(case)
    rc, out, err = run(["spec", "--spec", str(case)], capsys)
    # ': <path> = ' pins the path to the field position of the message, not just anywhere in it
    assert_one_line_error(rc, out, err, f": {expect} = ", ": expected ", shows)


@pytest.mark.parametrize("case", CASES, ids=lambda p: p.stem)
def test_parse_spec_names_the_same_path(case: Path) -> None:
    """The library API raises SpecError with the path the CLI prints (other tools call it directly)."""
    expect, _ = corpus.read_header(case)
    with pytest.raises(SpecError) as info:
        load_valid_spec(case)
    assert info.value.path == expect
    assert "\n" not in str(info.value)


@pytest.mark.skipif(GENERATE_MISSING, reason="mrm_codegen.generate is not built yet")
@pytest.mark.parametrize("case", CASES, ids=lambda p: p.stem)
def test_generate_rejects_corpus_case_and_writes_nothing(case: Path, tmp_path: Path,
                                                         capsys: pytest.CaptureFixture[str]) -> None:
    expect, shows = corpus.read_header(case)
    out_dir = tmp_path / "out"
    out_dir.mkdir()
    previous = b"/* previous output */\n"  # an earlier output of generate (its manifest lists the file)
    (out_dir / "previous.c").write_bytes(previous)
    (out_dir / "manifest.json").write_text(json.dumps({"generator": {"name": "mrm-codegen"},
                                                       "files": {"previous.c": hashlib.sha256(previous).hexdigest()}}))
    before = snapshot(tmp_path)
    rc, out, err = run(["generate", "--spec", str(case), "--out", str(out_dir)], capsys)
    assert_one_line_error(rc, out, err, f": {expect} = ", shows)
    assert snapshot(tmp_path) == before
    fresh = tmp_path / "fresh"
    rc, out, err = run(["generate", "--spec", str(case), "--out", str(fresh)], capsys)
    assert_one_line_error(rc, out, err, f": {expect} = ")
    assert not fresh.exists()


# --- malformed CLI arguments --------------------------------------------------------------------------

@pytest.mark.parametrize("name,argv,needle", corpus.CLI_CASES, ids=[c[0] for c in corpus.CLI_CASES])
def test_cli_rejects_malformed_arguments(name: str, argv: tuple[str, ...], needle: str, tmp_path: Path,
                                         capsys: pytest.CaptureFixture[str]) -> None:
    if any("{bad}" in a for a in argv) and not corpus.command_available(argv[0]):
        pytest.skip(f"mrm-codegen {argv[0]} is not built yet")
    before = snapshot(tmp_path)
    rc, out, err = run(corpus.substitute(argv, tmp_path), capsys)
    assert_one_line_error(rc, out, err, needle)
    assert snapshot(tmp_path) == before


def test_reliability_section_is_up_to_date() -> None:
    """docs/reliability.md carries the corpus results; refresh with `python tools/malformed_corpus.py --write`."""
    assert corpus.main(["--check"]) == 0, "run: python tools/malformed_corpus.py --write"


def test_reliability_report_counts_every_case_as_passing() -> None:
    results = corpus.run_spec_cases()
    assert len(results) == len(CASES)
    assert [r.name for r in results if r.problems] == []


def test_corpus_contract_detects_a_broken_outcome() -> None:
    """The report's checker fails on a traceback, two lines, a wrong exit code or a missing path."""
    good = corpus.Outcome(2, "", "mrm-codegen: error: s: model.gear = 1: expected x\n")
    assert corpus.problems_of(good, ": model.gear = ") == ()
    assert corpus.problems_of(corpus.Outcome(1, "", good.stderr), ": model.gear = ")
    assert corpus.problems_of(corpus.Outcome(2, "", good.stderr * 2), ": model.gear = ")
    assert corpus.problems_of(corpus.Outcome(2, "", "Traceback (most recent call last):\n"))
    assert corpus.problems_of(good, ": model.fc = ")


# --- real processes: exit codes and no traceback for real ----------------------------------------------

SUBPROCESS_CASES = ["nan_gain", "syntax_deep_nesting", "encoding_not_utf8", "unknown_key_quoted_newline"]


@pytest.mark.parametrize("stem", SUBPROCESS_CASES)
def test_subprocess_spec_case(stem: str, tmp_path: Path) -> None:
    case = ROOT / "tests" / "malformed_specs" / f"{stem}.toml"
    expect, _ = corpus.read_header(case)
    proc = subprocess.run([sys.executable, "-m", "mrm_codegen", "spec", "--spec", str(case)], cwd=tmp_path,
                          capture_output=True, text=True, timeout=60)
    assert_one_line_error(proc.returncode, proc.stdout, proc.stderr, f": {expect} = ")
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("argv", [["simulate", "--duration", "nan"], ["spec", "--spec", "."], ["bogus"]])
def test_subprocess_cli_case(argv: list[str], tmp_path: Path) -> None:
    proc = subprocess.run([sys.executable, "-m", "mrm_codegen", *argv], cwd=tmp_path, capture_output=True,
                          text=True, timeout=60)
    assert_one_line_error(proc.returncode, proc.stdout, proc.stderr)
    assert list(tmp_path.iterdir()) == []


# --- file-level cases that cannot be committed files ----------------------------------------------------

def test_zero_byte_file(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    f = tmp_path / "empty.toml"
    f.write_bytes(b"")
    assert_one_line_error(*run(["spec", "--spec", str(f)], capsys), ": <root> = <empty>")


def test_file_larger_than_the_cap(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    f = tmp_path / "big.toml"
    f.write_bytes((SPECS / "reference.toml").read_bytes() + b"#" * MAX_SPEC_BYTES)
    assert_one_line_error(*run(["spec", "--spec", str(f)], capsys), ": <file> = ", "bytes")


def test_fifo_is_rejected_without_blocking(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    fifo = tmp_path / "spec.toml"
    os.mkfifo(fifo)  # opening it for reading would block forever
    assert_one_line_error(*run(["spec", "--spec", str(fifo)], capsys), "a regular file")


def test_symlink_loop(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    loop = tmp_path / "loop.toml"
    loop.symlink_to(loop)
    assert_one_line_error(*run(["spec", "--spec", str(loop)], capsys), ": <file> = ")


@pytest.mark.skipif(hasattr(os, "geteuid") and os.geteuid() == 0, reason="root reads any file")
def test_unreadable_file(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    f = tmp_path / "secret.toml"
    f.write_bytes((SPECS / "reference.toml").read_bytes())
    f.chmod(0)
    assert_one_line_error(*run(["spec", "--spec", str(f)], capsys), "a readable spec file")


def test_file_name_with_newline_stays_one_line(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    f = tmp_path / "a\nb.toml"
    f.write_bytes(b"[robot]\nn_joints = 0\n")
    assert_one_line_error(*run(["spec", "--spec", str(f)], capsys), "a\\nb.toml", ": robot.n_joints = 0")


# --- specific behaviours of the validation policy --------------------------------------------------------

def _reference_text() -> str:
    return (SPECS / "reference.toml").read_text(encoding="utf-8")


def test_unknown_key_suggests_the_closest_known_key() -> None:
    with pytest.raises(SpecError) as info:
        parse_spec(_reference_text().replace("alpha_iv = 800", "alpha_vi = 800"))
    assert info.value.path == "gains.alpha_vi"
    assert "did you mean 'alpha_iv'?" in info.value.expected


def test_unknown_key_far_from_every_key_lists_them() -> None:
    with pytest.raises(SpecError) as info:
        parse_spec(_reference_text().replace("[cost]", "[cost]\nzzzz = 1"))
    assert info.value.path == "cost.zzzz"
    assert "one of Q, R" in info.value.expected


def test_byte_order_mark_is_accepted() -> None:
    assert parse_spec(b"\xef\xbb\xbf" + _reference_text().encode()) == load_spec(SPECS / "reference.toml")


def test_friction_truth_beyond_rho_bounds_is_accepted() -> None:
    """Policy: implausible but computable physics is an experiment, not an error (verify reports it)."""
    text = _reference_text().replace('fc = ["40 mNm", "36 mNm"]', 'fc = ["400 mNm", "36 mNm"]')
    spec = parse_spec(text)
    assert spec.plant.friction.fc[0] - spec.model.fc[0] > spec.bounds.rho_fc[0]


def test_cross_field_error_names_the_joint_when_the_spec_lists_joints() -> None:
    text = _reference_text().replace("gamma_p = 1.9", "gamma_p = [1.9, 1e-4]")
    with pytest.raises(SpecError) as info:
        parse_valid_spec(text)
    assert info.value.path == "gains.gamma_p[1]"


def test_game_feasibility_only_binds_for_the_game_initialisation() -> None:
    text = _reference_text().replace("R = 1.0", "R = 1e7")
    with pytest.raises(SpecError):
        parse_valid_spec(text)
    spec = parse_valid_spec(text.replace('critic_init = "game"', 'critic_init = "zero"'))
    assert spec.cost.R == (1e7, 1e7)


def test_axis_within_tolerance_is_accepted() -> None:
    text = _reference_text().replace("z_motor = [[0.0, 1.0, 0.0],", "z_motor = [[0.0, 0.70710678, 0.70710678],")
    assert parse_spec(text).robot.z_motor[0] == (0.0, 0.70710678, 0.70710678)


def test_units_convert_once_to_si() -> None:
    spec = load_spec(SPECS / "reference.toml")
    assert spec.model.motor_inertia == (1.2e-5, 1.2e-5)  # "120 g*cm^2"
    assert spec.model.fb == (0.012, 0.012)  # "12 mNm*s/rad" (E10)
    assert spec.controller.sample_period == 0.25e-3


# --- Hypothesis: mutations of the shipped specs -----------------------------------------------------------

Loc = tuple[str | int, ...]


def display(loc: Loc) -> str:
    out = ""
    for part in loc:
        out += f"[{part}]" if isinstance(part, int) else (f".{part}" if out else part)
    return out


def locations(node: Any, loc: Loc = ()) -> list[tuple[Loc, Any]]:
    """Every table, key, list and list element of a parsed spec, below the root."""
    found: list[tuple[Loc, Any]] = []
    children = node.items() if isinstance(node, dict) else enumerate(node) if isinstance(node, list) else []
    for key, child in children:
        found.append(((*loc, key), child))
        found += locations(child, (*loc, key))
    return found


def get(doc: Any, loc: Loc) -> Any:
    for part in loc:
        doc = doc[part]
    return doc


def put(doc: Any, loc: Loc, value: Any) -> None:
    get(doc, loc[:-1])[loc[-1]] = value


def meta_of(loc: Loc) -> dict[str, Any] | None:
    f = field_at(display(loc))
    return dict(f.metadata) if f is not None else None


ALL_LOCS = {name: locations(doc) for name, doc in SHIPPED.items()}


def _scalar_locs(name: str) -> list[Loc]:
    return [loc for loc, v in ALL_LOCS[name] if not isinstance(v, (dict, list))]


@st.composite
def spec_and_location(draw: st.DrawFn, kinds: tuple[str, ...] = ("any",)) -> tuple[str, Loc]:
    name = draw(st.sampled_from(sorted(SHIPPED)))
    locs = [loc for loc, v in ALL_LOCS[name] if _kind(loc, v) in kinds or "any" in kinds]
    return name, draw(st.sampled_from(locs))


def _kind(loc: Loc, value: Any) -> str:
    if isinstance(value, dict):
        return "table"
    if isinstance(value, list):
        return "list"
    return "scalar"


def wrong_type_for(loc: Loc, value: Any) -> st.SearchStrategy[Any]:
    import datetime

    meta = meta_of(loc)
    common = [datetime.date(2020, 1, 1), {"x": 1}]
    if isinstance(value, dict):
        return st.sampled_from([1, "table", True, [1, 2]])
    if meta is None:
        raise AssertionError(f"no schema field for {display(loc)}")
    if "choices" in meta:
        return st.sampled_from([1, 2.5, True, [], *common, "not_a_switch_value"])
    if meta.get("bool"):
        return st.sampled_from([1, 0, "true", 1.5, [], *common])
    if meta.get("text"):
        return st.sampled_from([1, True, 2.5, [], *common])
    if "int" in meta:
        return st.sampled_from([1.5, "3", True, [], *common])
    return st.sampled_from([True, False, "not a number", "3 furlongs", *common])


# cheap examples over a wide space (every leaf of every shipped spec): three times the profile's; drawing a
# location walks a whole spec (too_slow)
@ci_examples(300, suppress_health_check=[HealthCheck.too_slow])
@given(st.data())
def test_mutation_wrong_type_names_the_leaf(data: st.DataObject) -> None:
    name, loc = data.draw(spec_and_location())
    doc = copy.deepcopy(SHIPPED[name])
    put(doc, loc, data.draw(wrong_type_for(loc, get(doc, loc))))
    with pytest.raises(SpecError) as info:
        spec_from_dict(doc)
    assert info.value.path == display(loc)
    assert "\n" not in str(info.value)


@ci_examples(300)
@given(st.data(), st.sampled_from([math.nan, math.inf, -math.inf]))
def test_mutation_nan_or_inf_names_the_leaf(data: st.DataObject, bad: float) -> None:
    name, loc = data.draw(spec_and_location())
    doc = copy.deepcopy(SHIPPED[name])
    put(doc, loc, bad)
    with pytest.raises(SpecError) as info:
        spec_from_dict(doc)
    assert info.value.path == display(loc)


def _signed_leaves(name: str) -> list[Loc]:
    """Scalar leaves whose field is > 0 or >= 0 (integers: every lower bound is >= 0)."""
    out = []
    for loc in _scalar_locs(name):
        meta = meta_of(loc)
        if meta is not None and ("int" in meta or meta.get("check") in ("pos", "nonneg")):
            out.append(loc)
    return out


SIGNED = {name: _signed_leaves(name) for name in SHIPPED}


@ci_examples(300)
@given(st.data(), st.floats(min_value=1e-300, max_value=1e300))
def test_mutation_negative_names_the_leaf(data: st.DataObject, magnitude: float) -> None:
    name = data.draw(st.sampled_from(sorted(SHIPPED)))
    loc = data.draw(st.sampled_from(SIGNED[name]))
    doc = copy.deepcopy(SHIPPED[name])
    meta = meta_of(loc)
    assert meta is not None
    if "int" in meta:
        bad: Any = -1 - int(min(magnitude, 1e6))
    elif data.draw(st.booleans()):
        bad = -magnitude
    else:  # the same through a unit string, so the sign survives the unit conversion
        unit = data.draw(st.sampled_from(sorted(UNITS[meta["dim"]])))
        bad = f"-{magnitude!r} {unit}".rstrip()
    put(doc, loc, bad)
    with pytest.raises(SpecError) as info:
        spec_from_dict(doc)
    assert info.value.path == display(loc)


DEFAULTED = {"meta.description", "meta.format_version", "reference.offset"}


def _keys(name: str) -> list[Loc]:
    return [loc for loc, _ in ALL_LOCS[name] if isinstance(loc[-1], str)]


@ci_examples(300)
@given(st.data())
def test_mutation_dropped_key_names_it_or_takes_its_default(data: st.DataObject) -> None:
    name = data.draw(st.sampled_from(sorted(SHIPPED)))
    loc = data.draw(st.sampled_from(_keys(name)))
    doc = copy.deepcopy(SHIPPED[name])
    del get(doc, loc[:-1])[loc[-1]]
    if display(loc) in DEFAULTED:
        spec = spec_from_dict(doc)  # a key with a default may be left out
        section, key = display(loc).split(".")
        default = {"description": "", "format_version": 1, "offset": (0.0,) * spec.n}[key]
        assert getattr(getattr(spec, section), key) == default
        return
    with pytest.raises(SpecError) as info:
        spec_from_dict(doc)
    assert info.value.path == display(loc)
    assert "missing" in info.value.expected


def _tables(name: str) -> list[Loc]:
    return [(), *[loc for loc, v in ALL_LOCS[name] if isinstance(v, dict)]]


@ci_examples(150)
@given(st.data(), st.from_regex(r"[a-z][a-z0-9_]{0,15}", fullmatch=True),
       st.one_of(st.integers(), st.text(max_size=5), st.booleans(), st.floats(allow_nan=False)))
def test_mutation_unknown_key_names_it(data: st.DataObject, key: str, value: Any) -> None:
    name = data.draw(st.sampled_from(sorted(SHIPPED)))
    table = data.draw(st.sampled_from(_tables(name)))
    doc = copy.deepcopy(SHIPPED[name])
    target = get(doc, table)
    known = {f.split(".")[len(table)] for f, _ in iter_fields() if f.startswith(display(table) + ".") or not table}
    if key in known or key in target:
        return  # not unknown: nothing to test for this draw
    target[key] = value
    with pytest.raises(SpecError) as info:
        spec_from_dict(doc)
    assert info.value.path == display((*table, key))
    assert "a known key of" in info.value.expected


@ci_examples(200)
@given(st.data(), st.sampled_from([0, 1, 3, 4, 1000]))
def test_mutation_wrong_length_names_the_list(data: st.DataObject, new_len: int) -> None:
    name = data.draw(st.sampled_from(sorted(SHIPPED)))
    loc = data.draw(st.sampled_from([loc for loc, v in ALL_LOCS[name] if isinstance(v, list)]))
    doc = copy.deepcopy(SHIPPED[name])
    old = get(doc, loc)
    if new_len == len(old):
        new_len = len(old) + 1
    put(doc, loc, [old[i % len(old)] for i in range(new_len)])
    with pytest.raises(SpecError) as info:
        spec_from_dict(doc)
    assert info.value.path == display(loc)


# --- the dump round trip --------------------------------------------------------------------------------

@pytest.mark.parametrize("name", ["reference.toml", "paper.toml"])
def test_shipped_specs_round_trip(name: str) -> None:
    spec = load_spec(SPECS / name)
    text = dump_spec(spec)
    assert parse_spec(text) == spec
    assert dump_spec(parse_spec(text)) == text


def test_spec_command_prints_the_dump(capsys: pytest.CaptureFixture[str]) -> None:
    rc, out, err = run(["spec", "--spec", str(SPECS / "paper.toml")], capsys)
    assert (rc, err) == (0, "")
    assert parse_spec(out) == load_spec(SPECS / "paper.toml")


@given(st.floats(allow_nan=False, allow_infinity=False))
def test_float_literal_round_trips(x: float) -> None:
    back = tomllib.loads(f"x = {toml_value(x)}")["x"]
    assert back == x and math.copysign(1.0, back) == math.copysign(1.0, x)


@given(st.text())
def test_string_literal_round_trips(s: str) -> None:
    assert tomllib.loads(f"x = {toml_value(s)}")["x"] == s


#: Fields tied to others by cross-field rules (Nyquist, dt | T, game feasibility); drawn jointly below.
COUPLED = {"controller.sample_period", "plant.dt", "controller.velocity_filter_hz", "controller.ldot_filter_hz",
           "reference.duration", "gains.gamma_p", "cost.R", "model.motor_inertia", "model.gear",
           "plant.collisions.amplitude", "plant.collisions.duration", "plant.collisions.gap",
           "robot.z_link", "robot.z_motor", "robot.n_joints",
           # left out: planar specs here; a URDF names a file (tests/spec/test_spec_urdf.py,
           # tests/spec/test_urdf_chains.py)
           "robot.urdf", "robot.base_link", "robot.tip_link", "robot.locked"}


def _number(path: str, check: str) -> st.SearchStrategy[float]:
    if path.split(".")[0] in ("bounds", "plant") and not path.startswith("plant.compliance"):
        pos = st.floats(min_value=5e-324, allow_infinity=False)  # double only: the whole range
    else:
        pos = st.floats(min_value=1e-6, max_value=1e6)  # float32 build and divisor products stay in range
    if check == "pos":
        return pos
    if check == "nonneg":
        return st.one_of(st.just(0.0), pos)
    return st.one_of(st.just(0.0), pos, pos.map(lambda v: -v))


@st.composite
def unit_vector(draw: st.DrawFn) -> list[float]:
    v = draw(st.lists(st.floats(-1, 1), min_size=3, max_size=3).filter(lambda v: math.hypot(*v) > 0.1))
    norm = math.hypot(*v)
    return [c / norm for c in v]


#: The reference spec in SI with every per-joint value as a list (the dump's form).
REFERENCE_SI = tomllib.loads(dump_spec(load_spec(SPECS / "reference.toml")))


@st.composite
def valid_documents(draw: st.DrawFn) -> dict[str, Any]:
    """Valid specs: every field of the schema drawn within its domain, n in 1..4, coupled fields jointly."""
    base = REFERENCE_SI
    doc = copy.deepcopy(base)
    n = draw(st.integers(1, 4))
    doc["robot"]["n_joints"] = n
    axis = draw(unit_vector())  # a planar arm: link axes parallel or antiparallel
    doc["robot"]["z_link"] = [axis if draw(st.booleans()) else [-c for c in axis] for _ in range(n)]
    doc["robot"]["z_motor"] = [draw(unit_vector()) for _ in range(n)]
    for path, f in iter_fields():
        meta = f.metadata
        *tables, key = path.split(".")
        table = get(doc, tuple(tables))
        if path in COUPLED:
            if meta.get("per_joint"):
                table[key] = [base_value for base_value in get(base, tuple(path.split(".")))[:1]] * n
            continue
        if "choices" in meta:
            table[key] = draw(st.sampled_from(meta["choices"]))
        elif meta.get("bool"):
            table[key] = draw(st.booleans())
        elif meta.get("text"):
            free_text = st.text(max_size=30).filter(lambda s: s.isprintable() and "*/" not in s)
            name_text = st.from_regex(r"[A-Za-z0-9][A-Za-z0-9_.-]{0,20}", fullmatch=True)
            table[key] = draw(name_text if key == "name" else free_text)
        elif "int" in meta:
            lo, hi = meta["int"]
            table[key] = draw(st.integers(lo, hi))
        elif meta.get("per_joint"):
            num = _number(path, meta["check"])
            table[key] = draw(st.one_of(num, st.lists(num, min_size=n, max_size=n)))
        else:
            table[key] = draw(_number(path, meta["check"]))
    # E9 cross-field limit: c_F * tau_clamp <= TAN_PRODUCT_MAX (the tan clamp of (13) in float32)
    c_F = doc["model"]["c_F"]
    c_F = c_F if isinstance(c_F, list) else [c_F] * n
    # a factor below 1: c * (x / c) may round above x
    doc["model"]["tau_clamp"] = [draw(st.floats(1e-6, 0.999)) * TAN_PRODUCT_MAX / c for c in c_F]
    # the degraded mode's safe torque is a command the saturation (71) could give: |u_safe| <= u_max
    u_max = doc["model"]["u_max"]
    u_max = u_max if isinstance(u_max, list) else [u_max] * n
    fraction = st.one_of(st.just(0.0), st.floats(1e-6, 1.0), st.floats(-1.0, -1e-6))  # float32 normal range
    doc["degraded"]["safe_torque"] = [draw(fraction) * u for u in u_max]
    T = draw(st.sampled_from([1e-4, 2.5e-4, 5e-4, 1e-3]))
    doc["controller"]["sample_period"] = T
    doc["plant"]["dt"] = T / draw(st.integers(1, 50))
    doc["controller"]["velocity_filter_hz"] = draw(st.floats(1.0, 0.45 / T))
    doc["controller"]["ldot_filter_hz"] = draw(st.floats(1.0, 0.45 / T))
    doc["reference"]["duration"] = draw(st.floats(T, 1e4))
    for pair in ("amplitude", "duration", "gap"):
        lo = 0.0 if pair == "amplitude" else 1e-6
        doc["plant"]["collisions"][pair] = sorted(draw(st.lists(st.floats(lo, 1e3), min_size=2, max_size=2)))
    return doc


# a valid document is a whole spec drawn leaf by leaf (too_slow), and each example loads and dumps it
@ci_examples(60, suppress_health_check=[HealthCheck.too_slow])
@given(valid_documents())
def test_dump_round_trips_valid_specs(doc: dict[str, Any]) -> None:
    spec = spec_from_dict(doc)
    text = dump_spec(spec)
    assert parse_spec(text) == spec
    assert dump_spec(parse_spec(text)) == text
