"""The typed options (mrm_codegen/options.py, issue 23): every accepted spelling parses to its member, a wrong
one is one line naming the option and the accepted values, the CLI's choices are the enums' spellings, and no
module below the CLI compares an option's spelling (an AST walk of the package)."""

from __future__ import annotations

import ast
import subprocess
import sys

import pytest
from tests_paths import ROOT

from mrm_codegen.cli import build_parser
from mrm_codegen.errors import UserError
from mrm_codegen.options import MATH_CHOICES, MathLib, Options, Precision, TargetName

PACKAGE = ROOT / "mrm_codegen"

#: every spelling of an option value: a comparison with one of these outside options.py is an option re-checked
#: by string below the CLI boundary
SPELLINGS = frozenset({*Precision, *MathLib, *TargetName, "both"})

#: the one module allowed to compare them (it defines the spellings)
ALLOWED = {"mrm_codegen/options.py"}


def test_every_precision_spelling_parses():
    assert [Precision.parse(s) for s in ("double", "single")] == [Precision.DOUBLE, Precision.SINGLE]
    assert Precision.parse(Precision.SINGLE) is Precision.SINGLE
    # the properties the back ends print with, against the C standard's spellings
    assert [(p.c_type, p.function_suffix, p.literal_suffix, p.bits) for p in Precision] == [
        ("double", "", "", 64), ("float", "f", "F", 32)]


def test_every_math_and_target_spelling_parses():
    assert [MathLib.parse(s) for s in ("libm", "kernels")] == [MathLib.LIBM, MathLib.KERNELS]
    assert MathLib.parse("deterministic", internal=True) is MathLib.DETERMINISTIC
    assert [TargetName.parse(s) for s in ("host", "cortex-m4f", "cortex-m7")] == list(TargetName)
    assert [m.uses_kernels for m in MathLib] == [False, True, True]


@pytest.mark.parametrize(("spelling", "precisions"), [
    ("double", (Precision.DOUBLE,)), ("single", (Precision.SINGLE,)),
    ("both", (Precision.DOUBLE, Precision.SINGLE))])
def test_generate_precision_spellings(spelling, precisions):
    o = Options.parse(spelling, "kernels", "cortex-m7", both=True)
    assert o == Options(precisions, MathLib.KERNELS, TargetName.CORTEX_M7)
    assert o.precision_spelling == spelling
    assert o.has_single is (Precision.SINGLE in precisions)


@pytest.mark.parametrize(("call", "message"), [
    (lambda: Options.parse("quad"), "--precision = 'quad': expected one of double, single"),
    (lambda: Options.parse("both"), "--precision = 'both': expected one of double, single"),
    (lambda: Options.parse("half", both=True), "--precision = 'half': expected one of double, single, both"),
    (lambda: Options.parse(math="fast"), "--math = 'fast': expected one of libm, kernels"),
    # the simulation's mode is no option of a command
    (lambda: Options.parse(math="deterministic"), "--math = 'deterministic': expected one of libm, kernels"),
    (lambda: Options.parse(target="m0"), "--target = 'm0': expected one of host, cortex-m4f, cortex-m7"),
    (lambda: Precision.parse("Double", "precision"), "precision = 'Double': expected one of double, single"),
])
def test_a_wrong_spelling_is_one_line_naming_the_option(call, message):
    with pytest.raises(UserError) as info:
        call()
    assert str(info.value) == message
    assert "\n" not in str(info.value)


def test_the_one_precision_of_a_two_library_options_is_an_error():
    with pytest.raises(ValueError, match="2 precisions"):
        _ = Options.parse("both", both=True).precision


def test_the_cli_choices_are_the_enums_spellings():
    """argparse rejects a bad spelling first (its message is in docs/reliability.md's corpus); its choices
    must be the ones Options.parse accepts, or a value could pass one and fail the other."""
    sub = {a.dest: a for a in build_parser()._actions if a.dest == "command"}["command"].choices
    opts = {cmd: {a.dest: a for a in sub[cmd]._actions} for cmd in ("generate", "simulate", "fmu")}
    assert tuple(opts["generate"]["precision"].choices) == ("double", "single", "both")
    assert tuple(opts["generate"]["math"].choices) == tuple(MATH_CHOICES) == tuple(opts["fmu"]["math"].choices)
    assert tuple(opts["generate"]["target"].choices) == tuple(TargetName)
    for cmd in ("simulate", "fmu"):
        assert tuple(opts[cmd]["precision"].choices) == tuple(Precision)


def _option_comparisons(source: str) -> list[tuple[int, str]]:
    """(line, spelling) of every comparison (==, !=, in, not in, is) with an option's spelling as a constant,
    alone or inside a literal tuple/list/set."""
    found = []
    for node in ast.walk(ast.parse(source)):
        if not isinstance(node, ast.Compare):
            continue
        for operand in [node.left, *node.comparators]:
            items = operand.elts if isinstance(operand, ast.Tuple | ast.List | ast.Set) else [operand]
            found += [(node.lineno, e.value) for e in items
                      if isinstance(e, ast.Constant) and isinstance(e.value, str) and e.value in SPELLINGS]
    return found


def test_no_string_comparison_of_an_option_below_the_cli():
    bad = {}
    for f in sorted(PACKAGE.rglob("*.py")):
        rel = str(f.relative_to(ROOT))
        if rel not in ALLOWED and (hits := _option_comparisons(f.read_text(encoding="utf-8"))):
            bad[rel] = hits
    assert bad == {}, "compare the enum of mrm_codegen/options.py instead: " + repr(bad)


def test_the_comparison_finder_can_fail():
    src = ('a = precision == "double"\nb = "kernels" != math\nc = p in ("single", "x")\n'
           'd = ct == "float"\ne = precision is Precision.DOUBLE\n')
    assert _option_comparisons(src) == [(1, "double"), (2, "kernels"), (3, "single")]


def test_the_options_module_imports_only_errors():
    """It sits in its own layer just above ``errors`` (tests/project/test_architecture.py), so the back ends may
    see it."""
    code = ("import sys, mrm_codegen.options; "
            "print(sorted(m for m in sys.modules if m.startswith('mrm_codegen')))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, cwd=ROOT)
    assert out.stdout.strip() == "['mrm_codegen', 'mrm_codegen.errors', 'mrm_codegen.options']"
