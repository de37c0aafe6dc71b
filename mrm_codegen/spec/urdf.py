"""Read a URDF file into the serial chain of moving bodies the plant is built from (``robot.urdf``, docs/spec.md).

The file is parsed by yourdfpy (an existing URDF parser; Pinocchio's own parser is the independent check in the
tests, so it must not be the one used here). From the parsed links and joints, the chain is walked from the root
link (or ``robot.base_link``) along the joints; ``robot.tip_link`` picks the path to one link, and a joint of
``robot.locked`` is read as a fixed joint at its given position:

- a fixed joint merges its child link into the body it hangs from: placements compose, and the inertias combine by
  the parallel-axis theorem (mass, first moment and rotational inertia about the body's frame origin add);
- a revolute or continuous joint starts a new moving body: frame i is the joint's frame (its placement in frame
  i − 1 is the joint ``origin`` composed with the fixed placements since the previous moving joint), its axis the
  joint ``axis`` normalised, and the body is the child link with every link fixed to it;
- a locked joint (``robot.locked = {name = position}``, any revolute, continuous or prismatic joint, a mimic one
  too) is a fixed joint whose placement is its ``origin`` composed with its motion at that position: what its
  child carries merges into the body it hangs from, as for a fixed joint;
- with ``robot.tip_link``, the moving joints of the path from the base link to the tip are the chain; a moving
  joint off that path that hangs from the base (the base link, the links fixed to it, another arm of a dual-arm
  robot, the legs of a humanoid) is not part of the arm and is ignored with everything after it, and so is
  whatever is not below the base link; a moving joint off the path that hangs from a moving body of the chain
  (a gripper) is refused unless locked, because it would move mass the plant carries rigidly;
- anything else (prismatic, floating, planar joints on the chain, a mimic joint, a link with two moving children
  without ``robot.tip_link``, a moving body with no mass or a rotational inertia that is not positive definite, a
  chain of other than ``robot.n_joints`` moving joints, a base or tip link or locked joint the file does not
  have) is refused with one :class:`~mrm_codegen.errors.SpecError` naming the element.

The base frame is the base link's. Gravity is (0, 0, −g) in the root link's frame (URDF's convention, z up);
the joints between the root and the base link stand at their ``robot.locked`` position, 0 when not locked,
and :attr:`UrdfChain.up` is the root's z axis seen from the base frame.

Conventions are those of :mod:`mrm_codegen.spec.arm` (and Pinocchio's); the numbers of one body are in its own
joint frame. The result, :class:`UrdfChain`, holds no spec value (no misalignment, no gravity): ``spec/arm.py``
turns it into an :class:`~mrm_codegen.spec.arm.ArmGeometry`.
"""

from __future__ import annotations

import hashlib
import io
import logging
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from mrm_codegen.errors import SpecError
from mrm_codegen.spec.urdf_select import (
    Defect,
    Selection,
    finite,
    joint_motion,
    listing,
    locked_positions,
    toml_key,
    unit_axis,
)

Vec3 = tuple[float, float, float]
Mat3 = tuple[Vec3, Vec3, Vec3]

#: URDF files of real arms are 10–100 KB (without meshes); the cap keeps a wrong path from being parsed.
MAX_URDF_BYTES = 16 << 20
MOVING = ("revolute", "continuous")
#: Cholesky of the body's rotational inertia must succeed, and its smallest eigenvalue must exceed this fraction of
#: the largest: a rank-deficient inertia (a point mass, a rod) typed with 7 digits comes out at ~1e-16 relative,
#: which makes M(q) singular in float64 (the plant divides by it); every real link is far above 1e-9.
MIN_EIGEN_RATIO = 1e-9


@dataclass(frozen=True)
class UrdfBody:
    """One moving joint and the rigid body it moves (its child link and every link fixed to it)."""

    joint: str  #: name of the URDF joint
    links: tuple[str, ...]  #: the child link, then the links merged into it by fixed joints
    rotation: Mat3  #: placement rotation of the joint frame in the previous moving frame (q = 0), row-major
    translation: Vec3  #: origin of the joint frame in the previous moving frame, m
    axis: Vec3  #: joint axis, unit, in the joint frame
    mass: float  #: kg
    com: Vec3  #: centre of mass in the joint frame, m
    inertia: Mat3  #: rotational inertia about the centre of mass, in the joint frame, kg·m²
    limits: tuple[float, float] | None = None  #: the joint's <limit lower upper>, rad (None: continuous)


