# ruff: noqa: E501  (one case per line: the table reads better unwrapped)
"""Regenerate the malformed-spec corpus from ``specs/reference.toml`` (one defect per file).

    python tests/malformed_specs/make_corpus.py

Each file starts with ``# expect: <field path>`` (the path the one-line error must name) and may carry
``# shows: <text>`` (a substring the message must show, e.g. the value). The files are committed; rerun this only when
the reference spec changes, then review the diff. Not collected by pytest (no ``test_`` prefix).
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

HERE = Path(__file__).resolve().parent
REFERENCE = HERE.parents[1] / "specs" / "reference.toml"

Edit = Callable[[str], "str | bytes"]


def sub(old: str, new: str) -> Edit:
    """Replace a text that occurs exactly once in the reference spec."""
    def edit(text: str) -> str:
        assert text.count(old) == 1, f"{old!r} occurs {text.count(old)} times"
        return text.replace(old, new)
    return edit


def append(extra: str) -> Edit:
    """Add text (a table the reference spec leaves at its defaults) at the end."""
    def edit(text: str) -> str:
        return text + extra
    return edit


def drop_line(start: str) -> Edit:
    def edit(text: str) -> str:
        lines = text.splitlines(keepends=True)
        hits = [ln for ln in lines if ln.startswith(start)]
        assert len(hits) == 1, start
        return "".join(ln for ln in lines if not ln.startswith(start))
    return edit


def drop_table(header: str) -> Edit:
    """Remove a [table] header and its keys, up to the next header."""
    def edit(text: str) -> str:
        out, skipping = [], False
        for ln in text.splitlines(keepends=True):
            if ln.startswith("["):
                skipping = ln.split("#")[0].strip() == header
            if not skipping:
                out.append(ln)
        return "".join(out)
    return edit


def to_bytes(edit: Edit, old: bytes, new: bytes) -> Edit:
    def wrapped(text: str) -> bytes:
        data = str(edit(text)).encode()
        assert data.count(old) == 1
        return data.replace(old, new)
    return wrapped


def both(first: Edit, second: Edit) -> Edit:
    return lambda text: second(str(first(text)))


def keep(text: str) -> str:
    return text


def urdf(name: str) -> Edit:
    """The reference spec as a URDF spec (docs/spec.md): ``robot.urdf = "urdf/<name>.urdf"`` (a file of
    :data:`URDFS`), the axes and the link tables left out."""
    def edit(text: str) -> str:
        out = []
        for ln in text.splitlines(keepends=True):
            key = ln.split("=")[0].strip()
            if key in ("z_link", "z_motor", "length", "mass", "com", "inertia"):
                continue
            out.append(ln)
            if ln.startswith("n_joints"):
                out.append(f'urdf = "urdf/{name}.urdf"\n')
        return "".join(out)
    return edit


_LINK = ('  <link name="{0}"><inertial><origin xyz="{1} 0 0"/><mass value="{2}"/>'
         '<inertia ixx="0.001" ixy="0" ixz="0" iyy="{3}" iyz="0" izz="{3}"/></inertial></link>\n')
_JOINT = ('  <joint name="{0}" type="{1}"><parent link="{2}"/><child link="{3}"/><origin xyz="{4} 0 0"/>'
          '<axis xyz="0 1 0"/>{5}</joint>\n')


def _arm(j2: str = "revolute", m2: str = "0.6", i2: str = "0.005", more: str = "", j2_extra: str = "") -> str:
    """A 2R arm in the xz plane (the reference spec's links), with at most one defect."""
    return ('<?xml version="1.0"?>\n<robot name="two">\n  <link name="base"/>\n' + _LINK.format("l1", 0.2, 1.5, 0.01)
            + _LINK.format("l2", 0.15, m2, i2) + _JOINT.format("j1", "revolute", "base", "l1", 0, "")
            + _JOINT.format("j2", j2, "l1", "l2", 0.25, j2_extra) + more + "</robot>\n")


_L3 = _LINK.format("l3", 0.1, 0.3, 0.002)
#: the URDF files of the cases (written to urdf/), by name
URDFS: dict[str, str] = {
    "two": _arm(),
    "prismatic": _arm(j2="prismatic"),
    "branch": _arm(more=_L3 + _JOINT.format("j3", "revolute", "l1", "l3", 0, "")),
    "zero_mass": _arm(m2="0"),
    "inertia_not_pd": _arm(i2="0"),  # a rod along x: its inertia about the centre of mass is singular
    "inertia_negative": _arm(i2="-0.005"),
    "three_joints": _arm(more=_L3 + _JOINT.format("j3", "revolute", "l2", "l3", 0.25, "")),
    "mimic": _arm(j2_extra='<mimic joint="j1"/>'),
    "gripper": _arm(more=_L3 + _JOINT.format("grip", "revolute", "l2", "l3", 0.1, "")),
}


def urdf_robot(name: str, keys: str) -> Edit:
    """:func:`urdf` with more [robot] keys (robot.base_link, tip_link, locked) after ``robot.urdf``."""
    return both(urdf(name), sub(f'urdf = "urdf/{name}.urdf"\n', f'urdf = "urdf/{name}.urdf"\n{keys}\n'))

# (file stem, expected path, substring the message shows or "", edit)
CASES: list[tuple[str, str, str, Edit]] = [
    # --- TOML syntax and encoding --------------------------------------------------------------------
    ("syntax_missing_equals", "<toml>", "gear 100", sub("gear = 100", "gear 100")),
    ("syntax_unclosed_string", "<toml>", "", sub('name = "reference"', 'name = "reference')),
    ("syntax_duplicate_key", "<toml>", "", sub("gear = 100\n", "gear = 100\ngear = 101\n")),
    ("syntax_duplicate_table", "<toml>", "", sub("[cost]", "[cost]\n[cost]")),
    ("syntax_unclosed_array", "<toml>", "", sub('amplitude = ["-30 deg", "45 deg"]', 'amplitude = ["-30 deg", "45 deg"')),
    ("syntax_bad_number", "<toml>", "0.5.1", sub("alpha_e = 0.5", "alpha_e = 0.5.1")),
    ("syntax_deep_nesting", "<toml>", "deeply nested", sub("rho_V = 2.3", "rho_V = " + "[" * 3000 + "]" * 3000)),
    ("syntax_nul_byte", "<toml>", "", sub("rho_U = 2.6", "rho_U = 2.6\0")),
    ("encoding_not_utf8", "<file>", "xff", to_bytes(keep, b"Recommended", b"Recommended \xff\xfe")),
    ("empty_document", "<root>", "<empty>", lambda text: ""),
    # --- structure: missing and unknown keys ---------------------------------------------------------
    ("missing_key_gear", "model.gear", "<missing>", drop_line("gear = ")),
    ("missing_key_n_joints", "robot.n_joints", "<missing>", drop_line("n_joints = ")),
    ("missing_table_cost", "cost", "<missing>", drop_table("[cost]")),
    ("missing_table_robot", "robot", "<missing>", drop_table("[robot]")),
    ("missing_subtable_links", "plant.links", "<missing>", drop_table("[plant.links]")),
    ("unknown_key_typo", "model.gaer", "did you mean 'gear'", sub("gear = 100", "gaer = 100")),
    ("unknown_key_switch_typo", "interpretation.torsion_sgn", "did you mean 'torsion_sign'",
     sub('torsion_sign = "motor_minus_link"', 'torsion_sgn = "motor_minus_link"')),
    ("unknown_table", "extras", "", lambda text: text + "\n[extras]\nfoo = 1\n"),
    ("unknown_key_quoted_newline", 'model."gear\\nx"', "", sub("gear = 100\n", 'gear = 100\n"gear\\nx" = 1\n')),
    ("table_is_scalar", "cost", "", lambda text: "cost = 1\n" + str(drop_table("[cost]")(text))),
    ("array_of_tables", "gains", "", sub("[gains]", "[[gains]]")),
    # --- wrong types ---------------------------------------------------------------------------------
    ("type_string_for_number", "gains.alpha_e", "'fast'", sub("alpha_e = 0.5", 'alpha_e = "fast"')),
    ("type_bool_for_number", "model.gear", "True", sub("gear = 100", "gear = true")),
    ("type_number_for_switch", "interpretation.torsion_sign", "",
     sub('torsion_sign = "motor_minus_link"', "torsion_sign = 1")),
    ("type_string_for_bool", "interpretation.u2_sgn", "'yes'", sub("u2_sgn = true", 'u2_sgn = "yes"')),
    ("type_float_for_int", "identifier.n_hidden", "9.0", sub("n_hidden = 9", "n_hidden = 9.0")),
    ("type_datetime", "reference.period", "1979", sub('period = "40 s"', "period = 1979-05-27")),
    ("type_table_for_number", "cost.Q", "", sub("Q = 5.76e-4", "Q = { value = 5.76e-4 }")),
    ("type_int_for_name", "meta.name", "42", sub('name = "reference"', "name = 42")),
    ("type_list_element", "plant.links.mass[1]", "True", sub('mass = ["1.5 kg", "0.6 kg"]', 'mass = ["1.5 kg", true]')),
    ("type_nested_list", "model.fb[0]", "", sub('fb = "12 mNm*s/rad"', "fb = [[0.012], [0.012]]")),
    ("unit_wrong_dimension", "controller.sample_period", "Nm", sub('sample_period = "0.25 ms"', 'sample_period = "0.25 Nm"')),
    ("unit_unknown", "model.fc", "30 kg", sub('fc = "30 mNm"', 'fc = "30 kg"')),
    ("unit_malformed", "model.motor_inertia", "", sub('motor_inertia = "120 g*cm^2"', 'motor_inertia = "g*cm^2 120"')),
    # --- NaN / inf / out of the float range ----------------------------------------------------------
    ("nan_gain", "gains.alpha_iv", "nan", sub("alpha_iv = 800", "alpha_iv = nan")),
    ("inf_inertia", "model.motor_inertia", "inf", sub('motor_inertia = "120 g*cm^2"', "motor_inertia = inf")),
    ("neg_inf_list_element", "plant.friction.fb[0]", "-inf",
     sub('fb = ["15 mNm*s/rad", "13 mNm*s/rad"]', 'fb = [-inf, "13 mNm*s/rad"]')),
    ("nan_axis_component", "robot.z_link[0][0]", "nan",
     sub("z_link = [[0.0, 1.0, 0.0],", "z_link = [[nan, 1.0, 0.0],")),
    ("inf_via_unit_string", "model.u_max", "1e999", sub('u_max = "1.0 Nm"', 'u_max = "1e999 Nm"')),
    ("huge_integer", "model.gear", "", sub("gear = 100", "gear = 1" + "0" * 400)),
    ("float32_overflow", "cost.Q", "1e+39", sub("Q = 5.76e-4", "Q = 1e39")),
    ("float32_underflow_product", "model.motor_inertia", "", sub("gear = 100", "gear = 1e-34")),
    # --- signs and zeros -----------------------------------------------------------------------------
    ("negative_mass", "plant.links.mass[0]", "-1.5 kg", sub('mass = ["1.5 kg", "0.6 kg"]', 'mass = ["-1.5 kg", "0.6 kg"]')),
    ("negative_gain", "gains.alpha_e", "-0.5", sub("alpha_e = 0.5", "alpha_e = -0.5")),
    ("negative_friction", "model.fc", "-30 mNm", sub('fc = "30 mNm"', 'fc = "-30 mNm"')),
    ("negative_seed", "plant.collisions.seed", "-1", sub("seed = 1", "seed = -1")),
    ("zero_e_F10", "model.e_F10", "0", sub('e_F10 = "1.33e4 Nm/rad"      #', "e_F10 = 0 #")),
    ("zero_c_F", "model.c_F", "0", sub('c_F = "0.0835 1/Nm"          #', 'c_F = "0 1/Nm" #')),
    ("zero_true_c_F", "plant.compliance.c_F", "",
     sub('[plant.compliance]\nc_F = "0.0835 1/Nm"', '[plant.compliance]\nc_F = 0.0')),
    ("zero_sample_period", "controller.sample_period", "", sub('sample_period = "0.25 ms"', "sample_period = 0")),
    ("negative_n_joints", "robot.n_joints", "-2", sub("n_joints = 2", "n_joints = -2")),
    # --- lengths and sizes ---------------------------------------------------------------------------
    ("per_joint_too_long", "model.gear", "", sub("gear = 100", "gear = [100, 100, 100]")),
    ("per_joint_too_short", "reference.amplitude", "", sub('amplitude = ["-30 deg", "45 deg"]', 'amplitude = ["-30 deg"]')),
    ("axis_four_components", "robot.z_link[0]", "", sub("z_link = [[0.0, 1.0, 0.0],", "z_link = [[0.0, 1.0, 0.0, 0.0],")),
    ("axes_fewer_than_joints", "robot.z_link", "", sub("n_joints = 2", "n_joints = 3")),
    ("n_joints_too_many", "robot.n_joints", "65", sub("n_joints = 2", "n_joints = 65")),
    ("collision_pair_length", "plant.collisions.amplitude", "",
     sub('amplitude = ["0.2 Nm", "0.5 Nm"]', 'amplitude = ["0.2 Nm"]')),
    ("huge_array", "bounds.rho_V", "", sub("rho_V = 2.3", "rho_V = [" + ", ".join(["2.3"] * 20000) + "]")),
    ("int_out_of_range", "plant.sensors.link_bits", "64", sub("link_bits = 19", "link_bits = 64")),
    # --- switches ------------------------------------------------------------------------------------
    ("switch_unknown_value", "interpretation.critic_basis", "'odd'", sub('critic_basis = "even"', 'critic_basis = "odd"')),
    ("switch_wrong_case", "interpretation.torsion_sign", "did you mean",
     sub('torsion_sign = "motor_minus_link"', 'torsion_sign = "Motor_Minus_Link"')),
    ("switch_integrator_rk4", "controller.integrator", "'rk4'", sub('integrator = "forward_euler"', 'integrator = "rk4"')),
    ("switch_plant_level", "plant.level", "'P2'", sub('level = "P0"', 'level = "P2"')),
    ("format_version_2", "meta.format_version", "2", sub("format_version = 1", "format_version = 2")),
    ("name_with_spaces", "meta.name", "", sub('name = "reference"', 'name = "my reference spec"')),
    ("description_control_char", "meta.description", "", sub('description = "Recommended', 'description = "Rec\\u0007ommended')),
    # --- physics and cross-field consistency ---------------------------------------------------------
    ("axis_not_unit", "robot.z_motor[0]", "", sub("z_motor = [[0.0, 1.0, 0.0],", "z_motor = [[0.0, 2.0, 0.0],")),
    ("axis_zero", "robot.z_link[1]", "", sub("[0.0, 1.0, 0.0]]\nz_motor", "[0.0, 0.0, 0.0]]\nz_motor")),
    ("dt_not_dividing_T", "plant.dt", "", sub('dt = "50 us"', 'dt = "70 us"')),
    ("dt_larger_than_T", "plant.dt", "", sub('dt = "50 us"', 'dt = "1 ms"')),
    ("dt_too_many_substeps", "plant.dt", "", sub('dt = "50 us"', "dt = 2.5e-11")),
    ("filter_above_nyquist", "controller.velocity_filter_hz", "", sub("velocity_filter_hz = 400 ", "velocity_filter_hz = 3000 ")),
    ("duration_below_period", "reference.duration", "", sub('duration = "80 s"', 'duration = "0.1 ms"')),
    ("collision_range_reversed", "plant.collisions.duration", "",
     sub('duration = ["20 ms", "80 ms"]', 'duration = ["80 ms", "20 ms"]')),
    ("game_infeasible", "gains.gamma_p", "1.9", sub("R = 1.0", "R = 1e7")),
    ("tan_clamp_product", "model.tau_clamp", "c_F*tau_clamp", sub('tau_clamp = "30 Nm"', 'tau_clamp = "1e6 Nm"')),
    ("degraded_safe_torque_above_u_max", "degraded.safe_torque", "u_max", append('\n[degraded]\nsafe_torque = "2 Nm"\n')),
    ("degraded_ramp_zero", "degraded.ramp_periods", "[1, 1000000]", append("\n[degraded]\nramp_periods = 0\n")),
    ("degraded_holding_ramp_zero", "degraded.holding_ramp_periods", "[1, 1000000]", append("\n[degraded]\nholding_ramp_periods = 0\n")),
    ("degraded_holding_filter_negative", "degraded.holding_filter_periods", "[0, 1000000]", append("\n[degraded]\nholding_filter_periods = -1\n")),
    ("axes_not_planar", "robot.z_link[1]", "parallel to robot.z_link[0]",
     sub("[0.0, 1.0, 0.0]]\nz_motor", "[1.0, 0.0, 0.0]]\nz_motor")),
    # --- robot.urdf (docs/spec.md): the file and its elements ---------------------------------------------
    ("urdf_missing_file", "robot.urdf", "no such file", urdf("missing")),
    ("urdf_prismatic_joint", "robot.urdf", "joint \"j2\": expected a revolute", urdf("prismatic")),
    ("urdf_not_serial", "robot.urdf", "serial chain", urdf("branch")),
    ("urdf_zero_mass", "robot.urdf", "link \"l2\"", urdf("zero_mass")),
    ("urdf_inertia_not_positive_definite", "robot.urdf", "positive definite", urdf("inertia_not_pd")),
    ("urdf_inertia_negative", "robot.urdf", "positive semi-definite <inertia>", urdf("inertia_negative")),
    ("urdf_more_joints_than_n", "robot.urdf", "robot.n_joints = 2", urdf("three_joints")),
    ("urdf_mimic_joint", "robot.urdf", "mimic", urdf("mimic")),
    ("urdf_with_link_table", "plant.links.length", "robot.urdf",
     both(urdf("two"), sub("[plant.links]\n", '[plant.links]\nlength = ["0.25 m", "0.25 m"]\n'))),
    ("urdf_axis_disagrees", "robot.z_link[0]", "joint \"j1\"",
     both(urdf("two"), sub("n_joints = 2\n", "n_joints = 2\nz_link = [[0.0, 0.0, 1.0], [0.0, 1.0, 0.0]]\n"))),
    # --- robot.base_link, tip_link, locked (docs/spec.md): names of the URDF, the chain they select --------------
    ("urdf_tip_link_unknown", "robot.tip_link", "did you mean 'l2'", urdf_robot("two", 'tip_link = "l_2"')),
    ("urdf_base_link_unknown", "robot.base_link", "3 links: base, l1, l2", urdf_robot("two", 'base_link = "foo"')),
    ("urdf_locked_unknown_joint", "robot.locked.j3", "2 joints: j1, j2", urdf_robot("two", "locked = {j3 = 0.1}")),
    ("urdf_locked_wrong_unit", "robot.locked.j2", "unit of angle", urdf_robot("two", 'locked = {j2 = "3 mm"}')),
    ("urdf_tip_not_below_base", "robot.tip_link", "below robot.base_link 'l2'",
     urdf_robot("two", 'base_link = "l2"\ntip_link = "l1"')),
    ("urdf_gripper_not_locked", "robot.urdf", "robot.locked to hold it", urdf_robot("gripper", 'tip_link = "l2"')),
    ("urdf_tip_link_without_urdf", "robot.tip_link", "no value without robot.urdf",
     sub("n_joints = 2\n", 'n_joints = 2\ntip_link = "l2"\n')),
    # --- the controller's parameter vector (mrm_codegen.validation) ---------------------------------------
    ("divisor_out_of_range", "cost.R", "j1_R in [2^-40, 2^40]",
     both(sub("R = 1.0", "R = 2e12"), sub('critic_init = "game"', 'critic_init = "zero"'))),
    ("guard_out_of_range", "model.u_max", "j1_u_max in [2^-40, 2^40]", sub('u_max = "1.0 Nm"', 'u_max = "2e12 Nm"')),
    ("derived_divisor_out_of_range", "reference.amplitude[0]", "j1_id_scale_0",
     sub('amplitude = ["-30 deg", "45 deg"]', 'amplitude = ["-1e-30 deg", "45 deg"]')),
]


def main() -> None:
    reference = REFERENCE.read_text(encoding="utf-8")
    for old in [*HERE.glob("*.toml"), *HERE.glob("urdf/*.urdf")]:
        old.unlink()
    (HERE / "urdf").mkdir(exist_ok=True)
    for name, text in URDFS.items():
        (HERE / "urdf" / f"{name}.urdf").write_text(text, encoding="utf-8")
    for stem, expect, value, edit in CASES:
        body = edit(reference)
        header = f"# expect: {expect}\n" + (f"# shows: {value}\n" if value else "")
        data = header.encode() + (body if isinstance(body, bytes) else body.encode())
        (HERE / f"{stem}.toml").write_bytes(data)
    print(f"{len(CASES)} cases written to {HERE}")


if __name__ == "__main__":
    main()
