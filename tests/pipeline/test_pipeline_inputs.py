"""pipeline/inputs.py: the numbers the back ends are given, with each element's field read from the port
layouts (never from a hand list of names)."""

from __future__ import annotations

import numpy as np
import pytest

from mrm_codegen.backends import contract
from mrm_codegen.pipeline import inputs
from mrm_codegen.pipeline.build import build_functions
from mrm_codegen.spec import load_spec
from mrm_codegen.symbolic.ir import PortBuilder
from mrm_codegen.symbolic.layout import Structure, param_layout, state_layout
from mrm_codegen.symbolic.parameters import param_values

SPEC = load_spec(None)
ST = Structure.from_spec(SPEC)
STEP, INIT, COMPS = build_functions(SPEC)
LAYOUTS = inputs.input_layouts(ST)


def test_fields_of_the_step_come_from_its_layouts():
    state = inputs.port_fields(STEP.port("state"), LAYOUTS)
    names = [s.name for s in STEP.port("state").signals]
    lay = state_layout(ST.n, ST.state_fields())
    for j in range(ST.n):
        for f in ST.state_fields():
            for k in range(*lay.slice(f[0], j).indices(lay.size)):
                assert state[k] == (j, f[0]), names[k]
    params = inputs.port_fields(STEP.port("params"), LAYOUTS)
    assert params[0] == (None, "T")
    sl = param_layout(ST).slice("w_c0", 1)
    assert set(params[sl]) == {(1, "w_c0")}


def test_component_ports_are_fields_without_a_joint():
    comp = {f.name: f for f in COMPS}
    assert set(inputs.port_fields(comp["u2"].port("sigma_iv"), LAYOUTS)) == {(None, "sigma_iv")}
    assert inputs.port_fields(comp["torque_estimate"].port("meas"), LAYOUTS) == [
        (None, "q_link"), (None, "theta_motor"), (None, "tau_motor")]
    assert inputs.port_fields(comp["u1"].port("velocity"), LAYOUTS) == [(None, "x2"), (None, "tau_F_hat")]


def test_a_port_that_does_not_match_its_layout_is_refused():
    pb = PortBuilder("state", "state")
    pb.add("j1_foo", "1", "not a state field")
    with pytest.raises(ValueError, match="'state' does not match its declared layout"):
        inputs.port_fields(pb.freeze(), LAYOUTS)


def test_samples_respect_the_contract_and_the_spec_parameters():
    """sample_inputs keeps the spec's parameters exactly; every meas/ref sample lies in the box that
    declared_inputs gives (the contract's range), which holds every contract element."""
    pv = param_values(SPEC)
    d = np.random.default_rng(5).random((64, inputs.n_draws(STEP)))
    x = inputs.sample_inputs(STEP, SPEC, d, pv)
    assert np.array_equal(x[STEP.input_index("params")], np.tile(pv, (64, 1)))
    decl = inputs.declared_inputs(STEP, SPEC, pv)
    n_contract = 0
    for p, port in enumerate(STEP.inputs):
        for k, sym in enumerate(port.values):
            if port.name in ("meas", "ref"):
                lo, hi = decl[sym].lo, decl[sym].hi
                assert decl[sym].source == "contract" and np.all((lo <= x[p][:, k]) & (x[p][:, k] <= hi)), sym
                n_contract += 1
            elif port.name == "state":
                assert sym not in decl
    assert n_contract == ST.n * len(contract.INPUTS)


def test_draws_of_the_wrong_size_are_refused():
    with pytest.raises(ValueError, match=f"step: 3 draws, expected {inputs.n_draws(STEP)}"):
        inputs.physical_inputs(STEP, SPEC, np.zeros((1, 3)))
