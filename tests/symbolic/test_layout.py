"""One layout per port (issue 10): the ports are addressed by name, the ``params`` layout is declared once
and both its symbols and its numeric vector come from that declaration, and a gain added in that one
declaration (plus its spec field) reaches every consumer: generated C, NumPy (its value and its name), manifest,
fuzz tables and tune's gain space."""

from __future__ import annotations

import dataclasses
import json
import sys

import numpy as np
import pytest
from tests_paths import ROOT

from mrm_codegen.generate import build_files
from mrm_codegen.pipeline.build import build_functions
from mrm_codegen.pipeline.interface import ParamValues
from mrm_codegen.spec import schema
from mrm_codegen.symbolic import layout
from mrm_codegen.symbolic.baseline import baseline_param_layout, baseline_param_values, build_baseline_step
from mrm_codegen.symbolic.layout import Structure, param_layout
from mrm_codegen.symbolic.parameters import joint_param_values, param_values
from mrm_codegen.symbolic.port_layout import Field, Layout
from mrm_codegen.tune import space
from mrm_codegen.validation import load_valid_spec, spec_with_joints

sys.path.insert(0, str(ROOT / "fuzz"))
import gen_tables  # noqa: E402


def test_ports_are_found_by_name(reference_spec) -> None:
    step, init, comps = build_functions(reference_spec)
    assert [step.input_index(p) for p in ("state", "meas", "ref", "params")] == [0, 1, 2, 3]
    assert step.port("params") is step.inputs[3] and step.port("diag") is step.outputs[2]
    assert init.port("params").signals == step.port("params").signals
    assert all(c.port("jparams") is c.inputs[-1] for c in comps)
    with pytest.raises(KeyError, match="no input port 'nope'"):
        step.input_index("nope")
    with pytest.raises(KeyError):
        step.port("nope")


def test_params_symbols_and_vector_share_one_layout(reference_spec) -> None:
    st = Structure.from_spec(reference_spec)
    lay = param_layout(st)
    step, init, _ = build_functions(reference_spec)
    assert lay.names() == [s.name for s in step.port("params").signals]
    pv = param_values(reference_spec)
    assert len(pv) == lay.size == step.port("params").size
    for i in range(reference_spec.n):
        jp = joint_param_values(reference_spec, i)
        for f in layout.JOINT_PARAM_FIELDS:
            assert pv[lay.slice(f.name, i)] == [jp[f.name]]
        w_c0 = step.port("params").signals[lay.slice("w_c0", i)]
        assert [s.name for s in w_c0] == [f"j{i + 1}_w_c0_{k}" for k in range(st.n_hidden_c)]
    assert pv[lay.slice("T")] == [reference_spec.controller.sample_period]
    # the baseline's params: a subset of the same declaration, then its own two, from one layout too
    b_lay = baseline_param_layout(st)
    b_step = build_baseline_step(st)
    assert b_lay.names() == [s.name for s in b_step.port("params").signals]
    bv = baseline_param_values(reference_spec, [0.25] * reference_spec.n)
    assert len(bv) == b_lay.size and bv[b_lay.slice("k_r", 1)] == [0.25]
    assert bv[b_lay.slice("alpha_e", 0)] == [reference_spec.gains.alpha_e[0]]


def test_layout_rejects_inconsistent_fields() -> None:
    with pytest.raises(ValueError, match="scalar field"):
        Layout("p", "", (Field("a", "1", "", 2),))
    with pytest.raises(ValueError, match="duplicate"):
        Layout("p", "", (Field("a", "1", ""),), ((Field("b", "1", ""), Field("b", "1", "")),))
    lay = Layout("p", "", (Field("a", "1", ""),), ((Field("w", "1", "", 2, vector=True),),))
    with pytest.raises(ValueError, match="1 values, expected 2"):
        lay.vector({"a": 1.0}, [{"w": [1.0]}])
    assert lay.vector({"a": 1.0}, [{"w": [2.0, 3.0]}]) == [1.0, 2.0, 3.0]
    assert lay.names() == ["a", "j1_w_0", "j1_w_1"]


