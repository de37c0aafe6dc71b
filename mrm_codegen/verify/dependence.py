"""Which tunable parameters each required condition reads: the declarations of the modules that state them.

A condition's verdict and margin are functions of the spec; ``tune`` needs to know which of the parameters
it may search can move them (a search counts a condition in its certified margin only where a searched gain
acts on it, and one constraint per family that a gain moves). Each module that states conditions declares
that, next to its statements, as ``READS`` (family → the parameters, by their names in the ``params``
port's declaration :data:`~mrm_codegen.symbolic.layout.JOINT_PARAM_FIELDS`); this module collects them.

The declarations are over :func:`tunable`, the per-joint parameters of the spec's ``[gains]`` and ``[cost]``
tables. They are checked against verify's own evaluation by perturbation (tests/verify/test_condition_dependence.py):
every parameter a family does not declare leaves each of its conditions bit-identical, and every one it
declares moves one of them on the reference spec.
"""

from __future__ import annotations

from collections.abc import Mapping

from mrm_codegen.symbolic.layout import joint_params_from
from mrm_codegen.verify import constants, quantisation, sampled_loop, theorem1

#: the spec tables whose per-joint parameters :func:`tunable` lists
TUNABLE_TABLES: tuple[str, ...] = ("gains", "cost")


def tunable() -> tuple[str, ...]:
    """The per-joint parameters of ``[gains]`` and ``[cost]``, in the ``params`` port's order (read when called,
    so that a declaration extended at run time is seen)."""
    return joint_params_from(*TUNABLE_TABLES)


def reads() -> Mapping[str, frozenset[str]]:
    """Family → the tunable parameters its conditions read, for every required family verify states."""
    out: dict[str, frozenset[str]] = {}
    for module in (theorem1, sampled_loop, quantisation, constants):
        for fam, names in module.READS.items():
            if fam in out:
                raise ValueError(f"condition family {fam!r} declared twice (second in {module.__name__})")
            out[fam] = frozenset(names)
    return out


def family(condition_id: str) -> str:
    """The family of a condition id: ``T1a[j2]`` → ``T1a``, ``P2-axes`` → ``P2-axes``."""
    return condition_id.partition("[")[0]


def gain_families() -> tuple[str, ...]:
    """The families some tunable parameter acts on, in verify's order of statement."""
    return tuple(fam for fam, names in reads().items() if names)
