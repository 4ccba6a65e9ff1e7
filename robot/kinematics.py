"""Kinematics of the robot from its URDF: link frames, centre of mass, support polygon, leg IK.

Frames follow the URDF (x forward, y left, z up). Only what retargeting and balance need:
forward kinematics of every link for a set of joint angles and a base pose, the whole-body
centre of mass from the URDF masses, the feet's sole rectangles, and the closed-form inverse
kinematics of a leg whose hip roll/pitch and ankle pitch/roll axes intersect (Kajita et al.,
"Introduction to Humanoid Robotics", 2014, sec. 2.5).
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from mdot_live.core.errors import ConfigError


def rot_x(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])


def rot_y(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])


def rot_z(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


def heading_rad(rot: np.ndarray) -> float:
    """The heading (yaw, rad) of a body orientation (z up): where its x axis points on the floor."""
    fwd = rot @ np.array([1.0, 0.0, 0.0])
    return math.atan2(fwd[1], fwd[0])


def axis_rotation(axis: np.ndarray, a: float) -> np.ndarray:
    """Rotation by ``a`` rad about unit ``axis`` (Rodrigues)."""
    x, y, z = axis
    k = np.array([[0, -z, y], [z, 0, -x], [-y, x, 0]])
    return np.eye(3) + math.sin(a) * k + (1 - math.cos(a)) * (k @ k)


def _rpy(rpy) -> np.ndarray:
    r, p, y = rpy
    return rot_z(y) @ rot_y(p) @ rot_x(r)


@dataclass(frozen=True)
class Joint:
    name: str
    parent: str
    child: str
    origin_xyz: np.ndarray
    origin_rot: np.ndarray
    axis: np.ndarray
    lower_rad: float
    upper_rad: float


@dataclass(frozen=True)
class Link:
    name: str
    mass_kg: float
    com: np.ndarray
    box_size: np.ndarray | None      # collision box (feet), if any
    box_origin: np.ndarray | None
    has_collision: bool


class RobotKinematics:
    """Parsed URDF with forward kinematics and centre of mass."""

    def __init__(self, urdf_path: str | Path):
        self.urdf_path = Path(urdf_path)
        try:
            root = ET.parse(self.urdf_path).getroot()
        except (OSError, ET.ParseError) as exc:
            raise ConfigError(f"{self.urdf_path}: cannot read URDF ({exc})") from exc
        self.links: dict[str, Link] = {}
        for ln in root.iter("link"):
            inert = ln.find("inertial")
            mass = float(inert.find("mass").get("value")) if inert is not None else 0.0
            com = np.array([float(v) for v in inert.find("origin").get("xyz").split()]) if inert is not None else np.zeros(3)
            col = ln.find("collision")
            box = box_o = None
            if col is not None and col.find("geometry/box") is not None:
                box = np.array([float(v) for v in col.find("geometry/box").get("size").split()])
                o = col.find("origin")
                box_o = np.array([float(v) for v in o.get("xyz").split()]) if o is not None else np.zeros(3)
            self.links[ln.get("name")] = Link(ln.get("name"), mass, com, box, box_o, col is not None)
        self.joints: dict[str, Joint] = {}
        for j in root.iter("joint"):
            o = j.find("origin")
            xyz = np.array([float(v) for v in (o.get("xyz", "0 0 0") if o is not None else "0 0 0").split()])
            rpy = [float(v) for v in (o.get("rpy", "0 0 0") if o is not None else "0 0 0").split()]
            ax = j.find("axis")
            axis = np.array([float(v) for v in (ax.get("xyz") if ax is not None else "1 0 0").split()])
            lim = j.find("limit")
            self.joints[j.get("name")] = Joint(
                j.get("name"), j.find("parent").get("link"), j.find("child").get("link"), xyz, _rpy(rpy),
                axis / np.linalg.norm(axis), float(lim.get("lower")) if lim is not None else -math.pi,
                float(lim.get("upper")) if lim is not None else math.pi)
        children = {j.child for j in self.joints.values()}
        roots = [n for n in self.links if n not in children]
        if len(roots) != 1:
            raise ConfigError(f"{self.urdf_path}: expected one root link, found {roots}")
        self.root = roots[0]
        self._order = self._topological()
        self.total_mass_kg = sum(l.mass_kg for l in self.links.values())

    def _topological(self) -> list[Joint]:
        out, frontier = [], [self.root]
        by_parent: dict[str, list[Joint]] = {}
        for j in self.joints.values():
            by_parent.setdefault(j.parent, []).append(j)
        while frontier:
            p = frontier.pop(0)
            for j in by_parent.get(p, []):
                out.append(j)
                frontier.append(j.child)
        return out

    def parent_joint(self, link: str) -> Joint | None:
        for j in self.joints.values():
            if j.child == link:
                return j
        return None

    def forward(self, angles: dict[str, float], base_pos=None, base_rot=None) -> dict[str, tuple[np.ndarray, np.ndarray]]:
        """World ``(position, rotation)`` of every link's frame; missing joints are at 0."""
        frames = {self.root: (np.zeros(3) if base_pos is None else np.asarray(base_pos, float),
                              np.eye(3) if base_rot is None else np.asarray(base_rot, float))}
        for j in self._order:
            p, r = frames[j.parent]
            rj = r @ j.origin_rot
            frames[j.child] = (p + r @ j.origin_xyz, rj @ axis_rotation(j.axis, angles.get(j.name, 0.0)))
        return frames

    def center_of_mass(self, frames) -> np.ndarray:
        total = np.zeros(3)
        for name, link in self.links.items():
            p, r = frames[name]
            total += link.mass_kg * (p + r @ link.com)
        return total / self.total_mass_kg

    def sole_corners(self, frames, foot: str) -> np.ndarray:
        """World corners ``(4, 3)`` of the bottom face of a foot's collision box."""
        link = self.links[foot]
        p, r = frames[foot]
        sx, sy, sz = link.box_size / 2
        local = np.array([[sx, sy, -sz], [sx, -sy, -sz], [-sx, -sy, -sz], [-sx, sy, -sz]]) + link.box_origin
        return p + local @ r.T