@dataclass(frozen=True)
class UrdfChain:
    """The serial chain of a URDF file: its moving bodies from the root outward, and the file's identity."""

    given: str  #: the path as the spec wrote it (reports show this)
    path: str  #: the resolved absolute path that was read
    sha256: str  #: of the bytes parsed, recorded by the manifest so a changed URDF changes the output
    root: str  #: name of the base link (the base frame): ``robot.base_link``, or the file's root link
    bodies: tuple[UrdfBody, ...]
    #: the root link's z axis (URDF's up) in the base frame, unit: gravity is −g times it
    up: Vec3 = (0.0, 0.0, 1.0)
    #: ``robot.locked`` as read: (joint name, position in rad or m, SI), in the spec's order
    locked: tuple[tuple[str, float], ...] = ()

    @property
    def n(self) -> int:
        return len(self.bodies)

    def record(self) -> dict[str, str]:
        """What reports record of the file (``manifest.json``'s ``spec.urdf``): the path as given, its sha256."""
        return {"file": self.given, "sha256": self.sha256}

    def axes_at_zero(self) -> tuple[Vec3, ...]:
        """Each joint axis at q = 0 in the base frame: what ``robot.z_link`` means for a URDF arm."""
        R = np.eye(3)
        out = []
        for b in self.bodies:
            R = R @ np.array(b.rotation)
            z = R @ np.array(b.axis)
            out.append(_vec(z / np.linalg.norm(z)))
        return tuple(out)


class _Shown:
    """A value shown as its text in the one-line message (the URDF path and element, unquoted)."""

    def __init__(self, text: str) -> None:
        self.text = text

    def __repr__(self) -> str:
        return self.text


def read_urdf(path: str | Path, n: int, given: str, source: str, select: Selection | None = None) -> UrdfChain:
    """The chain of the URDF at ``path`` (``given``: as the spec wrote it); ``n`` the spec's ``robot.n_joints``,
    ``source`` the spec file errors name, ``select`` the base, tip and locked joints. Every defect of the file is
    one SpecError on ``robot.urdf``; a name the file does not have, on the field that gives it."""
    p = Path(path)
    select = select or Selection()
    try:
        raw = _read(p)
        base, bodies, up, locked = _chain(_parse(raw), n, select, given)
    except Defect as exc:
        if exc.field:
            raise SpecError(exc.field, exc.value, exc.expected, source=source) from None
        where = given if not exc.element else f"{given}, {exc.element}"
        raise SpecError("robot.urdf", _Shown(where), exc.expected, source=source) from None
    return UrdfChain(given=given, path=str(p.resolve()), sha256=hashlib.sha256(raw).hexdigest(), root=base,
                     bodies=tuple(bodies), up=up, locked=locked)


def _read(p: Path) -> bytes:
    # the kind of file first: reading a FIFO blocks, a device may never end (as the spec file itself)
    try:
        if p.is_dir():
            raise Defect("", "a URDF file, not a directory")
        if not p.exists():
            raise Defect("", "an existing URDF file (no such file; a relative path is relative to the spec file)")
        if not p.is_file():
            raise Defect("", "a regular URDF file (not a device, FIFO or socket)")
        if p.stat().st_size > MAX_URDF_BYTES:
            raise Defect("", f"a URDF file of at most {MAX_URDF_BYTES} bytes")
        return p.read_bytes()
    except OSError as exc:
        raise Defect("", f"a readable URDF file ({exc.strerror or exc})") from None


class _Collect(logging.Handler):
    def __init__(self) -> None:
        super().__init__(logging.ERROR)
        self.messages: list[str] = []

    def emit(self, record: logging.LogRecord) -> None:
        self.messages.append(record.getMessage())


def _parse(raw: bytes) -> Any:
    """yourdfpy's Robot of the file: no meshes loaded, no scene built. yourdfpy falls back to lxml's recovering
    parser on malformed XML and logs the error; a logged error is a defect here (never a silently repaired file),
    and the log must not reach the terminal (the contract is one line)."""
    import yourdfpy

    log = logging.getLogger("yourdfpy")
    handler, propagate = _Collect(), log.propagate
    log.addHandler(handler)
    log.propagate = False
    try:
        urdf = yourdfpy.URDF.load(io.BytesIO(raw), build_scene_graph=False, build_collision_scene_graph=False,
                                  load_meshes=False, load_collision_meshes=False)
    except Exception as exc:  # noqa: BLE001 - any parser failure of the user's file is one line, not a traceback
        first = (handler.messages or [f"{type(exc).__name__}: {exc}"])[0]
        raise Defect("", f"a URDF file yourdfpy can read ({_one_line(first)})") from None
    finally:
        log.removeHandler(handler)
        log.propagate = propagate
    if handler.messages:
        raise Defect("", f"well-formed URDF XML ({_one_line(handler.messages[0])})")
    return urdf.robot


