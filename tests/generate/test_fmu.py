"""``mrm-codegen fmu``: the FMI 2.0 co-simulation FMU of the controller (issue 11 item 6).

* fmpy's own checks accept it (``validate_fmu``: the XML schema and FMI 2.0 rules of modelDescription.xml);
* its variables are the IR ports element by element (names, units, descriptions, causality, value
  references, the spec's parameter values as start values, the sample period as step size);
* simulated by fmpy (``simulate_fmu``) over a scripted input sequence, its outputs equal, sample by
  sample, the host library built from the FMU's own sources and called directly (``GeneratedC``). The
  wrapper calls the same compiled code with the same inputs (fmpy sets each input at the exact
  communication time, where its linear interpolation returns the tabulated value), so the outputs are
  identical: the tolerance is 0 for the double library and for the float32 one;
* a communication step of several samples holds the inputs for those samples; one that is not a whole
  number of samples is an fmi2Error (fmpy raises);
* in closed loop: the FMU, stepped through fmpy's FMI 2.0 API, controls the reference plant in the Python
  loop (ideal sensors, collisions, friction mismatch) and the trajectory matches the same loop with the
  generated NumPy controller to the tolerances of tests/simulate/test_closed_loop_impls.py (1e-6 Nm, 1e-9 rad: the
  two evaluate the same operations up to rounding);
* the wrapper compiles warning-free with ``-Wall -Wextra -Wpedantic -Werror`` under gcc and clang.
"""

from __future__ import annotations

import json
import shutil
import subprocess
import zipfile

import numpy as np
import pytest

from mrm_codegen import fmu as fmu_mod
from mrm_codegen.backends.c import LIBRARY_NAMES
from mrm_codegen.backends.toolchain import GeneratedC, compile_shared
from mrm_codegen.cli import main
from mrm_codegen.errors import UserError
from mrm_codegen.spec import load_spec
from mrm_codegen.symbolic.controller import build_init, build_step
from mrm_codegen.symbolic.layout import Structure
from mrm_codegen.symbolic.parameters import param_values

pytestmark = [pytest.mark.slow, pytest.mark.compile, pytest.mark.cli]

fmpy = pytest.importorskip("fmpy", reason="the FMU tests need fmpy (the test extra installs it)")
from fmpy import read_model_description, simulate_fmu  # noqa: E402
from fmpy.validation import validate_fmu  # noqa: E402

SPEC = load_spec(None)
ST = Structure.from_spec(SPEC)
INIT, STEP = build_init(ST), build_step(ST)
T = SPEC.controller.sample_period
K = 400  # samples (0.1 s): past the start-up of the filters, with a sign change of every scripted signal


@pytest.fixture(scope="module", params=["double", "single"])
def built(request, tmp_path_factory):
    precision = request.param
    out = tmp_path_factory.mktemp(f"fmu-{precision}") / "out"
    assert main(["fmu", "--out", str(out), "--precision", precision]) == 0
    model = LIBRARY_NAMES[precision][0]
    return precision, out, out / f"{model}.fmu"


def test_fmpy_validates_it(built):
    _, out, path = built
    assert validate_fmu(str(path)) == []
    names = set(zipfile.ZipFile(path).namelist())
    model = path.stem
    assert {"modelDescription.xml", f"binaries/linux64/{model}.so", f"sources/{model}_fmi2.c",
            f"sources/{model}.c", f"sources/{model}.h"} <= names
    assert not any(n.endswith(".h") and n.startswith("sources/fmi2") for n in names)  # headers: the importer's
    record = json.loads((out / "fmu.json").read_text())
    assert set(record["files"]) == {path.name, "modelDescription.xml"}
    assert record["fmi"]["headers"].startswith("fmpy ")


def test_variables_are_the_ports(built):
    _, _, path = built
    md = read_model_description(str(path), validate=True)
    assert md.fmiVersion == "2.0" and md.coSimulation is not None
    assert float(md.defaultExperiment.stepSize) == T  # repr round-trips the double
    reals = [v for v in md.modelVariables if v.type == "Real"]
    expected = []
    for port, causality in (("params", "parameter"), ("meas", "input"), ("ref", "input"), ("u", "output"),
                            ("diag", "output")):
        expected += [(f"{port}.{s.name}", s.unit, s.meaning, causality) for s in STEP.port(port).signals]
    assert [(v.name, v.unit, v.description, v.causality) for v in reals] == expected
    assert [v.valueReference for v in reals] == list(range(len(expected)))
    starts = [float(v.start) for v in reals if v.causality == "parameter"]
    assert starts == [float(p) for p in param_values(SPEC)]  # repr round-trips every double
    assert {u.name for u in md.unitDefinitions} == {e[1] for e in expected}
    status = [v for v in md.modelVariables if v.name == "status"]
    assert len(status) == 1 and status[0].type == "Integer" and status[0].causality == "output"