#: a made-up per-joint gain (its value is unusual so it can be found in the generated initializers)
NEW_GAIN = "kappa_test"
NEW_VALUE = 0.4375


@pytest.fixture
def spec_with_new_gain(monkeypatch, tmp_path):
    """A new gain declared in the one place (layout.JOINT_PARAM_FIELDS), its spec field in the schema's
    [gains] table, and a temporary one-joint spec that sets it."""
    text = spec_with_joints(1).replace("[gains]\n", f"[gains]\n{NEW_GAIN} = {NEW_VALUE}\n", 1)
    assert f"{NEW_GAIN} = {NEW_VALUE}" in text
    path = tmp_path / "new_gain.toml"
    path.write_text(text)
    gains = dataclasses.make_dataclass(
        "Gains", [(NEW_GAIN, schema.PerJoint, schema.q("rate", "pos", per_joint=True, ref="test",
                                                         doc="a new gain (tests/symbolic/test_layout.py)"))],
        bases=(schema.Gains,), frozen=True, kw_only=True)
    monkeypatch.setattr(schema, "Gains", gains)
    schema._leaf_fields.cache_clear()
    monkeypatch.setattr(layout, "JOINT_PARAM_FIELDS", (
        *layout.JOINT_PARAM_FIELDS, Field(NEW_GAIN, "1/s", "a new gain (test)", source=f"gains.{NEW_GAIN}")))
    yield path
    monkeypatch.undo()
    schema._leaf_fields.cache_clear()


def test_a_gain_declared_once_reaches_every_consumer(spec_with_new_gain) -> None:
    spec = load_valid_spec(spec_with_new_gain)
    assert spec.gains.kappa_test == (NEW_VALUE,)
    name = f"j1_{NEW_GAIN}"
    step, init, comps = build_functions(spec)
    names = [s.name for s in step.port("params").signals]
    k = names.index(name)
    pv = param_values(spec)
    assert pv[k] == NEW_VALUE and len(pv) == len(names)
    assert all(NEW_GAIN in [s.name for s in c.port("jparams").signals] for c in comps)
    files = build_files(spec, spec_with_new_gain, "double", shipped=False)
    header = files["c/mrm_aci.h"].decode()
    assert f" {name};" in header  # the params struct's named member
    # NumPy names only the parameters a function reads (the test gain is read by none): its value sits at k
    ns: dict = {}
    exec(compile(files["numpy/mrm_aci.py"].decode(), "mrm_aci.py", "exec"), ns)  # noqa: S102 - generated by us
    defaults = np.asarray(ns["DEFAULT_PARAMS"])
    assert defaults.shape == (len(names),) and defaults[k] == NEW_VALUE
    assert ns["PARAM_NAMES"][k] == name and ns["PARAM_INDEX"][name] == k
    # tune may search it, and a candidate's value reaches the spec the candidate is built from
    [param] = space.gain_space({NEW_GAIN: [0.1, 1.0]}, 1, "new_gain.toml")
    assert (param.name, param.key) == (NEW_GAIN, f"{NEW_GAIN}[j1]")
    cand = space.build(space.with_gains(space.document(spec), {param.key: 0.75}), "candidate")
    assert cand.gains.kappa_test == (0.75,) and ParamValues.of(cand)[name] == 0.75
    manifest = json.loads(files["manifest.json"])
    params = [p for f in manifest["functions"] if f["name"] == "step" for p in f["inputs"] if p["name"] == "params"]
    assert name in [s["name"] for s in params[0]["signals"]]
    lay = param_layout(Structure.from_spec(spec))
    tables = gen_tables.render(step, init, list(comps), lay)
    assert f'"{name}",' in tables
    assert gen_tables.param_kind(name, lay) == gen_tables.KIND["pos"]  # its schema check, via its declared source
    jp_row = tables.split("mrmf_jparams[1][")[1].split("\n")[1]
    assert str(k) in jp_row.strip("{}, ").split(", ")


