"""The arm in 3D: its URDF (with visuals) and per-link transforms from joint positions.

Foxglove's 3D panel draws a URDF (here from the ``/robot_description`` topic) at the frames of
its links, which it takes from transform messages. :class:`ForwardKinematics` computes, for
joint positions ``q``, the transform of every URDF joint -- parent link to child link, as
``robot_state_publisher`` publishes them -- by forward kinematics with Pinocchio
(``framesForwardKinematics``: ``oMf`` of every link, then ``oMf[parent]^-1 oMf[child]``).
A ``prefix`` gives a second tree (e.g. ``desired/`` for the reference pose), joined to the
first at the root link by an identity transform so both show in one display frame.

The shipped URDFs are inertial-only (no ``<visual>``): :func:`with_visuals` adds, to every
link without a visual, a sphere at its origin and a cylinder to the origin of each child
joint (a leaf link: a cylinder to twice its centre of mass, at least :data:`LEAF_LENGTH`),
so that the 3D panel shows a stick figure of the arm. Masses and joints are unchanged.

Nothing here imports rclpy.
"""
from __future__ import annotations

import math
import os
import xml.etree.ElementTree as ET  # noqa: N817 (the stdlib docs' alias)
from dataclasses import dataclass
from pathlib import Path
from typing import Mapping, Sequence

import numpy as np

#: length of the cylinder drawn for a link without child joints when its centre of mass is at
#: its origin (m)
LEAF_LENGTH = 0.1
#: radii of the drawn cylinders and joint spheres (m)
LINK_RADIUS = 0.02
JOINT_RADIUS = 0.035


def urdf_text(robot: str | os.PathLike) -> str:
    """Return the URDF text of ``robot``: a shipped arm's name, a ``.urdf`` path, or URDF text.

    Raises
    ------
    ValueError
        If ``robot`` names no shipped arm and no file.
    """
    from ..robots import SHIPPED_URDFS, shipped_urdf
    text = str(robot)
    if text.lstrip().startswith('<'):
        return text
    if text in SHIPPED_URDFS:
        return shipped_urdf(text).read_text()
    path = Path(text).expanduser()
    if not path.is_file():
        raise ValueError(f'robot {text!r}: neither a shipped arm ({", ".join(SHIPPED_URDFS)}) '
                         f'nor a URDF file ({path.resolve()})')
    return path.read_text()


def _xyz(el) -> np.ndarray:
    if el is None:
        return np.zeros(3)
    return np.array([float(v) for v in el.get('xyz', '0 0 0').split()])


