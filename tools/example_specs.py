"""Write the example specs of the URDF arms, examples/ur5.toml (6 joints) and examples/panda.toml (7 joints).

    python tools/example_specs.py            # rewrite them
    python tools/example_specs.py --check    # exit 1 if one differs from what this would write

The link side is the URDF (examples/urdf/, docs/spec.md); the motor side is per joint in the spec, and this tool
chooses it by one rule, so that each joint module is the reference spec's (specs/reference.toml, sized for its
joint 1) scaled to the load it carries:

1. the design torque τ_d,i of joint i is its largest static gravity torque max_q |G_i(q)| over 20 000 uniform
   random configurations within the URDF's limits (clipped to ±π; Pinocchio on the shipped URDF), floored at
   10 % of the arm's largest (a vertical first axis or a wrist whose centre of mass is on its axis carries no
   gravity load, but its motor still accelerates the links);
2. k_i = max(τ_d,i / 5.3 Nm, M_ii(q_0) / 0.171 kg·m²): the reference joint 1's static torque at q = 0 and its
   link inertia (docs/plant.md §2), for which Table 1's module (gear 100, I_m = 120 g·cm², u_max = 1 Nm) is the
   reference's; M_ii(q_0) is the joint's link inertia at the start of the reference (Pinocchio's CRBA). The
   inertia term keeps the link-to-rotor inertia ratio M_ii / (γ² I_m) at most the reference's 1.4: a vertical
   first axis carries no gravity load but the whole arm's inertia, and with the gravity rule alone the Panda's
   joint 1 had a ratio of 5 and verify's sampled-data loop condition (rho[j1]) failed;
3. torques and rotor inertia scale with k_i (u_max, I_m, friction fb, fc, fs and its bounds ρ, the disturbance
   bounds ρ_die, ρ_dic, the tan clamp τ_clamp, the position-dependent friction): a motor of k times the torque
   of the same family; the harmonic drive's stiffnesses e_F10, e_W10 scale with k_i and its stiffening c_F, c_W
   with 1/k_i (a drive rated for k times the torque deflects alike at k times the load). Shapes (f_τ,
   ρ_V, ρ_U, ρ_fip) and the gear ratio 100 stay. Gains, cost, identifier, critic and timing are the
   reference's, written per joint.

The reference trajectory moves every joint by ±20° about a configuration inside the URDF's limits that loads
the shoulder and elbow (so the joint torques stay away from the soft zero-torque region of the compliance, E9).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = ROOT / "examples"
REFERENCE_TORQUE = 5.3  # Nm: static torque of the reference spec's joint 1 at q = 0 (docs/plant.md §2)
FLOOR = 0.1
SAMPLES = 20_000

#: name → (URDF copy, description, offsets of the reference trajectory in degrees)
ARMS = {
    "ur5": ("urdf/ur5.urdf", "UR5 (6 joints) from example-robot-data's URDF; motor side scaled per joint",
            (0, -45, 45, -90, -90, 0)),
    "panda": ("urdf/panda.urdf", "Franka Panda arm (7 joints) from example-robot-data's URDF; motor side scaled "
              "per joint", (0, -30, 0, -120, 0, 90, 45)),
}


REFERENCE_INERTIA = 0.171  # kg m^2: link inertia M_11 of the reference spec's joint 1 at q = 0 (docs/plant.md §2)


def design_loads(urdf: Path, offsets_deg: tuple[float, ...]) -> tuple[np.ndarray, np.ndarray]:
    """(design torque τ_d per joint, link inertia M_ii at the reference's start q_0) by Pinocchio."""
    import pinocchio as pin

    model = pin.buildModelFromUrdf(str(urdf))
    data = model.createData()
    lo = np.maximum(model.lowerPositionLimit, -np.pi)
    hi = np.minimum(model.upperPositionLimit, np.pi)
    rng = np.random.default_rng(0)
    G = np.abs(np.array([pin.computeGeneralizedGravity(model, data, rng.uniform(lo, hi)) for _ in range(SAMPLES)]))
    tau = G.max(axis=0)
    M = pin.crba(model, data, np.radians(np.array(offsets_deg, dtype=float)))
    return np.maximum(tau, FLOOR * tau.max()), np.diag(M).copy()


def _g(x: float) -> str:
    return f"{x:.3g}"


def _list(values: list[str]) -> str:
    return "[" + ", ".join(values) + "]"


def _scaled(k: np.ndarray, base: float, unit: str) -> str:
    return _list([f'"{_g(base * ki)} {unit}"' for ki in k])


def _plain(k: np.ndarray, base: float) -> str:
    return _list([_g(base * ki) for ki in k])


def _same(n: int, value: str) -> str:
    return _list([value] * n)


def spec_text(name: str) -> str:
    urdf, description, offsets = ARMS[name]
    tau, inertia = design_loads(EXAMPLES / urdf, offsets)
    k = np.maximum(tau / REFERENCE_TORQUE, inertia / REFERENCE_INERTIA)
    n = len(k)
    amplitude = _list([f'"{20 if i % 2 == 0 else -20} deg"' for i in range(n)])
    offset = _list([f'"{o} deg"' for o in offsets])
    return f"""# mrm-codegen spec: {description}.
# Written by python tools/example_specs.py (do not edit; its docstring gives the rule). The link side is the URDF
# ({urdf}, docs/spec.md); robot.z_link and z_motor are derived from it (its joint axes at q = 0).
# Design torque per joint, max static gravity torque (floor 10 % of the largest), Nm: {_list([_g(t) for t in tau])}
# Link inertia M_ii at the reference's start, kg*m^2: {_list([_g(x) for x in inertia])}
# Scale of the reference joint module (5.3 Nm, 0.171 kg*m^2): k = {_list([_g(x) for x in k])}

[meta]
name = "{name}"
description = "{description}"
format_version = 1

[robot]
n_joints = {n}
urdf = "{urdf}"

[model]                      # the reference's Table 1 module scaled by k per joint
gear = {_same(n, "100")}
motor_inertia = {_scaled(k, 120, "g*cm^2")}
fb = {_scaled(k, 12, "mNm*s/rad")}
fc = {_scaled(k, 30, "mNm")}
fs = {_scaled(k, 40, "mNm")}
ftau = {_same(n, '"20 s^2/rad^2"')}
c_F = {_scaled(1 / k, 0.0835, "1/Nm")}
e_F10 = {_scaled(k, 1.33e4, "Nm/rad")}
c_W = {_scaled(1 / k, 89, "1/mNm")}
e_W10 = {_scaled(k, 8.3e3, "Nm/rad")}
tau_clamp = {_scaled(k, 30, "Nm")}
u_max = {_scaled(k, 1.0, "Nm")}

[bounds]
rho_fb = {_scaled(k, 30, "mNm*s/rad")}
rho_fc = {_scaled(k, 60, "mNm")}
rho_fs = {_scaled(k, 80, "mNm")}
rho_ftau = {_same(n, '"50 s^2/rad^2"')}
rho_die = {_scaled(k, 0.2, "Nm")}
rho_dic = {_scaled(k, 0.5, "Nm")}
rho_V = {_same(n, "2.3")}
rho_U = {_same(n, "2.6")}
rho_fip = {_same(n, "0.3")}

[gains]                      # the reference's, per joint
alpha_e = {_same(n, "0.5")}
alpha_iv = {_same(n, "800")}
beta_iv = {_same(n, "350")}
gamma_iv = {_same(n, "5")}
eta_iv1 = {_same(n, "0.1")}
P_v = {_same(n, "200")}
W_bar = {_same(n, "50")}
alpha_c = {_same(n, "0.85")}
alpha_a = {_same(n, "0.85")}
alpha_p = {_same(n, "0.85")}
gamma_p = {_same(n, "1.9")}

[cost]
Q = {_same(n, "5.76e-4")}
R = {_same(n, "1.0")}

[identifier]
n_hidden = 9
width = 1.0
centres = "trajectory_phases"

[critic]
n_hidden = 5
scale = "0.05 rad/s"
width = 0.005
fit_range = "0.2 rad/s"

[controller]
sample_period = "0.25 ms"
integrator = "forward_euler"
velocity_filter_hz = 400
ldot_filter_hz = 400

[interpretation]             # the reference's (docs/decisions.md)
torsion_sign = "motor_minus_link"
identifier_state = "velocity"
id_nn_input = "estimated"
id_reference_inputs = "lower_and_own"
velocity_source = "link"
ldot_source = "measured"
utility_u = "u3"
utility_p = "critic"
critic_basis = "even"
critic_init = "game"
u3_source = "critic"
u2_sgn = true
friction_sgn_smoothing = 0.0

[reference]                  # +-20 deg about a loaded configuration inside the URDF's limits
kind = "sine"
amplitude = {amplitude}
period = "40 s"
offset = {offset}
duration = "80 s"

[plant]
level = "P0"
dt = "50 us"

[plant.links]                # the URDF gives the links; gravity (0, 0, -g) in its base frame
gravity = 9.81
misalignment = "0.01 rad"

[plant.friction]             # the reference's true/estimate ratios, scaled by k
fb = {_scaled(k, 15, "mNm*s/rad")}
fc = {_scaled(k, 40, "mNm")}
fs = {_scaled(k, 55, "mNm")}
ftau = {_same(n, "30")}
position_amplitude = {_scaled(k, 5, "mNm")}
smoothing = "5e-3 rad/s"

[plant.compliance]
c_F = {_scaled(1 / k, 0.0835, "1/Nm")}
e_F10 = {_scaled(k, 1.33e4, "Nm/rad")}
c_W = {_scaled(1 / k, 89, "1/mNm")}
e_W10 = {_scaled(k, 8.3e3, "Nm/rad")}
damping_ratio = 0.1

[plant.collisions]
mode = "A"
amplitude = ["0.2 Nm", "0.5 Nm"]
duration = ["20 ms", "80 ms"]
gap = ["3 s", "7 s"]
start = "2 s"
shape = "half_sine"
seed = 1

[plant.sensors]
link_bits = 19
motor_lines = 500
quadrature = 4
torque_noise = 0.0
"""


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--check", action="store_true", help="exit 1 if an example spec is stale")
    args = ap.parse_args(argv)
    stale = []
    for name in ARMS:
        target = EXAMPLES / f"{name}.toml"
        text = spec_text(name)
        if args.check:
            if not target.exists() or target.read_text(encoding="utf-8") != text:
                stale.append(target.name)
        else:
            target.write_text(text, encoding="utf-8")
            print(f"wrote {target.relative_to(ROOT)}")
    if stale:
        print("stale: " + ", ".join(stale) + " (run python tools/example_specs.py)", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
