"""
Constants of the Atlas-like robot model, read from its URDF.

The URDF (``atlas_like.urdf`` beside this module, installed under
``share/zmp_lqr_ros/urdf``) is the single source of truth: joint origins,
axes, limits, efforts, velocities and the link inertials are parsed from it
once, so the kinematics, the controller and the simulator cannot disagree
with the model PyBullet loads. Frames: x forward, y left, z up; every joint
origin has rpy = 0, so all link frames are parallel when the joints are at
zero.
"""

from dataclasses import dataclass
import functools
from pathlib import Path
from typing import Dict, Optional, Tuple
import xml.etree.ElementTree as ElementTree

import numpy as np

from zmp_lqr_ros.resources import urdf_path

SIDES = ('left', 'right')
SIDE_PREFIX = {'left': 'l', 'right': 'r'}
SIDE_SIGN = {'left': 1.0, 'right': -1.0}
LEG_SUFFIXES = ('hpz', 'hpx', 'hpy', 'kny', 'aky', 'akx')
TRUNK_JOINTS = ('back_bkz', 'back_bky', 'back_bkx', 'neck_ay')
#: Distance between the sole centres when standing, and the default of generated walks (m).
STANCE_WIDTH = 0.26
#: Gravitational acceleration of the simulated world (m/s^2), along -z.
GRAVITY = 9.81


def check_side(side: object, what: str = 'side') -> str:
    """Return side if it is one of SIDES, else raise ValueError naming ``what``."""
    if not isinstance(side, str) or side not in SIDES:
        raise ValueError(f"{what} must be 'left' or 'right', got {side!r}")
    return side


def leg_joint_names(side: str) -> Tuple[str, ...]:
    """Return the six leg joint names of one side, hip to ankle."""
    prefix = SIDE_PREFIX[check_side(side)]
    return tuple(f'{prefix}_leg_{suffix}' for suffix in LEG_SUFFIXES)


# Actuated joints in the order every array of the controller/simulator uses.
ACTUATED_JOINTS = TRUNK_JOINTS + leg_joint_names('left') + leg_joint_names('right')
LEG_SLICE = {'left': slice(4, 10), 'right': slice(10, 16)}

# Links that may touch the ground while walking (everything else is a fall).
FOOT_LINKS = {'left': 'l_foot', 'right': 'r_foot'}
SOLE_LINKS = {'left': 'l_sole', 'right': 'r_sole'}


@dataclass(frozen=True)
class JointSpec:
    """One URDF joint: kinematics (origin in the parent, axis) and limits."""

    name: str
    kind: str
    parent: str
    child: str
    origin: Tuple[float, float, float]
    axis: Tuple[float, float, float]
    lower: float = 0.0
    upper: float = 0.0
    effort: float = 0.0
    velocity: float = 0.0


@dataclass(frozen=True)
class LinkInertial:
    """Mass (kg), COM in the link frame (m) and principal inertia (kg m^2)."""

    name: str
    mass: float
    com: Tuple[float, float, float]
    inertia: Tuple[float, float, float]


def _floats(text: Optional[str], count: int = 3) -> Tuple[float, ...]:
    values = tuple(float(v) for v in (text or '').split())
    if len(values) != count:
        raise ValueError(f'expected {count} numbers in the URDF, got {text!r}')
    return values


@dataclass(frozen=True)
class RobotModel:
    """The parsed URDF: joints, inertials and derived walking constants."""

    path: Path
    joints: Dict[str, JointSpec]
    links: Dict[str, LinkInertial]
    root: str

    @property
    def total_mass(self) -> float:
        """Return the whole-robot mass (kg)."""
        return float(sum(link.mass for link in self.links.values()))

    def joint(self, name: str) -> JointSpec:
        """Return a joint by name, or raise ValueError."""
        try:
            return self.joints[name]
        except KeyError:
            raise ValueError(f'no joint {name!r} in {self.path}') from None

    def lower_limits(self, names=ACTUATED_JOINTS) -> np.ndarray:
        """Return the lower position limits (rad) of the named joints."""
        return np.array([self.joint(n).lower for n in names])

    def upper_limits(self, names=ACTUATED_JOINTS) -> np.ndarray:
        """Return the upper position limits (rad) of the named joints."""
        return np.array([self.joint(n).upper for n in names])

    def efforts(self, names=ACTUATED_JOINTS) -> np.ndarray:
        """Return the effort limits (N m) of the named joints."""
        return np.array([self.joint(n).effort for n in names])

    def velocities(self, names=ACTUATED_JOINTS) -> np.ndarray:
        """Return the velocity limits (rad/s) of the named joints."""
        return np.array([self.joint(n).velocity for n in names])

    def link_origin_zero(self, link: str) -> np.ndarray:
        """Return the origin of a link in the root (pelvis) frame at zero joints."""
        parents = {j.child: j for j in self.joints.values()}
        offset = np.zeros(3)
        while link != self.root:
            joint = parents.get(link)
            if joint is None:
                raise ValueError(f'no link {link!r} in {self.path}')
            offset += joint.origin
            link = joint.parent
        return offset

    def subtree_links(self, link: str) -> Tuple[str, ...]:
        """Return the link and every link below it."""
        children = {}
        for joint in self.joints.values():
            children.setdefault(joint.parent, []).append(joint.child)
        out, stack = [], [link]
        while stack:
            name = stack.pop()
            out.append(name)
            stack.extend(children.get(name, []))
        return tuple(out)