def _one_line(text: str, limit: int = 160) -> str:
    text = " ".join(str(text).split())
    return text if len(text) <= limit else text[: limit - 3] + "..."


class _Body:
    """A moving body while its links are merged: mass, first moment and rotational inertia about its frame."""

    def __init__(self, joint: str, link: str, placement: np.ndarray, axis: np.ndarray,
                 limits: tuple[float, float] | None) -> None:
        self.joint, self.links, self.placement, self.axis, self.limits = joint, [link], placement, axis, limits
        self.mass, self.first, self.J = 0.0, np.zeros(3), np.zeros((3, 3))
        self.moving_child: str | None = None  # the moving joint hanging from this body (a serial chain: one)

    def add(self, link: Any, T: np.ndarray) -> None:
        """Link ``link`` whose frame is at T (4×4) in this body's frame: its inertial moved here."""
        inertial = link.inertial
        if inertial is None or inertial.mass is None:
            return
        element = f'link "{link.name}"'
        m = float(finite(inertial.mass, element, "<mass>"))
        if m < 0:
            raise Defect(element, "a mass >= 0 (<mass value>)")
        I_link = finite(inertial.inertia if inertial.inertia is not None else np.zeros((3, 3)), element, "<inertia>")
        origin = finite(inertial.origin if inertial.origin is not None else np.eye(4), element, "<inertial><origin>")
        eig = np.linalg.eigvalsh((I_link + I_link.T) / 2)
        if eig[0] < -1e-12 * max(abs(eig[-1]), 1e-300):  # a massless link may have a zero inertia, never a negative
            shown = ", ".join(f"{e:.3g}" for e in eig)
            raise Defect(element, f"a positive semi-definite <inertia> (eigenvalues {shown} kg*m^2)")
        X = T @ origin
        R, c = X[:3, :3], X[:3, 3]
        self.mass += m
        self.first += m * c
        self.J += R @ I_link @ R.T + m * (c @ c * np.eye(3) - np.outer(c, c))  # parallel axis: about the origin

    def freeze(self) -> UrdfBody:
        element = f'link "{self.links[0]}" (moved by joint "{self.joint}"' + (
            f", with {', '.join(self.links[1:])} fixed to it)" if len(self.links) > 1 else ")")
        if not self.mass > 0:
            raise Defect(element, "a moving body of positive mass (its <inertial><mass> and those fixed to it)")
        c = self.first / self.mass
        I_c = self.J - self.mass * (c @ c * np.eye(3) - np.outer(c, c))
        I_c = (I_c + I_c.T) / 2
        eig = np.linalg.eigvalsh(I_c)
        if not (eig[0] > MIN_EIGEN_RATIO * eig[-1] and eig[-1] > 0):
            raise Defect(element, f"a positive definite rotational inertia about the centre of mass (eigenvalues "
                        f"{', '.join(f'{e:.3g}' for e in eig)} kg*m^2)")
        R, p = self.placement[:3, :3], self.placement[:3, 3]
        return UrdfBody(self.joint, tuple(self.links), _mat(R), _vec(p), _vec(self.axis), float(self.mass), _vec(c),
                        _mat(I_c), self.limits)


def _limits(j: Any, element: str) -> tuple[float, float] | None:
    """A revolute joint's position limits (URDF requires them; a file without them is read as unlimited, as
    Pinocchio reads it); a continuous joint has none."""
    lim = j.limit
    if j.type == "continuous" or lim is None or lim.lower is None or lim.upper is None:
        return None
    lo, hi = (float(x) for x in finite([lim.lower, lim.upper], element, "<limit lower upper>"))
    if not lo <= hi:
        raise Defect(element, f"<limit lower upper> with lower <= upper (got {lo:g} > {hi:g})")
    return (lo, hi)


class _Base:
    """The root link and the links fixed to it: no body of the plant, but it holds the first moving joint."""

    def __init__(self) -> None:
        self.moving_child: str | None = None


def _vec(v: np.ndarray) -> Vec3:
    return (float(v[0]), float(v[1]), float(v[2]))


def _mat(A: np.ndarray) -> Mat3:
    return (_vec(A[0]), _vec(A[1]), _vec(A[2]))


