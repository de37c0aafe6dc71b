"""Read a URDF file into the serial chain of moving bodies the plant is built from (``robot.urdf``, docs/spec.md).

The file is parsed by yourdfpy (an existing URDF parser; Pinocchio's own parser is the independent check in the
tests, so it must not be the one used here). From the parsed links and joints, the chain is walked from the root
link along the joints:

- a fixed joint merges its child link into the body it hangs from: placements compose, and the inertias combine by
  the parallel-axis theorem (mass, first moment and rotational inertia about the body's frame origin add);
- a revolute or continuous joint starts a new moving body: frame i is the joint's frame (its placement in frame
  i − 1 is the joint ``origin`` composed with the fixed placements since the previous moving joint), its axis the
  joint ``axis`` normalised, and the body is the child link with every link fixed to it;
- anything else (prismatic, floating, planar joints, a mimic joint, a link with two moving children, a moving body
  with no mass or a rotational inertia that is not positive definite, a chain of other than ``robot.n_joints``
  moving joints) is refused with one :class:`~mrm_codegen.errors.SpecError` naming the element.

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
    root: str  #: name of the root link (the base frame)
    bodies: tuple[UrdfBody, ...]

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


class _Fail(Exception):
    """A defect of the URDF: the element it is about and what was expected."""

    def __init__(self, element: str, expected: str) -> None:
        super().__init__(element, expected)
        self.element, self.expected = element, expected


def read_urdf(path: str | Path, n: int, given: str, source: str) -> UrdfChain:
    """The chain of the URDF at ``path`` (``given``: as the spec wrote it); ``n`` the spec's ``robot.n_joints``,
    ``source`` the spec file errors name. Every defect is one SpecError on ``robot.urdf``."""
    p = Path(path)
    try:
        raw = _read(p)
        chain = _chain(_parse(raw), n)
    except _Fail as exc:
        where = given if not exc.element else f"{given}, {exc.element}"
        raise SpecError("robot.urdf", _Shown(where), exc.expected, source=source) from None
    root, bodies = chain
    return UrdfChain(given=given, path=str(p.resolve()), sha256=hashlib.sha256(raw).hexdigest(), root=root,
                     bodies=tuple(bodies))


def _read(p: Path) -> bytes:
    # the kind of file first: reading a FIFO blocks, a device may never end (as the spec file itself)
    try:
        if p.is_dir():
            raise _Fail("", "a URDF file, not a directory")
        if not p.exists():
            raise _Fail("", "an existing URDF file (no such file; a relative path is relative to the spec file)")
        if not p.is_file():
            raise _Fail("", "a regular URDF file (not a device, FIFO or socket)")
        if p.stat().st_size > MAX_URDF_BYTES:
            raise _Fail("", f"a URDF file of at most {MAX_URDF_BYTES} bytes")
        return p.read_bytes()
    except OSError as exc:
        raise _Fail("", f"a readable URDF file ({exc.strerror or exc})") from None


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
        raise _Fail("", f"a URDF file yourdfpy can read ({_one_line(first)})") from None
    finally:
        log.removeHandler(handler)
        log.propagate = propagate
    if handler.messages:
        raise _Fail("", f"well-formed URDF XML ({_one_line(handler.messages[0])})")
    return urdf.robot


def _one_line(text: str, limit: int = 160) -> str:
    text = " ".join(str(text).split())
    return text if len(text) <= limit else text[: limit - 3] + "..."


def _finite(values: Any, element: str, what: str) -> np.ndarray:
    try:
        a = np.asarray(values, dtype=float)
    except (TypeError, ValueError):
        raise _Fail(element, f"numbers in {what}") from None
    if not np.all(np.isfinite(a)):
        raise _Fail(element, f"finite numbers in {what}")
    return a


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
        m = float(_finite(inertial.mass, element, "<mass>"))
        if m < 0:
            raise _Fail(element, "a mass >= 0 (<mass value>)")
        I_link = _finite(inertial.inertia if inertial.inertia is not None else np.zeros((3, 3)), element, "<inertia>")
        origin = _finite(inertial.origin if inertial.origin is not None else np.eye(4), element, "<inertial><origin>")
        eig = np.linalg.eigvalsh((I_link + I_link.T) / 2)
        if eig[0] < -1e-12 * max(abs(eig[-1]), 1e-300):  # a massless link may have a zero inertia, never a negative
            shown = ", ".join(f"{e:.3g}" for e in eig)
            raise _Fail(element, f"a positive semi-definite <inertia> (eigenvalues {shown} kg*m^2)")
        X = T @ origin
        R, c = X[:3, :3], X[:3, 3]
        self.mass += m
        self.first += m * c
        self.J += R @ I_link @ R.T + m * (c @ c * np.eye(3) - np.outer(c, c))  # parallel axis: about the origin

    def freeze(self) -> UrdfBody:
        element = f'link "{self.links[0]}" (moved by joint "{self.joint}"' + (
            f", with {', '.join(self.links[1:])} fixed to it)" if len(self.links) > 1 else ")")
        if not self.mass > 0:
            raise _Fail(element, "a moving body of positive mass (its <inertial><mass> and those fixed to it)")
        c = self.first / self.mass
        I_c = self.J - self.mass * (c @ c * np.eye(3) - np.outer(c, c))
        I_c = (I_c + I_c.T) / 2
        eig = np.linalg.eigvalsh(I_c)
        if not (eig[0] > MIN_EIGEN_RATIO * eig[-1] and eig[-1] > 0):
            raise _Fail(element, f"a positive definite rotational inertia about the centre of mass (eigenvalues "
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
    lo, hi = (float(x) for x in _finite([lim.lower, lim.upper], element, "<limit lower upper>"))
    if not lo <= hi:
        raise _Fail(element, f"<limit lower upper> with lower <= upper (got {lo:g} > {hi:g})")
    return (lo, hi)


class _Base:
    """The root link and the links fixed to it: no body of the plant, but it holds the first moving joint."""

    def __init__(self) -> None:
        self.moving_child: str | None = None


def _vec(v: np.ndarray) -> Vec3:
    return (float(v[0]), float(v[1]), float(v[2]))


def _mat(A: np.ndarray) -> Mat3:
    return (_vec(A[0]), _vec(A[1]), _vec(A[2]))


def _chain(robot: Any, n: int) -> tuple[str, list[UrdfBody]]:
    links = {link.name: link for link in robot.links}
    children: dict[str, list[Any]] = {}
    parent_of: dict[str, str] = {}
    for j in robot.joints:
        element = f'joint "{j.name}"'
        for role, name in (("parent", j.parent), ("child", j.child)):
            if name not in links:
                raise _Fail(element, f"a <{role} link> that names a <link> of the file (got {name!r})")
        if j.child in parent_of:
            raise _Fail(f'link "{j.child}"', f"one parent joint (joints \"{parent_of[j.child]}\" and \"{j.name}\"): "
                        "a tree")
        parent_of[j.child] = j.name
        children.setdefault(j.parent, []).append(j)
    roots = [name for name in links if name not in parent_of]
    if len(roots) != 1:
        raise _Fail("", "one root link, the base (found " + (", ".join(roots) if roots else "none: a cycle") + ")")
    root = roots[0]
    bodies: list[_Body] = []
    base = _Base()
    stack: list[tuple[str, np.ndarray, _Body | None]] = [(root, np.eye(4), None)]
    seen = {root}
    while stack:  # depth first; the bodies come in chain order because each one has a single moving child
        name, T, body = stack.pop()
        if body is not None:
            body.add(links[name], T)
        for j in children.get(name, []):
            element = f'joint "{j.name}"'
            origin = _finite(j.origin if j.origin is not None else np.eye(4), element, "<origin>")
            if j.child in seen:
                raise _Fail(element, "a tree (its child link is reached twice)")
            seen.add(j.child)
            if j.type == "fixed":
                stack.append((j.child, T @ origin, body))
                continue
            if j.type not in MOVING:
                raise _Fail(element, f"a revolute, continuous or fixed joint (got type {j.type!r}; the arm's joint "
                            "modules are revolute)")
            if j.mimic is not None:
                raise _Fail(element, "an independent joint (a <mimic> joint is driven by another; every joint here "
                            "has its own motor)")
            axis = _finite(j.axis if j.axis is not None else (1.0, 0.0, 0.0), element, "<axis xyz>")
            norm = float(np.linalg.norm(axis)) if axis.shape == (3,) else 0.0
            if not norm > 0:
                raise _Fail(element, "a nonzero 3-vector <axis xyz>")
            holder: _Body | _Base = body if body is not None else base
            if holder.moving_child is not None:
                where = f'link "{name}"' + ("" if body is None or name == body.links[0] else
                                            f' (fixed to the body of joint "{body.joint}")')
                raise _Fail(where, f"a serial chain: one moving joint after each body (found \"{holder.moving_child}\" "
                            f"and \"{j.name}\")")
            holder.moving_child = j.name
            new = _Body(j.name, j.child, T @ origin, axis / norm, _limits(j, element))
            bodies.append(new)
            stack.append((j.child, np.eye(4), new))
    if len(bodies) != n:
        names = ", ".join(b.joint for b in bodies) or "none"
        raise _Fail("", f"robot.n_joints = {n} revolute joints (the file has {len(bodies)}: {names})")
    return root, [b.freeze() for b in bodies]