def parse_urdf(path) -> RobotModel:
    """Parse a URDF file into a RobotModel (joints and link inertials)."""
    path = Path(path)
    try:
        tree = ElementTree.parse(path)
    except (OSError, ElementTree.ParseError) as error:
        raise ValueError(f'cannot read URDF {path}: {error}') from None
    robot = tree.getroot()
    links = {}
    for element in robot.findall('link'):
        inertial = element.find('inertial')
        if inertial is None:
            raise ValueError(f'link {element.get("name")!r} has no inertial')
        inertia = inertial.find('inertia')
        links[element.get('name')] = LinkInertial(
            name=element.get('name'),
            mass=float(inertial.find('mass').get('value')),
            com=_floats(inertial.find('origin').get('xyz')),
            inertia=(float(inertia.get('ixx')), float(inertia.get('iyy')),
                     float(inertia.get('izz'))))
    joints = {}
    for element in robot.findall('joint'):
        origin = element.find('origin')
        axis = element.find('axis')
        limit = element.find('limit')
        fields = dict(
            name=element.get('name'), kind=element.get('type'),
            parent=element.find('parent').get('link'),
            child=element.find('child').get('link'),
            origin=_floats(origin.get('xyz') if origin is not None else '0 0 0'),
            axis=_floats(axis.get('xyz') if axis is not None else '1 0 0'))
        if limit is not None:
            fields.update(lower=float(limit.get('lower')), upper=float(limit.get('upper')),
                          effort=float(limit.get('effort')),
                          velocity=float(limit.get('velocity')))
        joints[fields['name']] = JointSpec(**fields)
    children = {j.child for j in joints.values()}
    roots = [name for name in links if name not in children]
    if len(roots) != 1:
        raise ValueError(f'URDF {path} must have one root link, found {roots}')
    return RobotModel(path=path, joints=joints, links=links, root=roots[0])


@functools.lru_cache(maxsize=4)
def load_model(path: Optional[str] = None) -> RobotModel:
    """Return the (cached) model of the package's Atlas-like URDF."""
    return parse_urdf(path if path is not None else urdf_path())


# ---- sole geometry (foot frame = akx child frame, at the ankle) -------------
SOLE_LENGTH = 0.2604
SOLE_WIDTH = 0.1286
SOLE_X_RANGE = (-0.0876, 0.1728)
SOLE_Y_RANGE_LEFT = (-0.0626, 0.066)
SOLE_Z = -0.07645


def sole_offset(side: str) -> np.ndarray:
    """Return the sole centre (on the sole surface) in the foot (ankle) frame."""
    sign = SIDE_SIGN[side]
    return np.array([0.5 * sum(SOLE_X_RANGE), sign * 0.5 * sum(SOLE_Y_RANGE_LEFT), SOLE_Z])


def sole_corners(side: str) -> np.ndarray:
    """Return the four sole contact corners (4, 3) in the foot frame."""
    sign = SIDE_SIGN[side]
    ys = sorted(sign * y for y in SOLE_Y_RANGE_LEFT)
    return np.array([[x, y, SOLE_Z] for x in SOLE_X_RANGE for y in ys])


# ---- nominal walking posture -------------------------------------------------
# The ATLAS_FACTS walking posture; the controller keeps the pelvis at
# WALK_PELVIS_HEIGHT above the soles, which puts the whole-body COM at about
# WALK_COM_HEIGHT, the LIPM height the ZMP-LQR plan uses.
NOMINAL_POSTURE = {
    'l_leg_hpx': 0.055, 'l_leg_hpy': -0.57, 'l_leg_kny': 1.13, 'l_leg_aky': -0.55,
    'l_leg_akx': -0.055,
    'r_leg_hpx': -0.055, 'r_leg_hpy': -0.57, 'r_leg_kny': 1.13, 'r_leg_aky': -0.55,
    'r_leg_akx': 0.055,
}
WALK_PELVIS_HEIGHT = 0.84
WALK_COM_HEIGHT = 1.14


def nominal_joint_positions() -> np.ndarray:
    """Return the nominal walking posture in ACTUATED_JOINTS order (rad)."""
    return np.array([NOMINAL_POSTURE.get(name, 0.0) for name in ACTUATED_JOINTS])