def _chain(robot: Any, n: int, select: Selection, given: str) -> tuple[str, list[UrdfBody], Vec3,
                                                                        tuple[tuple[str, float], ...]]:
    links = {link.name: link for link in robot.links}
    joints = {j.name: j for j in robot.joints}
    children: dict[str, list[Any]] = {}
    parent_of: dict[str, str] = {}
    for j in robot.joints:
        element = f'joint "{j.name}"'
        for role, name in (("parent", j.parent), ("child", j.child)):
            if name not in links:
                raise Defect(element, f"a <{role} link> that names a <link> of the file (got {name!r})")
        if j.child in parent_of:
            raise Defect(f'link "{j.child}"', f"one parent joint (joints \"{parent_of[j.child]}\" and \"{j.name}\"): "
                        "a tree")
        parent_of[j.child] = j.name
        children.setdefault(j.parent, []).append(j)
    roots = [name for name in links if name not in parent_of]
    if len(roots) != 1:
        raise Defect("", "one root link, the base (found " + (", ".join(roots) if roots else "none: a cycle") + ")")
    root = roots[0]
    base = select.base_link or root
    for field, name in (("robot.base_link", base), ("robot.tip_link", select.tip_link)):
        if name and name not in links:
            raise Defect("", f"a link of {given} ({listing(name, list(links), 'links')})", field, name)
    locked = locked_positions(select, joints, given)
    # the base link's pose in the root frame, every joint between them at its locked position (0 if not locked)
    T_base, link = np.eye(4), base
    while link != root:
        j = joints[parent_of[link]]
        origin = finite(j.origin if j.origin is not None else np.eye(4), f'joint "{j.name}"', "<origin>")
        T_base = origin @ (joint_motion(j, locked[j.name]) if j.name in locked else np.eye(4)) @ T_base
        link = j.parent
    up = (0.0, 0.0, 1.0) if base == root else _vec(T_base[:3, :3].T @ np.array([0.0, 0.0, 1.0]))
    path: set[str] | None = None
    if select.tip_link:
        path, link = set(), select.tip_link
        while link != base:
            if link == root:
                raise Defect("", f"a link below robot.base_link {base!r} in {given} (the path up from "
                            f"{select.tip_link!r} reaches the root link {root!r} without passing it)",
                            "robot.tip_link", select.tip_link)
            path.add(parent_of[link])
            link = joints[parent_of[link]].parent
    bodies: list[_Body] = []
    holder_of_base = _Base()
    stack: list[tuple[str, np.ndarray, _Body | None]] = [(base, np.eye(4), None)]
    seen = {base}
    while stack:  # depth first; the bodies come in chain order because each one has a single moving child
        name, T, body = stack.pop()
        if body is not None:
            body.add(links[name], T)
        for j in children.get(name, []):
            element = f'joint "{j.name}"'
            origin = finite(j.origin if j.origin is not None else np.eye(4), element, "<origin>")
            if j.child in seen:
                raise Defect(element, "a tree (its child link is reached twice)")
            seen.add(j.child)
            if j.name in locked:  # a fixed joint at the locked position
                stack.append((j.child, T @ origin @ joint_motion(j, locked[j.name]), body))
                continue
            if j.type == "fixed":
                stack.append((j.child, T @ origin, body))
                continue
            if path is not None and j.name not in path:
                if body is None:
                    continue  # hangs from the base, which does not move: not part of the arm
                raise Defect(element, f"robot.locked to hold it (it is off the chain from {base!r} to "
                            f"{select.tip_link!r} and hangs from the body of joint \"{body.joint}\", whose mass "
                            f"the plant carries rigidly: robot.locked = {{{toml_key(j.name)} = <position>}})")
            if j.type not in MOVING:
                raise Defect(element, f"a revolute, continuous or fixed joint (got type {j.type!r}; the arm's joint "
                            "modules are revolute: robot.locked fixes it at a position)")
            if j.mimic is not None:
                raise Defect(element, "an independent joint (a <mimic> joint is driven by another; every joint here "
                            "has its own motor: robot.locked fixes it at a position)")
            axis = unit_axis(j, element)
            holder: _Body | _Base = body if body is not None else holder_of_base
            if holder.moving_child is not None:
                where = f'link "{name}"' + ("" if body is None or name == body.links[0] else
                                            f' (fixed to the body of joint "{body.joint}")')
                raise Defect(where, "a serial chain: one moving joint after each body (found "
                             f"\"{holder.moving_child}\" and \"{j.name}\"; robot.tip_link picks one path)")
            holder.moving_child = j.name
            new = _Body(j.name, j.child, T @ origin, axis, _limits(j, element))
            bodies.append(new)
            stack.append((j.child, np.eye(4), new))
    if len(bodies) != n:
        names = ", ".join(b.joint for b in bodies) or "none"
        where = "the file has" if not (select.base_link or select.tip_link) else \
            f"the chain from {base!r} to {select.tip_link or 'its end'!r} has"
        raise Defect("", f"robot.n_joints = {n} revolute joints ({where} {len(bodies)}: {names}; "
                    "robot.locked = {name = position} fixes a joint, robot.tip_link ends the chain)")
    return base, [b.freeze() for b in bodies], up, tuple(locked.items())
