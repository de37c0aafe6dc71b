"""The one build of the controller: its IR functions, their lowering, the C library and the NumPy module.

``generate`` (the ``generated/`` folder), ``simulate`` (the compiled and the Python loops), ``verify`` (the
step and init it evaluates), ``validation`` (the parameters the generated ``check_params`` holds) and the
fuzz tables all take the controller from here, so they build the same functions the same way, and a
command builds them once: every builder is cached per controller structure, method and parameter
declaration (:func:`mrm_codegen.symbolic.layout.joint_param_fields`, part of the key so that a declaration
extended at run time, as ``tests/symbolic/test_layout.py`` does, never meets functions built before it).

| what | function | methods |
|---|---|---|
| ``init``, ``step`` | :func:`controller_functions` | proposed, baseline (docs/baseline.md B1), super_twisting (B4) |
| the component laws | :func:`component_functions` | proposed |
| ``[init, step, *components]`` in the library's order | :func:`library_functions` | proposed |
| their schedules (lowering) | :func:`programs` | proposed |
| the C library ``mrm_aci{,_f32}.{h,c}`` | :func:`controller_library` | proposed |
| the step's params-only values hoisted into ``prepare`` | :func:`prepared_split` | proposed |
| the NumPy module | :func:`numpy_module` | proposed |
| the baseline's C functions for the compiled loop | :func:`controller_cores` | any |
| the parameters ``check_params`` holds to its range | :func:`checked_params` | proposed |
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from functools import cache

from mrm_codegen.backends import c, contract, numpy_backend, prepare
from mrm_codegen.backends.degraded import DegradedRule
from mrm_codegen.backends.schedule import Program, lower
from mrm_codegen.errors import UserError
from mrm_codegen.options import MathLib, Precision
from mrm_codegen.spec.schema import Spec
from mrm_codegen.symbolic import baseline
from mrm_codegen.symbolic.components import build_components
from mrm_codegen.symbolic.controller import build_init, build_step
from mrm_codegen.symbolic.ir import Function
from mrm_codegen.symbolic.layout import Structure, joint_param_fields
from mrm_codegen.symbolic.port_layout import Field

#: the controllers the tool builds: the paper's and the "existing method" baselines (docs/baseline.md B1, the
#: weak reconstruction; B4, super-twisting with integral action), the baselines simulation-only
METHODS = ("proposed", "baseline", "super_twisting")

_Declared = tuple[Field, ...]


@cache
def _functions(st: Structure, method: str, declared: _Declared) -> tuple[Function, Function]:
    if method == "proposed":
        return build_init(st), build_step(st)
    if method in baseline.ROBUST:
        return baseline.build_baseline_init(st, method), baseline.build_baseline_step(st, method)
    raise UserError(f"method = {method!r}: expected one of {', '.join(METHODS)}")


def controller_functions(st: Structure, method: str = "proposed") -> tuple[Function, Function]:
    """(init, step) IR functions of ``method``, built once per structure and declaration."""
    return _functions(st, method, joint_param_fields())


@cache
def _components(st: Structure, declared: _Declared) -> tuple[Function, ...]:
    return tuple(build_components(st))


def component_functions(st: Structure) -> tuple[Function, ...]:
    """The proposed law's component functions (``symbolic/components.py``), in the manifest's order."""
    return _components(st, joint_param_fields())


def library_functions(st: Structure) -> list[Function]:
    """``[init, step, *components]``: the functions of the generated library, in its order."""
    return [*controller_functions(st), *component_functions(st)]


@cache
def _programs(st: Structure, declared: _Declared) -> Mapping[str, Program]:
    return {fn.name: lower(fn) for fn in library_functions(st)}


def programs(st: Structure) -> Mapping[str, Program]:
    """The schedule of each library function by name (lowered once; every printer of a command reuses it)."""
    return _programs(st, joint_param_fields())


@cache
def _library(st: Structure, default_params: tuple[float, ...], precision: Precision, banner: tuple[str, ...],
             degraded: DegradedRule, declared: _Declared, math: MathLib) -> dict[str, str]:
    init, step = controller_functions(st)
    return c.emit_controller_library(step, init, component_functions(st), list(default_params), precision,
                                     degraded=degraded, banner=banner, programs=programs(st), math=math)


def controller_library(st: Structure, default_params: Sequence[float], precision: Precision | str,
                       banner: Sequence[str] = (), *, degraded: DegradedRule,
                       math: MathLib | str = MathLib.LIBM) -> dict[str, str]:
    """The C library of one precision (``c.LIBRARY_NAMES``): header and source text by file name, with
    ``default_params`` in its initializer and ``degraded`` the flat API's degraded mode (the spec's
    ``[degraded]`` table, :func:`mrm_codegen.pipeline.inputs.degraded_rule`). ``generate`` writes it,
    ``simulate`` and ``fmu`` compile it. ``math``: ``libm`` or ``kernels`` (``c.MATH_MODES``), or the simulation's
    ``deterministic`` (``backends/c/math_kernels.py``)."""
    return _library(st, tuple(default_params), Precision.parse(precision, "precision"), tuple(banner), degraded,
                    joint_param_fields(), MathLib.parse(math, "math", internal=True))


def prepared_split(st: Structure) -> prepare.Split:
    """The step's schedule cut into ``prepare`` and ``step_prepared`` (:func:`prepare.split`; the C library
    makes the same cut of the same program)."""
    return prepare.split(programs(st)["step"])


def numpy_module(st: Structure, prefix: str, banner: Sequence[str], default_params: Sequence[float],
                 param_names: Sequence[str] = ()) -> str:
    """The NumPy module of the library functions (same names and input order as the C ABI), and the
    prepared pair ``prepare``/``step_prepared`` (unchecked, like every NumPy function); ``param_names``: the
    ``params`` port's element names, printed as ``PARAM_NAMES``/``PARAM_INDEX`` beside ``DEFAULT_PARAMS``."""
    cut = prepared_split(st)
    progs = {**programs(st), cut.prepare.fn.name: cut.prepare, cut.step_prepared.fn.name: cut.step_prepared}
    return numpy_backend.emit_module([*library_functions(st), cut.prepare.fn, cut.step_prepared.fn], prefix,
                                     list(banner), list(default_params), progs, param_names=list(param_names))


def controller_cores(st: Structure, method: str, names: tuple[str, str],
                     kernels: Mapping[str, str] | None = None) -> str:
    """C text of ``method``'s init and step as two static self-contained functions named ``names``
    (the compiled loop's controller when it is not the generated library, i.e. the baseline); ``kernels``: the
    functions the C calls instead of libm's (:class:`~mrm_codegen.backends.c.CPrinter`)."""
    init, step = controller_functions(st, method)
    return c.emit_c_core(init, names[0], static=True, kernels=kernels) + "\n" + \
        c.emit_c_core(step, names[1], static=True, kernels=kernels)


@cache
def _checked(st: Structure, declared: _Declared) -> tuple[contract.CheckedParam, ...]:
    init, step = controller_functions(st)
    return contract.checked_params(step, init)


def checked_params(st: Structure) -> tuple[contract.CheckedParam, ...]:
    """The proposed controller's parameters held to ``contract.DIVISOR_RANGE`` (:func:`contract.checked_params`
    of its step and init), found once: the spec validation refuses a spec on them, the manifest lists them."""
    return _checked(st, joint_param_fields())


def build_functions(spec: Spec) -> tuple[Function, Function, list[Function]]:
    """(step, init, components) of the proposed controller for ``spec``."""
    st = Structure.from_spec(spec)
    init, step = controller_functions(st)
    return step, init, list(component_functions(st))
