"""The simulation harness of the C back end (``backends/c/harness.py``): calls bound by port name.

* the flat API's argument names (``library.FLAT_API``) are those of the shipped header's prototypes, so the
  harness's calls of ``mrm_aci_init``/``_step``/``_step_degraded`` follow the library, not a typed-in order;
* :func:`call` puts every argument where its port is and refuses an unbound or unknown port;
* the loop file's plant calls follow the plant functions' ports: a plant whose ports come in another order gets
  its calls in that order;
* ``mrm_sim_run`` is called with its parameters by name and refuses a missing one or a wrong array type before
  any C runs.

The trajectories themselves are checked by test_faults.py (the fault run without a fault is the plain run),
test_simulate_deterministic.py and the closed-loop modules.
"""

from __future__ import annotations

import re

import numpy as np
import pytest
from tests_paths import ROOT

from mrm_codegen.backends.c import harness
from mrm_codegen.backends.c.library import FLAT_API
from mrm_codegen.options import Options
from mrm_codegen.pipeline import interface
from mrm_codegen.pipeline.build import controller_functions
from mrm_codegen.simulate.c_loop import plant_functions
from mrm_codegen.simulate.scenario import make_scenario
from mrm_codegen.spec import load_spec


@pytest.mark.parametrize("precision", ["double", "single"])
def test_the_flat_api_record_is_the_headers_prototypes(precision, reference_spec):
    """FLAT_API against the header the library renders now (not a committed copy)."""
    iface = interface.describe(reference_spec, Options.parse(precision, "libm", "host", both=True))
    header, prefix = ("mrm_aci.h", "mrm_") if precision == "double" else ("mrm_aci_f32.h", "mrm_f32_")
    text = iface.c_library(iface.options.precision, ())[header]
    for fn, names in FLAT_API.items():
        m = re.search(rf"^int {prefix}{fn}\(([^)]*)\);", text, re.M)
        assert m, fn
        got = tuple(re.sub(r"\s+", " ", a).strip().rsplit("*", 1)[1].strip() for a in m.group(1).split(","))
        assert got == names, (fn, got)


def test_call_binds_by_name_and_refuses_a_missing_or_unknown_port():
    assert harness.call("f", ["a", "b", "c"], {"c": "z", "a": "x", "b": "y"}) == "f(x, y, z)"
    with pytest.raises(ValueError, match=r"unbound \['c'\], unknown \[\]"):
        harness.call("f", ["a", "b", "c"], {"a": "x", "b": "y"})
    with pytest.raises(ValueError, match=r"unknown \['d'\]"):
        harness.call("f", ["a", "b"], {"a": "x", "b": "y", "d": "w"})


@pytest.fixture(scope="module")
def baseline():
    s = make_scenario(load_spec(ROOT / "specs" / "reference.toml"), "baseline", 0.01, baseline_gains=(0.3, 0.3))
    return s, controller_functions(s.st, "baseline")


def test_the_plant_calls_follow_the_plant_ports(baseline):
    s, (init, step) = baseline
    plant = plant_functions(s.ps)
    text = harness.loop_source("test", plant, init, step, cores="")
    assert "plant_rk4(x, u, tt, pulse, pparams, x);" in text
    assert "plant_sensors(x, tau_J, u_held, noise_k, pparams, meas);" in text
    # the same plant with its rk4's inputs in another order: the call follows
    rk4 = plant.signatures["plant_rk4"]
    swapped = harness.Signature(rk4.symbol, tuple(reversed(rk4.inputs)), rk4.outputs)
    other = harness.Emitted(plant.text, {**plant.signatures, "plant_rk4": swapped})
    assert "plant_rk4(pparams, pulse, tt, u, x, x);" in harness.loop_source("test", other, init, step, cores="")
    # and the cores' calls follow the controller's ports
    assert "ctrl_step_core(state, meas, ref, params, u, state_next, diag);" in text


def test_tau_j_is_found_in_the_truth_output_by_name(baseline):
    s, (init, step) = baseline
    plant = plant_functions(s.ps)
    out = plant.signatures["plant_outputs"]
    names = out.signals("truth")
    at = [names.index(f"j{i + 1}_tau_J") for i in range(s.st.n)]
    assert f"TAU_J_AT[N] = {{{', '.join(map(str, at))}}};" in harness.loop_source("t", plant, init, step, cores="")
    moved = tuple(reversed(names))
    other = harness.Emitted(plant.text, {**plant.signatures, "plant_outputs": harness.Signature(
        out.symbol, out.inputs, (("truth", moved),))})
    at2 = [moved.index(f"j{i + 1}_tau_J") for i in range(s.st.n)]
    assert at2 != at
    assert f"TAU_J_AT[N] = {{{', '.join(map(str, at2))}}};" in harness.loop_source("t", other, init, step, cores="")


def test_emitted_survives_its_json():
    e = harness.Emitted("int x;", {"f": harness.Signature("f", (("a", ("a0", "a1")),), (("b", ("b0",)),))})
    assert harness.Emitted.from_json(e.to_json()) == e


def test_the_run_is_called_by_name_and_checks_its_arrays():
    loop = harness.Loop.__new__(harness.Loop)  # no library: the checks come before any C runs
    with pytest.raises(TypeError, match=r"unbound \['k0'"):
        loop(**{name: None for name, _ in harness.RUN_PARAMS if name != "k0"})
    with pytest.raises(TypeError, match="x must be a C-contiguous float64 array, not int64"):
        harness._arg("x", "double*", np.zeros(3, dtype=np.int64))
    with pytest.raises(TypeError, match="pulse_index must be a C-contiguous int64 array"):
        harness._arg("pulse_index", "const long*", np.zeros((3, 2))[:, 0].astype(np.int64)[::2])