def _inputs() -> np.ndarray:
    """meas and ref at t_k = k T: the spec's reference and a plant that lags it by a few 1e-4 rad, its motor
    geared and twisted by a torque that changes sign (the controller's filters, identifier and critic all move)."""
    t = np.arange(K + 1) * T
    cols = {}
    for i in range(SPEC.n):
        j = f"j{i + 1}_"
        A, w, off = SPEC.reference.amplitude[i], 2 * np.pi / SPEC.reference.period, SPEC.reference.offset[i]
        q_d = off + A * np.sin(w * t)
        q = q_d + 3e-4 * np.sin(2 * np.pi * 7 * t + i)
        tau = 0.05 * np.sin(2 * np.pi * 3 * t + 0.5 * i)
        cols |= {f"meas.{j}q_link": q, f"meas.{j}theta_motor": SPEC.model.gear[i] * q + 2e-3 * np.cos(5 * t),
                 f"meas.{j}tau_motor": tau, f"ref.{j}q_d": q_d, f"ref.{j}qd_d": A * w * np.cos(w * t),
                 f"ref.{j}qdd_d": -A * w * w * np.sin(w * t)}
    order = [f"meas.{s.name}" for s in STEP.port("meas").signals] + [f"ref.{s.name}" for s in STEP.port("ref").signals]
    table = np.zeros(K + 1, dtype=[("time", np.float64)] + [(n, np.float64) for n in order])
    table["time"] = t
    for n in order:
        table[n] = cols[n]
    return table


