"""A port's layout, declared once: its fields (name, unit, meaning, size, spec source), in order.

One :class:`Layout` gives both sides of a port, so they cannot drift apart:
- :meth:`Layout.symbols`: the IR :class:`~mrm_codegen.symbolic.ir.Port` and its symbols by field;
- :meth:`Layout.vector`: the numeric vector in the same order, from per-field values;
- :meth:`Layout.slice`: where a field of a joint sits in that vector (no hand-computed offsets).

A port holds the ``shared`` fields (no prefix, e.g. T) and then one block per joint whose signal names
are prefixed ``j<i>_`` (joints numbered from 1 as in the paper). The naming is that of
:class:`~mrm_codegen.symbolic.ir.PortBuilder`: a vector field ``w`` of size N becomes ``w_0 … w_{N-1}``.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import sympy as sp

from mrm_codegen.symbolic.ir import Port, PortBuilder, Signal

#: a field's symbols or values: one for a scalar field, a list for a vector field
Value = sp.Expr | list[sp.Expr]


@dataclass(frozen=True)
class Field:
    """One named element (or vector of elements) of a port."""

    name: str
    unit: str
    meaning: str
    size: int = 1
    #: True: named ``<name>_<k>`` even at size 1 (the params' vectors); False: a scalar (size 1 only)
    vector: bool = False
    #: where the value comes from in the spec (dotted path; per-joint fields are indexed by joint) or how
    #: it is derived; empty for ports whose values are signals, not spec values
    source: str = ""
    #: the sign class (spec schema ``check``: "pos", "nonneg", "any") of a value that is derived rather than
    #: read as is; empty: the schema check of ``source`` holds
    check: str = ""

    def names(self, prefix: str = "") -> list[str]:
        if not self.vector:
            return [prefix + self.name]
        return [f"{prefix}{self.name}_{k}" for k in range(self.size)]


@dataclass(frozen=True)
class Layout:
    """The fields of one port: ``shared`` first, then ``joints[i]`` for joint i + 1."""

    port: str
    description: str
    shared: tuple[Field, ...] = ()
    joints: tuple[tuple[Field, ...], ...] = ()

    def __post_init__(self) -> None:
        for f in (*self.shared, *(f for j in self.joints for f in j)):
            if not f.vector and f.size != 1:
                raise ValueError(f"{self.port}.{f.name}: a scalar field has size 1 (set vector=True)")
        names = self.names()
        if len(set(names)) != len(names):
            raise ValueError(f"{self.port}: duplicate element names")

    @staticmethod
    def prefix(joint: int | None) -> str:
        return "" if joint is None else f"j{joint + 1}_"

    def blocks(self) -> list[tuple[int | None, tuple[Field, ...]]]:
        return [(None, self.shared), *enumerate(self.joints)]

    def names(self) -> list[str]:
        return [n for j, fields in self.blocks() for f in fields for n in f.names(self.prefix(j))]

    @property
    def size(self) -> int:
        return sum(f.size for _, fields in self.blocks() for f in fields)

    def field(self, name: str, joint: int | None = None) -> Field:
        fields = self.shared if joint is None else self.joints[joint]
        for f in fields:
            if f.name == name:
                return f
        raise KeyError(f"{self.port} has no field {name!r}" + ("" if joint is None else f" for joint {joint + 1}"))

    def slice(self, name: str, joint: int | None = None) -> slice:
        """The elements of field ``name`` (of joint ``joint``, 0-based; None: shared) in the vector."""
        k = 0
        for j, fields in self.blocks():
            for f in fields:
                if j == joint and f.name == name:
                    return slice(k, k + f.size)
                k += f.size
        raise KeyError(f"{self.port} has no field {name!r}" + ("" if joint is None else f" for joint {joint + 1}"))

    def symbols(self) -> tuple[Port, dict[str, Value], list[dict[str, Value]]]:
        """The IR port, the shared fields' symbols and each joint's fields' symbols (by field name)."""
        pb = PortBuilder(self.port, self.description)

        def add(fields: tuple[Field, ...], prefix: str) -> dict[str, Value]:
            return {f.name: (pb.add_vector(prefix + f.name, f.size, f.unit, f.meaning) if f.vector
                             else pb.add(prefix + f.name, f.unit, f.meaning)) for f in fields}

        shared = add(self.shared, "")
        joints = [add(fields, self.prefix(i)) for i, fields in enumerate(self.joints)]
        return pb.freeze(), shared, joints

    def vector(self, shared: Mapping[str, Any], joints: Sequence[Mapping[str, Any]]) -> list[Any]:
        """The port's values in port order from the values by field name (every field must be given; a
        field's value is one number/expression or a sequence of ``size`` of them)."""
        if len(joints) != len(self.joints):
            raise ValueError(f"{self.port}: {len(joints)} joint blocks, expected {len(self.joints)}")
        out: list[float] = []
        for j, fields in self.blocks():
            values = shared if j is None else joints[j]
            for f in fields:
                v = values[f.name]
                items = list(v) if isinstance(v, (list, tuple)) else [v]
                if len(items) != f.size:
                    raise ValueError(f"{self.port}.{self.prefix(j)}{f.name}: {len(items)} values, expected {f.size}")
                out += items  # type: ignore[arg-type]  # as given: the spec values are already floats
        return out

    def bind(self, shared: Mapping[str, Any], joints: Sequence[Mapping[str, Any]], indexed: bool = False) -> Port:
        """An output port with the given expressions in layout order. Each element carries its field's
        meaning unindexed (as the controller's outputs always have; inputs' vector elements append " [k]"),
        or, with ``indexed``, indexed like an input (the component laws' vector outputs)."""
        signals = [Signal(name, f.unit, f"{f.meaning} [{k}]" if indexed and f.vector else f.meaning)
                   for j, fields in self.blocks() for f in fields for k, name in enumerate(f.names(self.prefix(j)))]
        return Port(self.port, self.description, tuple(signals), tuple(self.vector(shared, joints)))
