"""The shared building blocks (``symbolic/blocks.py``) are the one place the proposed law, the baseline and
the component laws get their front end, critic features, l̇ filter and critic update from (issue 10 D4).

Two checks: the three law modules call none of the equation functions a block wraps (so a copy of a block
cannot creep back in), and each of them does call the blocks (so the table of blocks.py stays true).
"""

from __future__ import annotations

import ast

import pytest
from tests_paths import ROOT

SYMBOLIC = ROOT / "mrm_codegen" / "symbolic"
LAWS = ("controller.py", "baseline.py", "components.py")

#: equation functions that only a block may call: (module alias, function) → the block that wraps it
WRAPPED: dict[tuple[str, str], str] = {
    ("compliance", "total_torsion"): "torque_estimate",
    ("compliance", "joint_torque_estimate"): "torque_estimate",
    ("compliance", "tan_clamp_limit"): "torque_estimate",
    ("joint_model", "input_gain"): "input_gain",
    ("joint_model", "nominal_friction"): "model_compensation",
    ("control_law", "model_compensation"): "model_compensation",
    ("control_law", "tracking_error"): "tracking_errors / velocity_error / initial_front_end",
    ("control_law", "filtered_error"): "tracking_errors / initial_front_end",
    ("control_law", "first_order_lowpass"): "velocity_estimate / measured_ldot",
    ("control_law", "forward_euler"): "euler_step (vectors)",
    ("basis", "critic_basis"): "critic_features",
    ("critic", "value_gradient"): "value_gradient",
    ("critic", "critic_regressor"): "critic_weight_step",
    ("critic", "critic_weight_rate"): "critic_weight_step",
}

#: the blocks each law module must use
USES: dict[str, set[str]] = {
    "controller.py": {"front_end", "initial_front_end", "critic_features", "value_gradient", "measured_ldot",
                      "critic_weight_step", "euler_step", "state_lists"},
    "baseline.py": {"front_end", "initial_front_end", "critic_features", "value_gradient", "measured_ldot",
                    "critic_weight_step", "state_lists"},
    "components.py": {"input_gain", "torque_estimate", "velocity_error", "model_compensation", "critic_features",
                      "value_gradient", "critic_weight_step", "euler_step"},
}


def _calls(path) -> list[tuple[str, str, int]]:
    """(module alias, attribute, line) of every ``alias.attr(...)`` call in ``path``."""
    out = []
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute) \
                and isinstance(node.func.value, ast.Name):
            out.append((node.func.value.id, node.func.attr, node.lineno))
    return out


def _block_imports(path) -> set[str]:
    """Names a module imports from ``mrm_codegen.symbolic.blocks`` (under their original names)."""
    names: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.ImportFrom) and node.module == "mrm_codegen.symbolic.blocks":
            names |= {a.name for a in node.names}
    return names


@pytest.mark.parametrize("law", LAWS)
def test_laws_do_not_rebuild_a_block(law: str) -> None:
    """A scalar ``control_law.forward_euler`` of a state scalar is allowed in the controller (its RISE and
    identifier states are scalars) and in the baselines (B4's super-twisting integral v_i is a scalar); every
    other wrapped equation is reached through its block only."""
    found = [(alias, attr, line) for alias, attr, line in _calls(SYMBOLIC / law) if (alias, attr) in WRAPPED]
    if law in ("controller.py", "baseline.py"):
        found = [c for c in found if c[:2] != ("control_law", "forward_euler")]
    assert not found, "\n".join(f"{law}:{line}: {alias}.{attr} — use blocks.{WRAPPED[(alias, attr)]}"
                                for alias, attr, line in found)


@pytest.mark.parametrize("law", LAWS)
def test_laws_use_the_blocks(law: str) -> None:
    missing = USES[law] - _block_imports(SYMBOLIC / law)
    assert not missing, f"{law} no longer imports {sorted(missing)} from symbolic/blocks.py (update its table)"


def test_blocks_are_the_wrappers() -> None:
    """The wrapped equation functions are called in blocks.py (the test's list is not stale)."""
    called = {(alias, attr) for alias, attr, _ in _calls(SYMBOLIC / "blocks.py")}
    assert not set(WRAPPED) - called, sorted(set(WRAPPED) - called)
