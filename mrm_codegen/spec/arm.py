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

from dataclasses import dataclass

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
