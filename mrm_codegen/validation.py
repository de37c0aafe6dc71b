"""One validation for every command: ``spec``, ``generate``, ``verify`` and ``simulate`` (and the Python
API ``run_closed_loop``) load a spec only through :func:`load_valid_spec`, so they accept and refuse the
same files with the same one-line message, which names the spec file.

Two layers, one entry point:

1. the loader (:mod:`mrm_codegen.spec.loader`): every rule decidable from the spec alone (schema, single
   fields, relations between fields, sampling, planarity);
2. here, the rules on the controller's parameter vector (:func:`~mrm_codegen.symbolic.parameters.param_values`),
   which only the symbolic layer can compute:

   * it can be built: the A13 "game" initialisation needs γ_ip > √R_i/B_i (the exception of
     ``param_values`` itself, so the rule and the computation cannot drift);
   * every element of :func:`mrm_codegen.backends.contract.checked_params` (divisors of step and init,
     the guards u_max and tau_clamp) lies in ``contract.DIVISOR_RANGE``: the generated ``check_params``
     would reject the spec's own parameters otherwise, and the simulation runs that library.

Why not in the loader: which parameters divide is a property of the IR and of the switches
(``friction_eps`` divides only with sgn smoothing on; the identifier scales |A|·2π/period are derived
values), so a declaration in the schema would either duplicate ``param_values`` or go stale for some
switch combination, and ``spec/`` is the bottom of the pipeline (it must not import symbolic/ or
backends/). The price is building the IR once per controller structure (about 1 s), which the command
then reuses: the functions come from the pipeline's cache (:mod:`mrm_codegen.pipeline.build`).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from mrm_codegen.backends import contract
from mrm_codegen.errors import SpecError
from mrm_codegen.pipeline.build import checked_params
from mrm_codegen.spec import loader, relations, schema
from mrm_codegen.spec.schema import Spec
from mrm_codegen.symbolic.layout import Structure
from mrm_codegen.symbolic.parameters import InfeasibleGame, param_values, parameter_source


def load_valid_spec(path: str | Path | None = None) -> Spec:
    """Load a spec file (``None``: the shipped default) and apply every rule any command depends on."""
    data, source = loader.read_document(path)
    spec = loader.spec_from_dict(data, source=source, base=loader.document_dir(path))
    check_parameters(spec, source, data)
    return spec


def parse_valid_spec(raw: bytes | str, source: str = "<text>") -> Spec:
    """:func:`load_valid_spec` for TOML text."""
    data = loader.parse_document(raw, source)
    spec = loader.spec_from_dict(data, source=source)
    check_parameters(spec, source, data)
    return spec


def check_parameters(spec: Spec, source: str, data: dict[str, Any] | None = None) -> None:
    """The rules on the parameter vector (see the module docstring). ``data``, the parsed document,
    only shapes the field paths of messages (``cost.R`` for a broadcast scalar, ``cost.R[1]`` for a list)."""
    st = Structure.from_spec(spec)
    try:
        values = param_values(spec)
    except InfeasibleGame as exc:
        i = exc.joint
        raise SpecError(relations.joint_path(data, "gains.gamma_p", i), spec.gains.gamma_p[i],
                        f"gamma_p > sqrt(R)/B = {exc.threshold:.6g} for critic_init = 'game' (the scalar game "
                        "of the A13 initialisation exists)", source=source) from None
    lo, hi = contract.DIVISOR_RANGE
    for cp in checked_params(st):  # the pipeline's cache: the command reuses the functions
        value = values[cp.index]
        if lo <= value <= hi:
            continue
        field, joint = parameter_source(cp.name, st)
        path, shown = _field_value(spec, data, field, joint)
        here = "" if value == shown else f" (here {cp.name} = {value:.6g})"
        raise SpecError(path, shown, f"{cp.name}{here} in [2^-40, 2^40] = [{lo:.3g}, {hi:.3g}] ({cp.name} is "
                        f"{cp.why}; the generated check_params rejects it outside that range)", source=source)


def _field_value(spec: Spec, data: dict[str, Any] | None, field: str, joint: int | None) -> tuple[str, Any]:
    """(path as the message shows it, the spec's value there) of a field, for joint ``joint``."""
    node: Any = spec
    for part in field.split("."):
        node = getattr(node, part)
    f = schema.field_at(field)
    if joint is not None and f is not None and f.metadata.get("per_joint"):
        return relations.joint_path(data, field, joint), node[joint]
    return field, node


def spec_with_joints(n: int, base: str | Path | None = None) -> str:
    """TOML text of ``base`` (default: the shipped spec) with n joints: every per-joint field (schema
    metadata ``per_joint`` or ``length = "n"``) cycled to length n. For scaling studies (benchmarks,
    tests of generation for n = 2, 4, 7, 16)."""
    import dataclasses

    from mrm_codegen.spec.dump import dump_spec

    base_spec = load_valid_spec(base)
    n0 = base_spec.n

    def cycle(obj):
        changes = {}
        for f in dataclasses.fields(obj):
            v = getattr(obj, f.name)
            if dataclasses.is_dataclass(v):
                changes[f.name] = cycle(v)
            elif (f.metadata.get("per_joint") or f.metadata.get("length") == "n") and isinstance(v, tuple):
                changes[f.name] = tuple(v[k % n0] for k in range(n))
        return dataclasses.replace(obj, **changes)

    spec = cycle(base_spec)
    spec = dataclasses.replace(spec, robot=dataclasses.replace(spec.robot, n_joints=n))
    text = dump_spec(spec)
    parse_valid_spec(text, source=f"spec_with_joints({n})")  # validate
    return text
