"""The shared build (``mrm_codegen/pipeline/build.py``): one cache of the controller functions per structure,
method and parameter declaration, from which validation, generate, simulate and verify all take them."""

from __future__ import annotations

import pytest
from tests_paths import SPECS

from mrm_codegen import generate
from mrm_codegen.errors import UserError
from mrm_codegen.pipeline import build
from mrm_codegen.pipeline.inputs import degraded_rule
from mrm_codegen.simulate import generated as sim_generated
from mrm_codegen.symbolic import layout
from mrm_codegen.symbolic.layout import Structure
from mrm_codegen.symbolic.port_layout import Field
from mrm_codegen.validation import load_valid_spec
from mrm_codegen.verify.model import ControllerModel


def _clear() -> None:
    for f in (build._functions, build._components, build._programs, build._library, build._checked):
        f.cache_clear()


@pytest.fixture
def counted(monkeypatch):
    """Counts of the symbolic builders' calls, with the pipeline's caches emptied before and after."""
    calls = {"init": 0, "step": 0, "components": 0}

    def counting(name, f):
        def wrapped(st):
            calls[name] += 1
            return f(st)
        return wrapped

    monkeypatch.setattr(build, "build_init", counting("init", build.build_init))
    monkeypatch.setattr(build, "build_step", counting("step", build.build_step))
    monkeypatch.setattr(build, "build_components", counting("components", build.build_components))
    _clear()
    yield calls
    _clear()


def test_generate_builds_the_functions_once(counted) -> None:
    """Validation (its checked parameters), the C library, the NumPy module, the manifest and the budgets
    of one ``generate`` share one build."""
    spec = load_valid_spec(None)
    files = generate.build_files(spec, SPECS / "reference.toml", "both", shipped=True)
    assert {"c/mrm_aci.c", "c/mrm_aci_f32.c", "numpy/mrm_aci.py", "manifest.json"} <= set(files)
    assert counted == {"init": 1, "step": 1, "components": 1}


def test_every_consumer_sees_the_same_functions(reference_spec) -> None:
    """generate's, simulate's and verify's step are one object (no consumer builds its own)."""
    st = Structure.from_spec(reference_spec)
    init, step = build.controller_functions(st)
    g_step, g_init, g_comps = build.build_functions(reference_spec)
    model = ControllerModel(reference_spec)
    assert g_step is step and g_init is init and model.step is step and model.init is init
    assert tuple(g_comps) == build.component_functions(st)
    assert build.controller_functions(st, "baseline")[1].name == "baseline_step"
    # simulate's in-memory library is the pipeline's (the cache returns the very text)
    defaults = tuple(float(v) for v in range(step.port("params").size))
    rule = degraded_rule(reference_spec)
    assert sim_generated.proposed_library(st, sim_generated.LibraryValues(defaults, rule)) is \
        build.controller_library(st, defaults, "double", sim_generated.BANNER, degraded=rule)


def test_an_extended_declaration_gets_new_functions(reference_spec, monkeypatch) -> None:
    """The declaration is part of the cache key: functions built before a gain is declared are not reused."""
    st = Structure.from_spec(reference_spec)
    before = build.controller_functions(st)[1]
    monkeypatch.setattr(layout, "JOINT_PARAM_FIELDS",
                        (*layout.JOINT_PARAM_FIELDS, Field("kappa_cache", "1", "a test gain", source="gains.x")))
    after = build.controller_functions(st)[1]
    assert after is not before
    assert "j1_kappa_cache" in [s.name for s in after.port("params").signals]
    assert "kappa_cache" in [s.name for s in build.component_functions(st)[0].port("jparams").signals]


def test_an_unknown_method_is_one_user_error(reference_spec) -> None:
    with pytest.raises(UserError, match=r"method = 'other': expected one of proposed, baseline"):
        build.controller_functions(Structure.from_spec(reference_spec), "other")