def _host(path, precision: str, table: np.ndarray, hold: int = 1) -> tuple[np.ndarray, np.ndarray]:
    """(u, diag) per sample of the library compiled from the FMU's own sources, called directly; the
    inputs of sample k are those of the communication point floor(k / hold) · hold."""
    model, prefix = LIBRARY_NAMES[precision]
    z = zipfile.ZipFile(path)
    lib = compile_shared({n: z.read(f"sources/{n}").decode() for n in (f"{model}.c", f"{model}.h")},
                         f"test_fmu_host_{precision}")
    c = GeneratedC(lib, [INIT, STEP], precision, prefix=prefix)
    params = np.array(param_values(SPEC))
    meas_names = [f"meas.{s.name}" for s in STEP.port("meas").signals]
    ref_names = [f"ref.{s.name}" for s in STEP.port("ref").signals]
    us, diags = [], []
    state = None
    for k in range(K):
        kk = (k // hold) * hold
        meas = np.array([table[n][kk] for n in meas_names])
        ref = np.array([table[n][kk] for n in ref_names])
        if state is None:
            (state,) = c("init", meas, ref, params)
        u, state, diag = c("step", state, meas, ref, params)
        us.append(u)
        diags.append(diag)
    return np.array(us, dtype=float), np.array(diags, dtype=float)


def _outputs(result: np.ndarray, names: list[str]) -> np.ndarray:
    return np.column_stack([result[n] for n in names])


@pytest.mark.parametrize("hold", [1, 4])
def test_fmpy_simulation_equals_the_host_library(built, hold):
    precision, _, path = built
    table = _inputs()
    u_names = [f"u.{s.name}" for s in STEP.port("u").signals]
    d_names = [f"diag.{s.name}" for s in STEP.port("diag").signals]
    res = simulate_fmu(str(path), start_time=0.0, stop_time=K * T, step_size=hold * T, output_interval=hold * T,
                       input=table,
                       output=[*u_names, *d_names, "status"])
    u_host, d_host = _host(path, precision, table, hold)
    assert np.all(res["status"] == 0)
    # the outputs at t_{m+1} (m-th communication step of `hold` samples) are the last sample's
    last = np.arange(hold - 1, K, hold)
    assert len(res) == len(last) + 1 and np.allclose(res["time"][1:], (last + 1) * T, rtol=1e-12, atol=0)
    np.testing.assert_array_equal(_outputs(res, u_names)[0], 0.0)  # no command before the first sample
    np.testing.assert_array_equal(_outputs(res, u_names)[1:], u_host[last])
    np.testing.assert_array_equal(_outputs(res, d_names)[1:], d_host[last])
    assert np.ptp(u_host, axis=0).min() > 1e-3  # the command really moved (Nm)


class _FmuController:
    """(init, step) in the shape of :func:`mrm_codegen.simulate.python_loop.controller_python` over the FMU:
    at t_k the loop sets meas and ref, runs doStep(t_k, T) and applies the outputs at once (they are the
    command computed from the inputs at t_k), as the generated library is called in the loop. The
    controller state is the FMU's own; the loop's copy is a placeholder."""

    def __init__(self, path, n_state: int) -> None:
        from fmpy import extract
        from fmpy.fmi2 import FMU2Slave

        md = read_model_description(str(path))
        self.vr = {v.name: v.valueReference for v in md.modelVariables if v.type == "Real"}
        self.ins = [self.vr[f"{p}.{s.name}"] for p in ("meas", "ref") for s in STEP.port(p).signals]
        self.outs = [self.vr[f"{p}.{s.name}"] for p in ("u", "diag") for s in STEP.port(p).signals]
        self.fmu = FMU2Slave(guid=md.guid, unzipDirectory=extract(str(path)),
                             modelIdentifier=md.coSimulation.modelIdentifier, instanceName="controller")
        self.fmu.instantiate()
        self.fmu.setupExperiment(startTime=0.0)
        self.fmu.enterInitializationMode()
        self.fmu.exitInitializationMode()
        self.n_state, self.k = n_state, 0

    def init(self, meas, ref, params):
        return [np.zeros((len(meas), self.n_state))]

    def step(self, state, meas, ref, params):
        self.fmu.setReal(self.ins, list(np.concatenate([meas[0], ref[0]])))
        self.fmu.doStep(currentCommunicationPoint=self.k * T, communicationStepSize=T)
        self.k += 1
        out = np.array(self.fmu.getReal(self.outs))
        n_u = STEP.port("u").size
        return out[None, :n_u], state, out[None, n_u:]


def test_the_fmu_controls_the_plant_as_the_library_does(built, monkeypatch):
    from closed_loop_cases import with_collisions, with_friction_mismatch

    from mrm_codegen.simulate import python_loop
    from mrm_codegen.simulate.scenario import make_scenario

    precision, _, path = built
    if precision != "double":
        pytest.skip("the NumPy reference is double; the float32 FMU equals the float32 library (above)")
    spec = with_friction_mismatch(with_collisions(start=0.02, gap=(0.04, 0.08), seed=3), (0.5, -0.5, 0.5, -0.5))
    s = make_scenario(spec, "proposed", 0.2, quantised=False)
    ref = python_loop.run_python([s], "numpy")[0]
    ctrl = _FmuController(path, STEP.port("state").size)
    monkeypatch.setattr(python_loop, "controller_python", lambda st, method, impl: (ctrl.init, ctrl.step))
    got = python_loop.run_python([s], "numpy")[0]
    ctrl.fmu.terminate()
    ctrl.fmu.freeInstance()
    assert ctrl.k == s.K and len(s.pulses) >= 2
    assert np.max(np.abs(got.u - ref.u)) <= 1e-6
    assert np.max(np.abs(got.q - ref.q)) <= 1e-9
    np.testing.assert_allclose(got.diag, ref.diag, rtol=1e-6, atol=1e-9)
    assert np.max(np.abs(ref.d_c)) > 0  # the collisions acted


def test_a_step_that_is_not_whole_samples_is_an_error(built):
    _, _, path = built
    with pytest.raises(Exception, match="fmi2DoStep"):
        simulate_fmu(str(path), stop_time=10 * T, step_size=1.5 * T, output_interval=1.5 * T)


@pytest.mark.parametrize("cc", ["gcc", "clang"])
@pytest.mark.parametrize("precision", ["double", "single"])
def test_wrapper_compiles_with_warnings_as_errors(tmp_path, cc, precision):
    if shutil.which(cc) is None:
        pytest.skip(f"{cc} not installed (.ci/run installs clang)")
    members = fmu_mod.fmu_members(SPEC, precision)
    model = LIBRARY_NAMES[precision][0]
    for n, data in members.items():
        if n.startswith("sources/"):
            (tmp_path / n.removeprefix("sources/")).write_bytes(data)
    flags = ["-std=c99", "-Wall", "-Wextra", "-Wpedantic", "-Werror", "-O2", f"-I{fmu_mod.fmi_headers()}"]
    flags += ["-Wdouble-promotion"] if precision == "single" else []
    r = subprocess.run([cc, *flags, "-c", str(tmp_path / f"{model}_fmi2.c"), "-o", str(tmp_path / "w.o")],
                       capture_output=True, text=True)
    assert r.returncode == 0, r.stderr


def test_missing_fmpy_is_a_one_line_error(monkeypatch):
    monkeypatch.setattr(fmu_mod.util, "find_spec", lambda name: None)
    with pytest.raises(UserError, match="pip install fmpy"):
        fmu_mod.fmi_headers()


def test_refuses_a_folder_that_is_not_its_own(tmp_path, capsys):
    out = tmp_path / "out"
    out.mkdir()
    (out / "NOTES.txt").write_text("mine")
    assert main(["fmu", "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "not an mrm-codegen FMU output" in err[0]
    assert (out / "NOTES.txt").read_text() == "mine" and not (out / "mrm_aci.fmu").exists()


def test_an_fmu_with_the_math_kernels(tmp_path):
    """`fmu --math kernels`: the library inside calls the generated kernels, the record says so, fmpy accepts
    it and its outputs equal the host library built from its own sources, as for the default."""
    out = tmp_path / "out"
    assert main(["fmu", "--out", str(out), "--math", "kernels"]) == 0
    path = out / f"{LIBRARY_NAMES['double'][0]}.fmu"
    source = zipfile.ZipFile(path).read(f"sources/{path.stem}.c").decode()
    assert "mrm_kernel_exp(" in source and "mrm_kernel_tan(" in source
    assert json.loads((out / "fmu.json").read_text())["fmi"]["math"] == "kernels"
    assert validate_fmu(str(path)) == []
    test_fmpy_simulation_equals_the_host_library(("double", out, path), 1)
