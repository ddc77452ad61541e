"""URDF out (from a HexapodGeometry) and in (discovering six 3-revolute-joint legs)."""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

from hexplan.errors import URDFError
from hexplan.model.geometry import LEG_NAMES, HexapodGeometry, LegGeometry

__all__ = ["LegChain", "discover_legs", "read_urdf_text", "write_urdf"]

BASE_LINK = "base_link"
_FOOT_WORDS = ("foot", "toe", "tip", "end")


def _f(x: float) -> str:
    return repr(float(x))  # shortest text that reads back to the same double


def _inertial(mass: float, length: float, radius: float) -> str:
    """A solid cylinder along x from 0 to ``length`` [m], mass [kg]."""
    ixx = 0.5 * mass * radius**2
    iyy = mass * (3.0 * radius**2 + length**2) / 12.0
    return (
        f'    <inertial><origin xyz="{_f(length / 2)} 0 0" rpy="0 0 0"/>'
        f'<mass value="{_f(mass)}"/>'
        f'<inertia ixx="{_f(ixx)}" iyy="{_f(iyy)}" izz="{_f(iyy)}" ixy="0" ixz="0" iyz="0"/>'
        "</inertial>\n"
    )


def _capsule(length: float, radius: float, *, end_sphere: bool = True) -> str:
    """A capsule along x from 0 to ``length``: a cylinder and two spheres (urdfdom has no capsule)."""
    half_pi = _f(math.pi / 2)
    out = (
        f'    <collision><origin xyz="{_f(length / 2)} 0 0" rpy="0 {half_pi} 0"/>'
        f'<geometry><cylinder radius="{_f(radius)}" length="{_f(length)}"/></geometry>'
        "</collision>\n"
        f'    <collision><origin xyz="0 0 0" rpy="0 0 0"/>'
        f'<geometry><sphere radius="{_f(radius)}"/></geometry></collision>\n'
    )
    if end_sphere:
        out += (
            f'    <collision><origin xyz="{_f(length)} 0 0" rpy="0 0 0"/>'
            f'<geometry><sphere radius="{_f(radius)}"/></geometry></collision>\n'
        )
    out += (
        f'    <visual><origin xyz="{_f(length / 2)} 0 0" rpy="0 {half_pi} 0"/>'
        f'<geometry><cylinder radius="{_f(radius)}" length="{_f(length)}"/></geometry>'
        "</visual>\n"
    )
    return out


def _revolute(
    name: str,
    parent: str,
    child: str,
    xyz: tuple[float, float, float],
    yaw: float,
    axis: str,
    lo: float,
    hi: float,
    leg: LegGeometry,
) -> str:
    return (
        f'  <joint name="{name}" type="revolute">\n'
        f'    <parent link="{parent}"/><child link="{child}"/>\n'
        f'    <origin xyz="{" ".join(_f(v) for v in xyz)}" rpy="0 0 {_f(yaw)}"/>\n'
        f'    <axis xyz="{axis}"/>\n'
        f'    <limit lower="{_f(lo)}" upper="{_f(hi)}" effort="{_f(leg.effort)}" '
        f'velocity="{_f(leg.velocity)}"/>\n'
        f'    <dynamics damping="0.01" friction="0.0"/>\n'
        "  </joint>\n"
    )


def write_urdf(geometry: HexapodGeometry, name: str = "hexapod") -> str:
    """The robot as URDF text: links with capsule collisions and cylinder inertias.

    Joint ``<leg>_coxa_joint`` turns about z (counter-clockwise positive); femur and tibia
    joints turn about the link's y axis, so a positive angle bends the distal link downward.
    Each leg ends in a fixed ``<leg>_foot`` link whose origin is the foot sphere's centre.
    """
    g = geometry
    bx, by, bz = g.body_length, g.body_width, g.body_height
    m = g.body_mass
    parts = [
        '<?xml version="1.0"?>\n',
        f'<robot name="{name}">\n',
        f'  <link name="{BASE_LINK}">\n',
        f'    <inertial><origin xyz="0 0 0" rpy="0 0 0"/><mass value="{_f(m)}"/>'
        f'<inertia ixx="{_f(m * (by**2 + bz**2) / 12)}" iyy="{_f(m * (bx**2 + bz**2) / 12)}" '
        f'izz="{_f(m * (bx**2 + by**2) / 12)}" ixy="0" ixz="0" iyz="0"/></inertial>\n',
        f'    <collision><origin xyz="0 0 0" rpy="0 0 0"/><geometry><box size="{_f(bx)} '
        f'{_f(by)} {_f(bz)}"/></geometry></collision>\n',
        f'    <visual><origin xyz="0 0 0" rpy="0 0 0"/><geometry><box size="{_f(bx)} '
        f'{_f(by)} {_f(bz)}"/></geometry></visual>\n',
        "  </link>\n",
    ]
    for leg_name, leg in zip(LEG_NAMES, g.legs, strict=True):
        links = (
            ("coxa", leg.coxa, leg.coxa_radius, leg.coxa_mass),
            ("femur", leg.femur, leg.femur_radius, leg.femur_mass),
            ("tibia", leg.tibia, leg.tibia_radius, leg.tibia_mass),
        )
        parent = BASE_LINK
        xyz: tuple[float, float, float] = leg.mount_position
        yaw = leg.mount_yaw
        for j, (seg, length, radius, mass) in enumerate(links):
            child = f"{leg_name}_{seg}"
            axis = "0 0 1" if j == 0 else "0 1 0"
            parts.append(
                _revolute(
                    f"{child}_joint", parent, child, xyz, yaw, axis, leg.lower[j], leg.upper[j], leg
                )
            )
            parts.append(f'  <link name="{child}">\n')
            parts.append(_inertial(mass, length, radius))
            parts.append(_capsule(length, radius, end_sphere=j < 2))
            parts.append("  </link>\n")
            parent, xyz, yaw = child, (length, 0.0, 0.0), 0.0
        foot = f"{leg_name}_foot"
        fm = 0.005  # [kg] a small foot pad, so pybullet gives the link a real inertia
        fi = 0.4 * fm * leg.foot_radius**2
        parts.append(
            f'  <joint name="{foot}_joint" type="fixed">\n'
            f'    <parent link="{parent}"/><child link="{foot}"/>\n'
            f'    <origin xyz="{_f(leg.tibia)} 0 0" rpy="0 0 0"/>\n'
            "  </joint>\n"
            f'  <link name="{foot}">\n'
            f'    <inertial><origin xyz="0 0 0" rpy="0 0 0"/><mass value="{_f(fm)}"/>'
            f'<inertia ixx="{_f(fi)}" iyy="{_f(fi)}" izz="{_f(fi)}" ixy="0" ixz="0" iyz="0"/>'
            "</inertial>\n"
            f'    <collision><origin xyz="0 0 0" rpy="0 0 0"/><geometry><sphere '
            f'radius="{_f(leg.foot_radius)}"/></geometry></collision>\n'
            f'    <visual><origin xyz="0 0 0" rpy="0 0 0"/><geometry><sphere '
            f'radius="{_f(leg.foot_radius)}"/></geometry></visual>\n'
            "  </link>\n"
        )
    parts.append("</robot>\n")
    return "".join(parts)


