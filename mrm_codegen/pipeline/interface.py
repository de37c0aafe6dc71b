"""The controller's interface, described once per spec and options: what every renderer of ``generate`` and
``fmu`` reads.

A gain travels one path: its declaration (:data:`~mrm_codegen.symbolic.layout.JOINT_PARAM_FIELDS`: name, unit,
meaning, the spec field it is read from) gives the ``params`` port its named element
(:func:`~mrm_codegen.symbolic.layout.param_layout`, the IR functions' port); its value comes from that spec field
(:func:`~mrm_codegen.symbolic.parameters.param_values`, which computes the derived ones: identifier scales and
centres, the critic's initial weights) in the layout's order, and is paired here with the step's ``params``
port signals, once, as :class:`ParamValues`. The C header's struct members and ``MRM_PARAMS_DEFAULT_INIT``,
the NumPy module's ``PARAM_NAMES``/``PARAM_INDEX``/``DEFAULT_PARAMS``, the manifest's ``params`` signals, the
FMU's parameter variables and their start values are rendered from an :class:`Interface`: each printer takes
the vector in the order of the port whose signal names it prints (the names and the vector are that one
pairing), so none computes an order of its own.
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass
from functools import cached_property

from mrm_codegen.backends.contract import CheckedParam
from mrm_codegen.backends.degraded import DegradedRule
from mrm_codegen.options import Options, Precision
from mrm_codegen.pipeline import build, inputs
from mrm_codegen.spec.schema import Spec
from mrm_codegen.symbolic.ir import Function, Port
from mrm_codegen.symbolic.layout import Structure, param_layout
from mrm_codegen.symbolic.parameters import param_values


@dataclass(frozen=True)
class ParamValues(Mapping[str, float]):
    """The ``params`` port's values by name (a mapping: ``pv["j1_alpha_iv"]``, ``"T" in pv``, iteration over the
    names), and as the port's vector (``pv.vector``, in the order of ``pv.names``: the C struct's, the NumPy
    vector's, the FMU's value references)."""

    names: tuple[str, ...]
    vector: tuple[float, ...]

    def __post_init__(self) -> None:
        if len(self.names) != len(self.vector):
            raise ValueError(f"{len(self.vector)} parameter values for {len(self.names)} names")
        if len(set(self.names)) != len(self.names):
            raise ValueError("parameter names repeat")

    @classmethod
    def of(cls, spec: Spec, ablations: tuple[str, ...] = ()) -> ParamValues:
        """The spec's values (derived ones included) under the names of its structure's ``params`` layout."""
        st = Structure.from_spec(spec, ablations)
        return cls(tuple(param_layout(st).names()), tuple(param_values(spec, ablations)))

    @classmethod
    def on_port(cls, port: Port, vector: Sequence[float]) -> ParamValues:
        """``vector`` (in the port's order) under the names of the IR ``port``'s signals: what the renderers print."""
        return cls(tuple(s.name for s in port.signals), tuple(vector))

    def __len__(self) -> int:
        return len(self.names)

    def __iter__(self) -> Iterator[str]:
        return iter(self.names)

    @cached_property
    def index(self) -> Mapping[str, int]:
        """name → position in the port."""
        return {name: k for k, name in enumerate(self.names)}

    def __getitem__(self, name: str) -> float:
        """The value of the element ``name`` (``j1_alpha_iv``, ``T``)."""
        try:
            return self.vector[self.index[name]]
        except KeyError:
            raise KeyError(f"no parameter {name!r} in the params port") from None


@dataclass(frozen=True)
class Interface:
    """Everything ``generate`` and ``fmu`` render, built once: the options, the structure, the IR functions (their
    ports carry every signal's name, unit and meaning), the parameter values by name, the checked parameters and
    the flat API's degraded mode."""

    spec: Spec
    options: Options
    structure: Structure
    init: Function
    step: Function
    components: tuple[Function, ...]
    params: ParamValues
    checked: tuple[CheckedParam, ...]
    degraded: DegradedRule

    @property
    def functions(self) -> list[Function]:
        """``[init, step, *components]``: the library's functions in its order."""
        return [self.init, self.step, *self.components]

    def c_library(self, precision: Precision, banner: tuple[str, ...]) -> dict[str, str]:
        """The C library of one precision (header and source text by file name), with the options' math."""
        return build.controller_library(self.structure, self.params.vector, precision, banner,
                                        degraded=self.degraded, math=self.options.math)

    def numpy_module(self, prefix: str, banner: tuple[str, ...]) -> str:
        """The NumPy module of the library functions, with the parameters' names and values."""
        return build.numpy_module(self.structure, prefix, banner, self.params.vector, self.params.names)


def describe(spec: Spec, options: Options) -> Interface:
    """The interface of the proposed controller for ``spec`` (a validated spec) and ``options``."""
    st = Structure.from_spec(spec)
    init, step = build.controller_functions(st)
    # the step's own port names (what every renderer prints) with the values in the layout's order; the
    # length check of ParamValues is the only one needed: the port is built from that layout (symbolic/layout.py)
    params = ParamValues.on_port(step.port("params"), param_values(spec))
    return Interface(spec=spec, options=options, structure=st, init=init, step=step,
                     components=tuple(build.component_functions(st)), params=params,
                     checked=build.checked_params(st), degraded=inputs.degraded_rule(spec))
