"""Shared fixtures: the shipped specs, their structures and parameter vectors; the order modules run in."""

from __future__ import annotations

import os
import signal
from collections.abc import Mapping
from types import MappingProxyType

import numpy as np
import pytest
from hypothesis import settings
from hypothesis_budget import CI_EXAMPLES
from tests_paths import SPECS

from mrm_codegen.backends.casadi import to_casadi
from mrm_codegen.generate import build_files
from mrm_codegen.pipeline.build import build_functions
from mrm_codegen.spec import load_spec, shipped_spec_path
from mrm_codegen.symbolic.controller import build_step
from mrm_codegen.symbolic.ir import Function
from mrm_codegen.symbolic.layout import Structure
from mrm_codegen.symbolic.parameters import param_values
from mrm_codegen.validation import load_valid_spec
from mrm_codegen.verify.linearisation import LoopModel, build_loop
from mrm_codegen.verify.model import ControllerModel

# Hypothesis profiles (docs/testing.md), chosen by MRM_HYPOTHESIS_PROFILE (or Hypothesis's own
# --hypothesis-profile). A test with a count of its own states it under ci (hypothesis_budget.ci_examples) and runs the
# same share of the others. No deadline in any: every test that set anything had turned it off, since a
# wall-clock limit per example fails at random on a loaded machine, which says nothing about the code.
settings.register_profile("ci", max_examples=CI_EXAMPLES, deadline=None, print_blob=True)
# The quick tier: a tenth of the examples, so a change of the math is seen in minutes, not proved thorough.
settings.register_profile("quick", max_examples=CI_EXAMPLES // 10, deadline=None)
# A deeper search of the module being changed (ten times ci's; run it one module at a time).
settings.register_profile("dev", max_examples=CI_EXAMPLES * 10, deadline=None, print_blob=True)
settings.load_profile(os.environ.get("MRM_HYPOTHESIS_PROFILE", "ci"))


@pytest.fixture(scope="session")
def reference_spec():
    return load_spec(SPECS / "reference.toml")


@pytest.fixture(scope="session")
def paper_spec():
    return load_spec(SPECS / "paper.toml")


@pytest.fixture(scope="session")
def reference_structure(reference_spec):
    return Structure.from_spec(reference_spec)


@pytest.fixture(scope="session")
def reference_params(reference_spec):
    return np.array(param_values(reference_spec))


@pytest.fixture(scope="session")
def reference_step(reference_structure) -> Function:
    """The shipped spec's step IR from the symbolic builder itself (``build_step``, not the pipeline's cache),
    for the modules that check the builder's output against CasADi, mpmath and ball arithmetic."""
    return build_step(reference_structure)


@pytest.fixture(scope="session")
def reference_step_casadi(reference_step):
    """``to_casadi`` of ``reference_step`` (a CasADi Function: called, never changed)."""
    return to_casadi(reference_step)


@pytest.fixture(scope="session")
def reference_model(reference_spec) -> ControllerModel:
    """verify's view of the shipped spec (its CasADi step and init are converted on first use, then kept): one per
    worker for the verify modules that each built their own."""
    return ControllerModel(reference_spec)


@pytest.fixture(scope="session")
def reference_loop(reference_model) -> LoopModel:
    """The shipped spec's sampled-data loop (verify/linearisation.py), read by the loop and the quantisation
    modules; no test changes it (a LoopModel is read through its methods)."""
    return build_loop(reference_model)


@pytest.fixture(scope="session")
def reference_functions() -> Mapping[str, Function]:
    """The shipped spec's controller functions by name (init, step, the components), read-only."""
    step, init, comps = build_functions(load_spec(None))
    return MappingProxyType({f.name: f for f in (init, step, *comps)})


@pytest.fixture(scope="session")
def shipped_recording():
    """The first 1000 controller samples of the shipped spec's closed loop (``record_controller_inputs``: meas,
    ref, state and u per sample, read-only), the inputs both firmware modules replay under QEMU."""
    from mrm_codegen.simulate.record import record_controller_inputs  # the closed loop: only when asked for

    return record_controller_inputs(load_valid_spec(None), 1000)


@pytest.fixture(scope="session")
def kernels_build() -> Mapping[str, bytes]:
    """``generate --math kernels`` of the shipped spec, both precisions (file name → bytes, read-only): built once
    per worker for the modules that check it (about 7 s each time)."""
    return MappingProxyType(build_files(load_spec(None), shipped_spec_path(), "both", shipped=True, math="kernels"))


def _signal_state() -> tuple[object, ...]:
    return (signal.getsignal(signal.SIGINT), signal.getsignal(signal.SIGTERM),
            signal.pthread_sigmask(signal.SIG_BLOCK, ()), signal.sigpending())


@pytest.fixture(autouse=True)
def _signals_as_found():
    """Every test leaves the SIGINT/SIGTERM handlers, the main thread's signal mask and the pending signals
    as it found them (issue 20): a handler, a mask or a signal left behind by one test would otherwise turn
    up as a stray exit 143/130 of an in-process ``main()`` in a later one, or not at all."""
    before = _signal_state()
    yield
    after = _signal_state()
    assert after == before, f"the test changed the process's signal state: {before} -> {after}"


@pytest.hookimpl(tryfirst=True)  # before --ff/--nf (cacheprovider) and -m/-k, which then act on this order
def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    """Modules with a ``slow`` test run first, the others by their number of tests, most first (docs/testing.md).

    pytest-xdist's ``--dist loadfile`` hands out whole modules in collection order (addopts has
    ``--no-loadscope-reorder``, so it keeps this one); xdist's own order, by number of tests, put the few-test
    modules that take minutes last, where one worker ran them alone while the other had finished. Every
    worker sorts the same collection the same way (a stable sort: within a module the order is unchanged)."""
    modules: dict[str, list[pytest.Item]] = {}
    for item in items:
        modules.setdefault(item.nodeid.split("::", 1)[0], []).append(item)

    def first(group: list[pytest.Item]) -> tuple[bool, int]:
        return (not any(it.get_closest_marker("slow") for it in group), -len(group))

    items[:] = [it for group in sorted(modules.values(), key=first) for it in group]


@pytest.fixture
def fail_on_call(monkeypatch):
    """``fail_on_call(owner, "name", n, exc)``: the n-th call of ``owner.name`` from now on raises ``exc`` (a
    KeyboardInterrupt for a Ctrl-C at that moment, an OSError for a full disk); the others run it."""
    def arm(owner: object, name: str, n: int, exc: BaseException) -> None:
        real = getattr(owner, name)
        calls = {"n": 0}

        def failing(*a, **k):
            calls["n"] += 1
            if calls["n"] == n:
                raise exc
            return real(*a, **k)

        monkeypatch.setattr(owner, name, failing)
    return arm
