"""The parameter perturbations closed-loop bounds are checked over (tests/closed_loop_cases.py,
docs/simulation.md "Bounds over perturbations"): the ``edit_params`` hook of the simulation, the perturbation
itself, and the premise — one ulp of the critic's initial weights w_c0 gives another trajectory, so that a
bound that held on one run was one draw, and the perturbed runs really are other draws."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from closed_loop_cases import UlpPerturbation, perturbations, with_collisions
from plant_cases import reference

from mrm_codegen.plant.layout import plant_param_layout
from mrm_codegen.simulate.c_loop import compiled_loop, library_defaults, run_c
from mrm_codegen.simulate.closed_loop import run_closed_loop
from mrm_codegen.simulate.scenario import make_scenario
from mrm_codegen.symbolic.layout import Structure, param_layout

pytestmark = [pytest.mark.compile]

DURATION = 2.0  # s: long enough for the first collision of the run below (start 0.1 s) and its window


def _spec():
    return with_collisions(start=0.1, gap=(0.3, 0.5))


def _ulp_distance(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """How many doubles lie between a and b (same sign, finite)."""
    return np.abs(np.asarray(a, dtype=float).view(np.int64) - np.asarray(b, dtype=float).view(np.int64))


def test_edit_params_gets_the_named_vectors_and_the_run_uses_its_answer():
    spec = _spec()
    seen = {}

    def record(kind, names, values):
        seen[kind] = (names, values.copy())
        values[0] = -1.0  # the hook works on a copy: the spec's vector is not changed behind its back
        return values

    s0 = make_scenario(spec, "proposed", DURATION)
    s = make_scenario(spec, "proposed", DURATION, edit_params=record)
    assert seen["controller"][0] == tuple(param_layout(Structure.from_spec(spec)).names())
    assert seen["plant"][0] == tuple(plant_param_layout(spec.n).names())
    np.testing.assert_array_equal(seen["controller"][1], s0.ctrl_params)
    np.testing.assert_array_equal(seen["plant"][1], s0.plant_params)
    assert s.ctrl_params[0] == -1.0 and s.plant_params[0] == -1.0 and s0.ctrl_params[0] != -1.0
    # the printed initializer stays the spec's: the edited run shares the unedited run's compiled library
    assert s.library_params == s0.library_params == tuple(s0.ctrl_params)
    assert library_defaults(s) == library_defaults(s0)
    assert compiled_loop(s.st, s.ps, s.method, library_defaults(s)) is compiled_loop(
        s0.st, s0.ps, s0.method, library_defaults(s0))
    # the baseline's own params vector (its w_c0 is the no-p-player fit) is edited the same way
    names_b = []
    make_scenario(spec, "baseline", DURATION, baseline_gains=(0.3, 0.4),
                  edit_params=lambda k, n, v: names_b.append((k, n)) or v)
    assert [k for k, _ in names_b] == ["controller", "plant"] and any("w_c0" in n for n in names_b[0][1])


def test_identity_edit_is_the_same_run_bit_for_bit():
    spec = _spec()
    a = run_closed_loop(spec, duration=0.5, log_every=4)
    b = run_closed_loop(spec, duration=0.5, log_every=4, edit_params=lambda kind, names, values: values)
    np.testing.assert_array_equal(a.q, b.q)
    np.testing.assert_array_equal(a.state, b.state)


@pytest.mark.parametrize("bad", [lambda k, n, v: v[:-1], lambda k, n, v: np.where(np.arange(v.size) == 3, np.nan, v)])
def test_edit_params_must_return_as_many_finite_values(bad):
    with pytest.raises(ValueError, match="edit_params"):
        make_scenario(_spec(), "proposed", 0.1, edit_params=bad)


def test_perturbation_moves_the_selected_elements_by_one_to_four_ulp():
    spec = reference()
    s0 = make_scenario(spec, "proposed", 0.1)
    names = param_layout(Structure.from_spec(spec)).names()
    plant_names = plant_param_layout(spec.n).names()
    for p in perturbations(3)[1:]:
        s = make_scenario(spec, "proposed", 0.1, edit_params=p)
        assert make_scenario(spec, "proposed", 0.1, edit_params=p).ctrl_params.tobytes() == s.ctrl_params.tobytes()
        for new, old, nm in ((s.ctrl_params, s0.ctrl_params, names), (s.plant_params, s0.plant_params, plant_names)):
            kind = "controller" if nm is names else "plant"
            sel = p.selected(kind, tuple(nm), old)
            d = _ulp_distance(new, old)
            assert np.all((d[sel] >= 1) & (d[sel] <= 4)) and np.all(d[~sel] == 0)
            assert set(np.sign(new[sel] - old[sel]).tolist()) == {-1.0, 1.0}  # both directions drawn
            if kind == "plant":  # every plant element is moved but the exact 0 and ±1
                assert np.all(np.isin(np.abs(old[~sel]), [0.0, 1.0]))
        sel_names = [n for n, m in zip(names, p.selected("controller", tuple(names), s0.ctrl_params), strict=True)
                     if m]
        assert sum("w_c0" in n for n in sel_names) == 2 * spec.critic.n_hidden  # every w_c0 element, both joints
        assert all(n.split("_", 1)[1].startswith(("w_c0", "id_scale", "id_c")) for n in sel_names)
    assert perturbations(2)[0] is None  # the set starts with this machine's run


def test_one_ulp_of_w_c0_is_another_trajectory():
    """The premise of the perturbed bounds. w_c0 moved by exactly one ulp (relative 1e-16) in every element:
    in double the run departs from the unperturbed one and then differs at the encoder-count level (at least
    one 19-bit link count, 1.2e-5 rad), with a different mean |e| — the same experiment, another draw
    (measured: the first difference at t = 7 ms). The float32
    controller rounds its parameters to float, so the double ulp vanish there (the same run bit for bit); the
    plant perturbations of the set give it another draw too."""
    spec = _spec()
    one_ulp = UlpPerturbation(0, controller=("w_c0",), plant=(), max_ulps=1)
    s0 = make_scenario(spec, "proposed", DURATION)
    s1 = make_scenario(spec, "proposed", DURATION, edit_params=one_ulp)
    changed = s1.ctrl_params != s0.ctrl_params
    assert changed.sum() == 2 * spec.critic.n_hidden
    assert np.all(_ulp_distance(s1.ctrl_params, s0.ctrl_params)[changed] == 1)
    a, b = run_c(s0, log_every=4), run_c(s1, log_every=4)
    differ = np.any(a.q != b.q, axis=1)
    assert differ.any()
    lsb = 2 * math.pi / 2 ** spec.plant.sensors.link_bits
    dq = np.max(np.abs(a.q - b.q))
    # a 1e-16 change has grown by eleven orders of magnitude, to the scale of a link-encoder count, and the
    # two runs' link readings (floor quantiser, docs/plant.md) differ by whole counts at some samples (measured
    # on the merged code: dq = 0.9998 LSB; it was 20 LSB before the simulation's deterministic kernels: how far
    # the draws drift apart in 2 s is itself a draw, so the size is asserted at a tenth of a count)
    assert dq >= 0.1 * lsb, dq
    assert np.any(np.floor(a.q / lsb) != np.floor(b.q / lsb))
    assert not np.array_equal(np.mean(np.abs(a.e), axis=0), np.mean(np.abs(b.e), axis=0))
    # float32: the double ulp of w_c0 round away ...
    f0, f1 = run_c(s0, log_every=4, precision="single"), run_c(s1, log_every=4, precision="single")
    np.testing.assert_array_equal(f0.q, f1.q)
    # ... and the set's perturbations (plant parameters included) are other draws for both precisions
    for precision in ("double", "single"):
        base = run_c(s0, log_every=4, precision=precision)
        for p in perturbations(2)[1:]:
            other = run_c(make_scenario(spec, "proposed", DURATION, edit_params=p), log_every=4, precision=precision)
            assert np.max(np.abs(other.q - base.q)) >= 0.1 * lsb, (precision, p)  # as above: the size is a draw
            assert np.any(np.floor(other.q / lsb) != np.floor(base.q / lsb)), (precision, p)


def test_scenario_field_defaults_keep_old_constructions_working():
    """A Scenario built without ``library_params`` (as before the hook) prints its own ctrl_params."""
    s0 = make_scenario(reference(), "proposed", 0.1)
    s = dataclasses.replace(s0, library_params=())
    assert library_defaults(s).params == tuple(float(v) for v in s0.ctrl_params)
