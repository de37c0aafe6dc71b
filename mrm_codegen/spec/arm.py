"""The arm's geometry as numbers: what the simulated plant's link side is built from (docs/plant.md §9).

One :class:`ArmGeometry` per spec, whatever its source (the planar ``[plant.links]`` tables or a URDF file,
issue 12). Conventions are those of :mod:`mrm_codegen.plant.spatial` (and Pinocchio's): frame i is the frame
of joint i; its pose in frame i − 1 (frame 0 the base) is the joint placement (``rotation``, ``translation``)
followed by the joint rotation about the unit ``axis`` (in frame i). Link i is rigid in frame i: ``mass``,
centre of mass ``com`` and rotational inertia ``inertia`` about the centre of mass, both in frame i. The rotor
of joint i sits on link i − 1 and turns about ``motor_axis`` (unit, in frame i − 1): the true motor axis z_mi
of (17), misaligned from the joint axis by ``plant.links.misalignment``. SI units throughout.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from mrm_codegen.errors import SpecError
from mrm_codegen.spec import axes
from mrm_codegen.spec.schema import Spec
from mrm_codegen.spec.urdf import UrdfChain, read_urdf

Vec3 = tuple[float, float, float]
Mat3 = tuple[Vec3, Vec3, Vec3]


@dataclass(frozen=True)
class LinkFrame:
    """One joint and the link it moves."""

    rotation: Mat3  #: joint placement rotation R_i⁰ (frame i at q_i = 0 in frame i − 1), row-major
    translation: Vec3  #: origin of frame i in frame i − 1, m
    axis: Vec3  #: joint axis a_i, unit, in frame i
    mass: float  #: link mass, kg
    com: Vec3  #: centre of mass in frame i, m
    inertia: Mat3  #: rotational inertia about the centre of mass in frame i, kg·m², symmetric positive definite
    motor_axis: Vec3  #: true rotor axis z_mi of (17), unit, in frame i − 1


@dataclass(frozen=True)
class ArmGeometry:
    links: tuple[LinkFrame, ...]
    gravity: Vec3  #: gravity acceleration in the base frame, m/s², e.g. (0, 0, −9.81)
    source: str  #: where it came from, for reports: "plant.links (planar)" or the URDF path as given in the spec

    @property
    def n(self) -> int:
        return len(self.links)


def require_planar(spec: Spec, source: str = "spec built in code") -> None:
    """Without a URDF the arm is the ``[plant.links]`` tables, which describe a planar arm: every link axis
    parallel (or antiparallel) to ``robot.z_link[0]``. One rule for the loader (every command) and
    :func:`planar_geometry` (specs built in code)."""
    i = axes.first_non_parallel(spec.robot.z_link)
    if i is not None:
        raise SpecError(f"robot.z_link[{i}]", list(spec.robot.z_link[i]),
                        "a direction parallel to robot.z_link[0]: a non-planar arm needs robot.urdf (the "
                        "[plant.links] tables describe a planar arm, docs/plant.md §2)", source=source)


def _perpendicular(z: np.ndarray) -> np.ndarray:
    """The link direction u of a planar arm about z: horizontal, with z × u pointing up, so that a positive
    joint angle lifts the link and q is measured from the horizontal (docs/plant.md §2). For a vertical z
    (a horizontal arm, G = 0) every perpendicular is horizontal; take the one nearest a base axis."""
    up = np.array([0.0, 0.0, 1.0])
    u = np.cross(up, z)
    if np.linalg.norm(u) < 1e-12:
        u = np.cross(z, np.eye(3)[int(np.argmin(np.abs(z)))])
    return u / np.linalg.norm(u)


def misaligned(z: Sequence[float], angle: float) -> Vec3:
    """z (unit) rotated by ``angle`` about a fixed axis perpendicular to it: the true rotor axis z_mi of (17),
    so that z_mi · z_li = cos(angle) (docs/plant.md §2: D = cos ε)."""
    zv = np.asarray(z, dtype=float)
    e = np.eye(3)[int(np.argmin(np.abs(zv)))]
    k = np.cross(zv, e)
    k = k / np.linalg.norm(k)
    out = zv * math.cos(angle) + np.cross(k, zv) * math.sin(angle) + k * np.dot(k, zv) * (1 - math.cos(angle))
    return (float(out[0]), float(out[1]), float(out[2]))


def planar_geometry(spec: Spec, source: str = "spec built in code") -> ArmGeometry:
    """The planar arm of the ``[plant.links]`` tables and ``robot.z_link`` as an :class:`ArmGeometry`.

    Every frame is parallel to the base frame at q = 0 (placement rotation I), joint i turns about its own
    ``robot.z_link[i]`` (antiparallel axes turn the other way), and links lie along u ⟂ z (see
    :func:`_perpendicular`): joint i + 1 at l_i u, the centre of mass at l_ci u. Gravity is (0, 0, −g), so the
    planar plant's in-plane gravity g·|z × e_z| of docs/plant.md §2 follows from the geometry.

    Link inertia: I_i times the identity. Its axial component zᵀ I z is the I_i of the tables; the transverse
    part cannot matter for a planar arm, because every angular velocity and acceleration is parallel to z, so it
    enters neither the kinetic energy ½ I_i φ̇² nor the joint torques (ω × Iω = 0 here, and the moments it would
    add are perpendicular to every joint axis, carried by the bearings). The identity keeps it positive definite.
    """
    require_planar(spec, source)
    L = spec.plant.links
    zl = [np.array(axes.unit_axis(z)) for z in spec.robot.z_link]
    u = _perpendicular(zl[0])
    eye: Mat3 = ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0))

    def vec(v: np.ndarray) -> Vec3:
        return (float(v[0]), float(v[1]), float(v[2]))
    links = []
    for i in range(spec.n):
        inertia: Mat3 = tuple(tuple(L.inertia[i] * e for e in row) for row in eye)  # type: ignore[assignment]
        links.append(LinkFrame(
            rotation=eye, translation=vec(L.length[i - 1] * u) if i else (0.0, 0.0, 0.0), axis=vec(zl[i]),
            mass=L.mass[i], com=vec(L.com[i] * u), inertia=inertia,
            motor_axis=misaligned(axes.unit_axis(spec.robot.z_motor[i]), L.misalignment)))
    return ArmGeometry(tuple(links), (0.0, 0.0, -L.gravity), "plant.links (planar)")


def urdf_geometry(chain: UrdfChain, misalignment: float, gravity: float) -> ArmGeometry:
    """The ArmGeometry of a URDF chain: the rotor of joint i turns about the joint axis seen from the parent
    frame, R_i⁰ a_i, misaligned by ``misalignment`` (:func:`misaligned`); gravity (0, 0, −g) in the root link's
    frame, URDF's convention (z up), seen from the base frame: −g times the chain's ``up`` (the root's z axis in
    the base link's frame; (0, 0, 1) when the base is the root)."""
    links = []
    for b in chain.bodies:
        nominal = np.array(b.rotation) @ np.array(b.axis)
        links.append(LinkFrame(rotation=b.rotation, translation=b.translation, axis=b.axis, mass=b.mass, com=b.com,
                               inertia=b.inertia, motor_axis=misaligned(nominal, misalignment)))
    g = float(gravity)
    down = tuple(-g * u + 0.0 for u in chain.up)  # + 0.0: a zero component is +0.0, as (0, 0, -g) writes it
    return ArmGeometry(tuple(links), (down[0], down[1], down[2]), chain.given)


def load_urdf(path: str | Path, n: int, misalignment: float, source: str, gravity: float = 9.81,
              spec_source: str | None = None) -> ArmGeometry:
    """The ArmGeometry of the URDF file at ``path`` (``source``: the path as the spec gives it), checked to have
    ``n`` revolute joints; a defect is one SpecError on ``robot.urdf`` naming ``spec_source`` (default
    ``source``), see :mod:`mrm_codegen.spec.urdf`."""
    return urdf_geometry(read_urdf(path, n, source, spec_source or source), misalignment, gravity)


def arm_geometry(spec: Spec, source: str = "spec built in code") -> ArmGeometry:
    """The spec's arm as numbers. A URDF spec: the chain the loader read from ``robot.urdf`` with the spec's
    ``plant.links.misalignment`` and ``gravity``, applied here so that a spec varied in code (sweep, tune) gets
    its own values. Otherwise the planar ``[plant.links]`` tables (:func:`planar_geometry`)."""
    if spec.urdf_chain is not None:
        L = spec.plant.links
        return urdf_geometry(spec.urdf_chain, L.misalignment, L.gravity)
    if spec.robot.urdf:  # set in code (dataclasses.replace): only the loader reads the file
        raise ValueError(f"{source}: robot.urdf = {spec.robot.urdf!r} without its chain: load the spec through "
                         "mrm_codegen.validation.load_valid_spec (or parse_valid_spec), which reads the URDF")
    return planar_geometry(spec, source)