def convex_hull_2d(points: np.ndarray) -> np.ndarray:
    """Counter-clockwise hull ``(k, 2)`` of 2-D points (monotone chain)."""
    pts = sorted(map(tuple, np.asarray(points, float)))
    if len(pts) <= 2:
        return np.array(pts)

    def cross(o, a, b):
        return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])

    lower, upper = [], []
    for p in pts:
        while len(lower) >= 2 and cross(lower[-2], lower[-1], p) <= 0:
            lower.pop()
        lower.append(p)
    for p in reversed(pts):
        while len(upper) >= 2 and cross(upper[-2], upper[-1], p) <= 0:
            upper.pop()
        upper.append(p)
    return np.array(lower[:-1] + upper[:-1])


def inside_margin_m(point_xy: np.ndarray, hull: np.ndarray) -> float:
    """Signed distance from ``point_xy`` to the edges of a CCW hull (positive inside)."""
    d = np.inf
    for i in range(len(hull)):
        a, b = hull[i], hull[(i + 1) % len(hull)]
        e = b - a
        n = np.array([-e[1], e[0]]) / np.linalg.norm(e)   # inward normal of a CCW polygon
        d = min(d, float(np.dot(point_xy - a, n)))
    return d


def bounded_follow(x: np.ndarray, v: np.ndarray, target: np.ndarray, v_max: np.ndarray,
                    a_max: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """One step toward ``target`` with speed and acceleration bounds (braking in time)."""
    e = target - x
    v_want = np.sign(e) * np.minimum(v_max, np.sqrt(2.0 * a_max * np.abs(e)))
    v = v + np.clip(v_want - v, -a_max * dt, a_max * dt)
    return x + v * dt, v


def leg_ik(hip_pos: np.ndarray, torso_rot: np.ndarray, ankle_pos: np.ndarray, foot_rot: np.ndarray,
           thigh_m: float, shank_m: float) -> np.ndarray:
    """Angles ``(yaw, roll, pitch, knee, ankle_pitch, ankle_roll)`` placing the ankle and foot.

    The chain is ``R_torso Rz(yaw) Rx(roll) Ry(pitch) [thigh] Ry(knee) [shank] Ry(ap) Rx(ar) =
    R_foot`` with the thigh and shank along -z. An unreachable ankle is brought within reach.
    """
    r = foot_rot.T @ (hip_pos - ankle_pos)            # hip seen from the ankle, foot frame
    c = float(np.linalg.norm(r))
    c = min(max(c, abs(thigh_m - shank_m) + 1e-6), thigh_m + shank_m - 1e-9)
    cos_k = (thigh_m ** 2 + shank_m ** 2 - c ** 2) / (2 * thigh_m * shank_m)
    knee = math.pi - math.acos(max(-1.0, min(1.0, cos_k)))
    ar = math.atan2(r[1], r[2])
    rz = math.copysign(math.hypot(r[1], r[2]), r[2])
    beta = math.atan2(r[0], rz)
    alpha = math.atan2(-thigh_m * math.sin(knee), shank_m + thigh_m * math.cos(knee))
    ap = alpha - beta
    m = torso_rot.T @ foot_rot @ rot_x(-ar) @ rot_y(-(knee + ap))
    roll = math.asin(max(-1.0, min(1.0, m[2, 1])))
    pitch = math.atan2(-m[2, 0], m[2, 2])
    yaw = math.atan2(-m[0, 1], m[1, 1])
    return np.array([yaw, roll, pitch, knee, ap, ar])