def _rpy_of_z_to(d: np.ndarray) -> tuple[float, float, float]:
    """Roll, pitch, yaw of a rotation taking +z onto the direction ``d``."""
    z = d / np.linalg.norm(d)
    helper = np.array([1.0, 0.0, 0.0]) if abs(z[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    x = np.cross(helper, z)
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    R = np.column_stack([x, y, z])
    pitch = math.asin(-max(-1.0, min(1.0, R[2, 0])))
    roll = math.atan2(R[2, 1], R[2, 2])
    yaw = math.atan2(R[1, 0], R[0, 0])
    return roll, pitch, yaw


def with_visuals(urdf: str) -> str:
    """Return ``urdf`` with a stick-figure ``<visual>`` on every link that has none.

    Raises
    ------
    ValueError
        If ``urdf`` is not well-formed XML.
    """
    try:
        root = ET.fromstring(urdf)
    except ET.ParseError as exc:
        raise ValueError(f'robot_description is not well-formed XML: {exc}') from None
    children: dict[str, list[np.ndarray]] = {}
    for joint in root.findall('joint'):
        parent = joint.find('parent')
        if parent is not None:
            children.setdefault(parent.get('link', ''), []).append(_xyz(joint.find('origin')))
    for link in root.findall('link'):
        if link.find('visual') is not None:
            continue
        ends = [d for d in children.get(link.get('name', ''), []) if np.linalg.norm(d) > 1e-9]
        if not children.get(link.get('name', '')):
            inertial = link.find('inertial')
            com = _xyz(inertial.find('origin')) if inertial is not None else np.zeros(3)
            n = np.linalg.norm(com)
            if n > 1e-9:
                ends = [com * max(2.0, LEAF_LENGTH / n)]
        sphere = ET.SubElement(link, 'visual')
        ET.SubElement(sphere, 'origin', xyz='0 0 0', rpy='0 0 0')
        ET.SubElement(ET.SubElement(sphere, 'geometry'), 'sphere', radius=f'{JOINT_RADIUS:g}')
        for d in ends:
            visual = ET.SubElement(link, 'visual')
            roll, pitch, yaw = _rpy_of_z_to(d)
            mid = d / 2.0
            ET.SubElement(visual, 'origin', xyz=' '.join(f'{v:.17g}' for v in mid),
                          rpy=f'{roll:.17g} {pitch:.17g} {yaw:.17g}')
            ET.SubElement(ET.SubElement(visual, 'geometry'), 'cylinder',
                          radius=f'{LINK_RADIUS:g}', length=f'{np.linalg.norm(d):.17g}')
    return ET.tostring(root, encoding='unicode')


@dataclass(frozen=True)
class Transform:
    """One parent -> child transform: translation (m) and rotation quaternion ``(x, y, z, w)``."""

    parent: str
    child: str
    translation: tuple[float, float, float]
    rotation: tuple[float, float, float, float]


class ForwardKinematics:
    """Per-joint transforms of a URDF arm at joint positions ``q`` (Pinocchio).

    Parameters
    ----------
    urdf : str
        URDF text.

    Attributes
    ----------
    joint_names : list of str
        The movable joints, in Pinocchio's order (the order of ``q``).
    root : str
        The root link.
    edges : list of (str, str)
        ``(parent link, child link)`` of every URDF joint, movable or fixed.
    """

    def __init__(self, urdf: str):
        import pinocchio as pin
        self._pin = pin
        try:
            self.model = pin.buildModelFromXML(urdf)
            root = ET.fromstring(urdf)
        except (ValueError, RuntimeError, ET.ParseError) as exc:
            raise ValueError(f'robot_description: cannot build the kinematic model: {exc}') \
                from None
        self.data = self.model.createData()
        self.joint_names = [self.model.names[j] for j in range(1, self.model.njoints)
                            if self.model.joints[j].nq > 0]
        self._q_index = {self.model.names[j]: self.model.joints[j].idx_q
                         for j in range(1, self.model.njoints)}
        self._continuous = {self.model.names[j] for j in range(1, self.model.njoints)
                            if self.model.joints[j].nq == 2}
        self.edges: list[tuple[str, str]] = []
        for joint in root.findall('joint'):
            parent, child = joint.find('parent'), joint.find('child')
            if parent is not None and child is not None:
                self.edges.append((parent.get('link', ''), child.get('link', '')))
        children = {c for _, c in self.edges}
        links = [link.get('name', '') for link in root.findall('link')]
        roots = [n for n in links if n not in children]
        self.root = roots[0] if roots else (links[0] if links else '')
        self._frame = {}
        for name in {*children, self.root}:
            if self.model.existFrame(name):
                self._frame[name] = self.model.getFrameId(name)
        self.edges = [(p, c) for p, c in self.edges if p in self._frame and c in self._frame]
        self.q = pin.neutral(self.model)

    def set_positions(self, names: Sequence[str], positions: Sequence[float]) -> int:
        """Set the joint positions named in ``names``; return how many were known."""
        n = 0
        for name, value in zip(names, positions):
            i = self._q_index.get(name)
            if i is None or not math.isfinite(value):
                continue
            if name in self._continuous:   # (cos, sin) in Pinocchio's configuration
                self.q[i], self.q[i + 1] = math.cos(value), math.sin(value)
            else:
                self.q[i] = value
            n += 1
        return n

    def transforms(self, prefix: str = '') -> list[Transform]:
        """Return the transform of every URDF joint at the current positions.

        With a ``prefix``, every link is renamed ``prefix + link`` and an identity transform
        ``root -> prefix + root`` joins the tree to the unprefixed one.
        """
        pin = self._pin
        pin.framesForwardKinematics(self.model, self.data, self.q)
        out = []
        if prefix:
            out.append(Transform(self.root, prefix + self.root, (0.0, 0.0, 0.0),
                                 (0.0, 0.0, 0.0, 1.0)))
        for parent, child in self.edges:
            m = self.data.oMf[self._frame[parent]].actInv(self.data.oMf[self._frame[child]])
            quat = pin.Quaternion(m.rotation).coeffs()       # x, y, z, w
            out.append(Transform(prefix + parent, prefix + child,
                                 tuple(float(v) for v in m.translation),
                                 tuple(float(v) for v in quat)))
        return out

    def at(self, positions: Mapping[str, float], prefix: str = '') -> list[Transform]:
        """Return :meth:`transforms` at ``positions`` (joint name -> value)."""
        self.set_positions(list(positions), list(positions.values()))
        return self.transforms(prefix)


__all__ = ['ForwardKinematics', 'Transform', 'urdf_text', 'with_visuals']