@dataclass(frozen=True, slots=True)
class LegChain:
    """One leg found in a URDF: its three revolute joints from the body out, and its foot link."""

    joints: tuple[str, str, str]
    foot: str


def read_urdf_text(path: str | Path) -> str:
    """The text of a URDF file, or URDFError saying why it cannot be read."""
    p = Path(path)
    if not p.is_file():
        raise URDFError(f"URDF file {str(p)!r} does not exist or is not a file")
    try:
        return p.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as e:
        raise URDFError(f"cannot read URDF file {str(p)!r}: {e}") from e


def discover_legs(
    urdf_text: str, foot_frames: tuple[str, ...] | list[str] | None = None
) -> tuple[str, list[LegChain]]:
    """Find the root link and the leg chains of a URDF, in the URDF's order.

    A leg is a path from the root link to a foot link that crosses exactly three revolute
    joints. Without ``foot_frames``, foot links are the leaf links; when one leg has several
    leaves, the one named like a foot (foot, toe, tip, end), else the deepest, is taken.
    Raises URDFError naming what is missing.
    """
    try:
        root = ET.fromstring(urdf_text)
    except ET.ParseError as e:
        raise URDFError(f"URDF is not valid XML: {e}") from e
    if root.tag != "robot":
        raise URDFError(f"URDF root element must be <robot>, got <{root.tag}>")
    links = [el.get("name", "") for el in root.findall("link")]
    parent_of: dict[str, tuple[str, str, str]] = {}  # child -> (parent, joint, type)
    for j in root.findall("joint"):
        p, c = j.find("parent"), j.find("child")
        if p is None or c is None:
            raise URDFError(f"URDF joint {j.get('name')!r} lacks a <parent> or <child> element")
        parent_of[c.get("link", "")] = (p.get("link", ""), j.get("name", ""), j.get("type", ""))
    roots = [name for name in links if name not in parent_of]
    if len(roots) != 1:
        raise URDFError(f"URDF must have exactly one root link, found {roots}")
    has_child = {p for p, _, _ in parent_of.values()}

    def path(link: str) -> list[tuple[str, str]]:
        out = []
        while link in parent_of:
            parent, joint, kind = parent_of[link]
            out.append((joint, kind))
            link = parent
        return out[::-1]

    candidates = (
        list(foot_frames)
        if foot_frames is not None
        else [name for name in links if name not in has_child]
    )
    for name in candidates:
        if name not in links:
            raise URDFError(f"foot frame {name!r} is not a link of the URDF; links: {links}")
    by_joints: dict[tuple[str, str, str], list[tuple[int, str]]] = {}
    rejected: list[str] = []
    for name in candidates:
        chain = path(name)
        continuous = [j for j, kind in chain if kind == "continuous"]
        if continuous:
            raise URDFError(
                f"joint {continuous[0]!r} is continuous; hexplan needs revolute leg joints "
                "with <limit lower=... upper=...>"
            )
        revs = tuple(j for j, kind in chain if kind == "revolute")
        if len(revs) == 3:
            by_joints.setdefault((revs[0], revs[1], revs[2]), []).append((len(chain), name))
        elif revs or foot_frames is not None:
            rejected.append(f"{name} ({len(revs)} revolute joints)")
    legs = []
    for joints, feet in by_joints.items():
        named = [f for _, f in feet if any(w in f.lower() for w in _FOOT_WORDS)]
        foot = named[0] if named else max(feet)[1]
        legs.append(LegChain(joints, foot))
    if len(legs) != 6:
        raise URDFError(
            "URDF must describe a hexapod: six legs, each a chain of three revolute joints from "
            f"the root link {roots[0]!r} to a foot link; found {len(legs)} such chain(s)"
            + (f" ending at {[leg.foot for leg in legs]}" if legs else "")
            + (f"; other chains: {rejected}" if rejected else "")
        )
    return roots[0], legs
