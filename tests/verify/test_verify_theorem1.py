"""Theorem 1: the certified S' against an independent dense evaluation of the (34) basis derivative, and
the verdicts at the boundary.

The boundary of T1a/T1b is transcendental (S' is the maximum of a sum of Gaussians), so "equality" cannot
be written as a float; the cases are a relative 1e-9 below the certified lower end of m_iv (DISPROVED),
1e-9 above the upper end (PROVED), and inside a deliberately loose enclosure (UNKNOWN).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.optimize
import sympy as sp
from verify_cases import replace_spec

from mrm_codegen.verify.model import ControllerModel
from mrm_codegen.verify.runner import exit_code
from mrm_codegen.verify.theorem1 import (
    PHASE,
    identifier_derivative_bound,
    sigma_prime_expressions,
    theorem1_conditions,
)
from mrm_codegen.verify.verdict import Verdict, lower, summarize, upper


@pytest.fixture(scope="module")
def model(reference_model):
    return reference_model  # the session's (tests/conftest.py), shared with the other verify modules


@pytest.fixture(scope="module")
def bounds(model):
    return [identifier_derivative_bound(model, i) for i in range(model.spec.n)]


def _formula_34(model: ControllerModel, i: int):
    """‖σ'_iv‖² written from (34) with the parameter vector's centres, scales and width (not from the IR)."""
    st, spec = model.structure, model.spec
    d = st.id_input_dim(i)
    scale = np.array([model.param(i, f"id_scale_{k}") for k in range(d)])
    C = np.array([[model.param(i, f"id_c{h}_{k}") for k in range(d)] for h in range(st.n_hidden_id)])
    beta = model.param(i, "id_width")
    omega = 2 * math.pi / spec.reference.period
    refs = st.id_reference_joints(i)

    def f(phi: np.ndarray, z: np.ndarray) -> np.ndarray:
        comps = []
        for j in refs:
            a, off = spec.reference.amplitude[j], spec.reference.offset[j]
            comps += [off + a * np.sin(phi), a * omega * np.cos(phi)]
        x = np.stack([*np.broadcast_arrays(*comps, z)], axis=-1) / scale
        r2 = np.sum((x[..., None, :] - C) ** 2, axis=-1)
        dsig = -2 * (x[..., None, -1] - C[:, -1]) / (beta * scale[-1]) * np.exp(-r2 / beta)
        return np.sum(dsig**2, axis=-1)

    return f


@pytest.mark.parametrize("joint", [0, 1])
def test_S_prime_against_dense_evaluation(model, bounds, joint):
    b = bounds[joint]
    f = _formula_34(model, joint)
    phi = np.linspace(0, 2 * np.pi, 1201)
    z = np.linspace(*b.z_box, 1201)
    P, Z = np.meshgrid(phi, z, indexing="ij")
    vals = f(P, Z)
    k = np.unravel_index(np.argmax(vals), vals.shape)
    dense = math.sqrt(vals[k])
    # polish the best grid point with a local optimiser (independent of the branch and bound)
    res = scipy.optimize.minimize(lambda v: -f(np.array(v[0]), np.array(v[1])), [P[k], Z[k]],
                                  method="Nelder-Mead", options={"xatol": 1e-12, "fatol": 1e-16, "maxiter": 4000})
    polished = math.sqrt(-res.fun)
    S_lo, S_hi = lower(b.lower), upper(b.upper)
    assert dense <= S_hi * (1 + 1e-14) and polished <= S_hi * (1 + 1e-14)
    assert polished >= S_lo * (1 - 1e-9), (polished, S_lo)
    assert S_hi / S_lo - 1 < 1e-9
    # beyond the box the Gaussians are negligible: the tail bound is tiny and the far field too
    assert upper(b.tail_sq_upper) < 1e-20 * S_lo**2
    assert np.max(f(phi, np.full_like(phi, b.z_box[1] * 1.5))) <= upper(b.tail_sq_upper)


@pytest.mark.parametrize("joint", [0, 1])
def test_ir_sigma_prime_is_the_34_form(model, joint):
    """The tail bound relies on σ'_iv having the (34) form; the step IR's expressions agree with it."""
    exprs, z = sigma_prime_expressions(model, joint)
    g = sp.lambdify([PHASE, z], sum(e**2 for e in exprs), "numpy")
    f = _formula_34(model, joint)
    rng = np.random.default_rng(joint)
    phi, zz = rng.uniform(0, 2 * np.pi, 500), rng.normal(0, 0.3, 500)
    np.testing.assert_allclose(g(phi, zz), f(phi, zz), rtol=1e-12, atol=1e-300)


def _conds(spec, bounds):
    return {c.id: c for c in theorem1_conditions(ControllerModel(spec), bounds)}


def test_reference_verdicts_and_ratio(reference_spec, bounds):
    c = _conds(reference_spec, bounds)
    assert c["T1b[j1]"].verdict is Verdict.DISPROVED and c["T1b[j2]"].verdict is Verdict.DISPROVED
    ratio = c["T1b[j1]"].details["ratio_beta_W_S_over_gamma"]
    S = c["T1b[j1]"].details["S_prime"]
    assert ratio[0] == pytest.approx(350 * 100 * S[0] / 5, rel=1e-12)
    assert c["T1b[j1]"].remedy and "gamma_iv >" in c["T1b[j1]"].remedy


@pytest.mark.parametrize("which", ["alpha", "gamma"])
@pytest.mark.parametrize(("side", "verdict"), [("below", Verdict.DISPROVED), ("above", Verdict.PROVED)])
def test_theorem1_boundary(reference_spec, bounds, which, side, verdict):
    g = reference_spec.gains
    vals = []
    for i, b in enumerate(bounds):
        k = 2 * g.W_bar[i] * (g.beta_iv[i] if which == "gamma" else 1.0)
        vals.append(k * lower(b.lower) * (1 - 1e-9) if side == "below" else k * upper(b.upper) * (1 + 1e-9))
    spec = replace_spec(reference_spec, **{f"gains__{which}_iv": tuple(vals)})
    c = _conds(spec, bounds)
    cid = "T1a" if which == "alpha" else "T1b"
    got = [c[f"{cid}[j{i + 1}]"] for i in range(spec.n)]
    assert [x.verdict for x in got] == [verdict] * spec.n
    assert exit_code(summarize(got)) == (0 if verdict is Verdict.PROVED else 1)
    if verdict is Verdict.PROVED:
        part1, part2 = got[0].details[f"split_{which}_iv1_{which}_iv2"]
        assert part2 > 0 and part1 + part2 == pytest.approx(vals[0], rel=1e-15)


def test_theorem1_undecided_is_unknown(reference_spec, model):
    """A loose enclosure (rel_tol 1e-3) and gamma_iv inside it: ball arithmetic cannot decide."""
    loose = [identifier_derivative_bound(model, 0, rel_tol=1e-3, max_boxes=400)]
    S_lo, S_hi = lower(loose[0].lower), upper(loose[0].upper)
    assert S_hi > S_lo * (1 + 1e-6)
    g = reference_spec.gains
    gamma = 2 * g.W_bar[0] * g.beta_iv[0] * math.sqrt(S_lo * S_hi)
    spec = replace_spec(reference_spec, gains__gamma_iv=(gamma, gamma))
    c = _conds(spec, loose)["T1b[j1]"]
    assert c.verdict is Verdict.UNKNOWN
    assert exit_code(summarize([c])) == 1  # UNKNOWN never passes


def test_tiny_projection_radius_proves_theorem1(reference_spec, bounds):
    spec = replace_spec(reference_spec, gains__W_bar=(1e-6, 1e-6))
    c = _conds(spec, bounds)
    assert all(x.verdict is Verdict.PROVED for x in c.values())


def test_the_enclosure_is_cached_per_expressions_and_layout(reference_spec, model, bounds):
    """The branch and bound is memoised on what it depends on (the σ'_iv expressions, the Gaussian layout,
    the tolerance): the searched gains W̄, γ_iv leave it unchanged and it is not recomputed; the basis width
    β_v changes the expressions and the bound; a cached result is a copy the caller may edit."""
    from mrm_codegen.verify import theorem1

    tuned = ControllerModel(replace_spec(reference_spec, gains__W_bar=(2e-3, 2e-3), gains__gamma_iv=(5e4, 5e4)))
    hits = theorem1._stored_enclosure.cache_info().hits
    again = identifier_derivative_bound(tuned, 0)
    assert theorem1._stored_enclosure.cache_info().hits == hits + 1
    assert (again.sq_lower.mid(), again.sq_upper.mid(), again.boxes) == (
        bounds[0].sq_lower.mid(), bounds[0].sq_upper.mid(), bounds[0].boxes)
    again.notes.append("edited")
    assert "edited" not in identifier_derivative_bound(model, 0).notes
    wider = ControllerModel(replace_spec(reference_spec, identifier__width=2 * reference_spec.identifier.width))
    misses = theorem1._stored_enclosure.cache_info().misses
    other = identifier_derivative_bound(wider, 0, rel_tol=1e-3, max_boxes=400)
    assert theorem1._stored_enclosure.cache_info().misses == misses + 1
    assert lower(other.sq_lower) < 0.8 * lower(bounds[0].sq_lower)  # a wider basis: a smaller best point found


def test_the_stored_enclosure_is_exact(model):
    """The cached form of a fresh enclosure (docs/testing.md) gives back the same endpoints bit for bit, and the
    tail bound's upper end: what the conditions and the report read, so a read and a fresh enclosure agree."""
    from mrm_codegen.verify import theorem1

    with theorem1.precision(theorem1.PREC):
        exprs, z = sigma_prime_expressions(model, 1)
    beta, s, centres = theorem1._gaussian_layout(model, 1)
    fresh = theorem1._enclose(tuple(exprs), z, beta, s, tuple(centres), 1e-3, 400)
    again = theorem1._bound_from_json(theorem1._bound_json(fresh))
    for x, y in ((fresh.sq_lower, again.sq_lower), (fresh.sq_upper, again.sq_upper)):
        assert x.rad() == 0 and y.rad() == 0 and x.mid() == y.mid()
    assert fresh.tail_sq_upper.rad() != 0 and upper(again.tail_sq_upper) == upper(fresh.tail_sq_upper)
    assert (again.argmax, again.boxes, again.converged, again.z_box) == (
        fresh.argmax, fresh.boxes, fresh.converged, fresh.z_box)
    with pytest.raises(ValueError, match="not an exact value"):
        theorem1._exact(fresh.tail_sq_upper)