def test_every_controller_port_is_its_layout(reference_spec) -> None:
    """state, meas, ref, u, state_next, diag (and the baseline's) are the layouts' elements, in order."""
    from mrm_codegen.symbolic.baseline import BASELINE_DIAG, build_baseline_init, state_fields
    from mrm_codegen.symbolic.layout import DIAG, MEAS, REF, U_FIELDS, joint_signal_layout, state_layout

    st = Structure.from_spec(reference_spec)
    n = st.n
    step, init, _ = build_functions(reference_spec)
    expect = {"state": state_layout(n, st.state_fields()), "state_next": state_layout(n, st.state_fields()),
              "meas": joint_signal_layout("meas", "", MEAS, n), "ref": joint_signal_layout("ref", "", REF, n),
              "u": joint_signal_layout("u", "", U_FIELDS, n), "diag": joint_signal_layout("diag", "", DIAG, n)}
    for name, lay in expect.items():
        assert [s.name for s in step.port(name).signals] == lay.names(), name
    assert [s.name for s in init.port("state0").signals] == expect["state"].names()
    # one record of the dimensions: each joint's state block has Structure.state_size_per_joint() elements
    assert step.port("state").size == n * st.state_size_per_joint() == expect["state"].size
    w_c = expect["state"].slice("w_c", 1)
    assert [s.name for s in step.port("state").signals[w_c]] == [f"j2_w_c_{k}" for k in range(st.n_hidden_c)]
    # outputs carry the field's meaning unindexed, inputs index vector elements
    assert step.port("state_next").signals[w_c][0].meaning == "critic weights (57)"
    assert step.port("state").signals[w_c][0].meaning == "critic weights (57) [0]"
    b_step, b_init = build_baseline_step(st), build_baseline_init(st)
    b_state = state_layout(n, state_fields(st))
    assert [s.name for s in b_step.port("state").signals] == b_state.names()
    assert [s.name for s in b_init.port("state0").signals] == b_state.names()
    assert [s.name for s in b_step.port("diag").signals] == joint_signal_layout("diag", "", BASELINE_DIAG, n).names()


def test_parameter_values_are_found_by_the_names_every_renderer_prints(reference_spec) -> None:
    """The one pairing of names and values (pipeline/interface.py) against the spec's own fields and the generated
    header's struct: the header's members are the NumPy module's PARAM_NAMES in order, and each declared gain
    or cost weight of joint i is the spec's i-th value of its table."""
    import re

    from mrm_codegen.options import Options
    from mrm_codegen.pipeline import interface

    iface = interface.describe(reference_spec, Options.parse("double", "libm", "host", both=True))
    pv = iface.params
    for i in range(reference_spec.n):
        for table in ("gains", "cost"):
            for f in dataclasses.fields(getattr(reference_spec, table)):
                assert pv[f"j{i + 1}_{f.name}"] == getattr(getattr(reference_spec, table), f.name)[i]
    assert pv["T"] == reference_spec.controller.sample_period
    header = iface.c_library(iface.options.precision, ())["mrm_aci.h"]
    struct = header.split("typedef union mrm_params {")[1].split("} f;")[0]
    members = re.findall(r"^        double (\w+);", struct, flags=re.M)
    ns: dict = {}
    exec(compile(iface.numpy_module("mrm_", ()), "mrm_aci.py", "exec"), ns)  # noqa: S102 - generated by us
    assert members and tuple(members) == pv.names == ns["PARAM_NAMES"]
    assert list(ns["DEFAULT_PARAMS"]) == list(pv.vector)
    with pytest.raises(KeyError, match="no parameter 'j3_alpha_iv'"):
        pv["j3_alpha_iv"]
