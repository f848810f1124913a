"""The Fetch model: our URDF loaded into pinocchio (kinematics) and coal (collision primitives)."""

from __future__ import annotations

import functools
import itertools
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pinocchio as pin

from blind_engine.robot.geometry import RobotGeometry
from blind_engine.robot.spec import RobotSpec

#: our Fetch description: fetch_ros kinematics, primitive collision geometry, no visuals
FETCH_URDF: Path = Path(__file__).parent / "robots" / "fetch" / "fetch.urdf"

#: the SRDF planning group `arm_with_torso`, in the order of configuration vectors
ARM_WITH_TORSO: tuple[str, ...] = (
    "torso_lift_joint",
    "shoulder_pan_joint",
    "shoulder_lift_joint",
    "upperarm_roll_joint",
    "elbow_flex_joint",
    "forearm_roll_joint",
    "wrist_flex_joint",
    "wrist_roll_joint",
)
HEAD_JOINTS: tuple[str, str] = ("head_pan_joint", "head_tilt_joint")
EE_FRAME: str = "gripper_link"
CAMERA_FRAME: str = "head_camera_link"
#: fetch_ros tuck configuration of `arm_with_torso` (torso 0.1 m, arm in rad)
TUCK: np.ndarray = np.array([0.1, 1.32, 1.40, -0.2, 1.72, 0.0, 1.66, 0.0])
TUCK.setflags(write=False)

#: link pairs the published fetch.srdf disables ("Default": touching at the default pose)
SRDF_DISABLED: tuple[tuple[str, str], ...] = (
    ("torso_fixed_link", "torso_lift_link"),
    ("bellows_link", "torso_fixed_link"),
    ("bellows_link", "base_link"),
    ("head_tilt_link", "torso_lift_link"),
    ("shoulder_lift_link", "torso_lift_link"),
    ("wrist_roll_link", "forearm_roll_link"),
    ("gripper_link", "wrist_flex_link"),
    ("l_gripper_finger_link", "r_gripper_finger_link"),
    ("upperarm_roll_link", "head_pan_link"),
    ("upperarm_roll_link", "head_tilt_link"),
)


@dataclass(frozen=True, eq=False)
class Fetch:
    """The full Fetch model (group and head joints) with its collision primitives."""

    #: the URDF both pinocchio and SAPIEN load
    urdf_path: Path
    #: pinocchio model of every movable joint (torso, head, arm)
    model: pin.Model
    #: pinocchio geometry model of the collision primitives, one object per URDF <collision>
    collision_model: pin.GeometryModel
    #: link pairs never checked against each other (sorted names)
    disabled_pairs: frozenset[tuple[str, str]]

    def full_configuration(self, q: np.ndarray, head: tuple[float, float]) -> np.ndarray:
        """Pinocchio configuration of the full model from a group configuration and head angles."""
        values = dict(zip(ARM_WITH_TORSO, np.asarray(q, dtype=float), strict=True))
        values.update(zip(HEAD_JOINTS, head, strict=True))
        return joint_values_to_pin(self.model, values)


def joint_values_to_pin(model: pin.Model, values: dict[str, float]) -> np.ndarray:
    """Pinocchio configuration from joint values by name (continuous joints become cos, sin)."""
    out = pin.neutral(model)
    for name, value in values.items():
        joint = model.joints[model.getJointId(name)]
        if joint.nq == 2:
            out[joint.idx_q : joint.idx_q + 2] = np.cos(value), np.sin(value)
        else:
            out[joint.idx_q] = value
    return out


def _link_of(model: pin.Model, geometry: pin.GeometryObject) -> str:
    return model.frames[geometry.parentFrame].name


def _pair(a: str, b: str) -> tuple[str, str]:
    return (a, b) if a < b else (b, a)


def _body_links(model: pin.Model) -> dict[str, int]:
    """Each link name mapped to the joint that moves it (links welded by fixed joints share one)."""
    return {f.name: f.parentJoint for f in model.frames if f.type == pin.FrameType.BODY}


def colliding_link_pairs(
    model: pin.Model, collision: pin.GeometryModel, q: np.ndarray
) -> set[tuple[str, str]]:
    """Pairs of distinct links whose collision primitives intersect at configuration q (nq,)."""
    data, gdata = model.createData(), collision.createData()
    pin.updateGeometryPlacements(model, data, collision, gdata, q)
    hits = set()
    objects = collision.geometryObjects
    for i, j in itertools.combinations(range(len(objects)), 2):
        a, b = _link_of(model, objects[i]), _link_of(model, objects[j])
        if a == b:
            continue
        request, result = pin.coal.CollisionRequest(), pin.coal.CollisionResult()
        pin.coal.collide(
            objects[i].geometry,
            gdata.oMg[i],
            objects[j].geometry,
            gdata.oMg[j],
            request,
            result,
        )
        if result.isCollision():
            hits.add(_pair(a, b))
    return hits


def _disabled_pairs(model: pin.Model, collision: pin.GeometryModel) -> frozenset[tuple[str, str]]:
    """Adjacent links (sharing or neighbouring a moving joint), the SRDF list, and pairs that the
    conservative primitives make touch at the zero configuration (the SRDF's "Default" rule)."""
    moved_by = _body_links(model)
    parents = model.parents
    pairs = {_pair(*p) for p in SRDF_DISABLED}
    for a, b in itertools.combinations(moved_by, 2):
        ja, jb = moved_by[a], moved_by[b]
        if ja == jb or parents[ja] == jb or parents[jb] == ja:
            pairs.add(_pair(a, b))
    return frozenset(pairs | colliding_link_pairs(model, collision, pin.neutral(model)))


@functools.cache
def load_fetch() -> Fetch:
    """Load our Fetch URDF into pinocchio and coal (cached: the model is immutable in use)."""
    model = pin.buildModelFromUrdf(str(FETCH_URDF))
    collision = pin.buildGeomFromUrdf(model, str(FETCH_URDF), pin.GeometryType.COLLISION)
    return Fetch(FETCH_URDF, model, collision, _disabled_pairs(model, collision))


def planning_spec(head: tuple[float, float] = (0.0, 0.0)) -> RobotSpec:
    """The `arm_with_torso` group as the planner sees it, with the head locked at (pan, tilt)."""
    return _planning_spec(float(head[0]), float(head[1]))


def planning_geometry(head: tuple[float, float] = (0.0, 0.0)) -> RobotGeometry:
    """The planning group's spheres and self-collision model at a head pose (default covering),
    built once per head pose (~1-2 s) and shared by every planner of this process."""
    return _planning_geometry(float(head[0]), float(head[1]))


@functools.cache
def _planning_geometry(pan: float, tilt: float) -> RobotGeometry:
    return RobotGeometry.build(_planning_spec(pan, tilt))


@functools.cache
def _planning_spec(pan: float, tilt: float) -> RobotSpec:
    """planning_spec, built once per head pose (callers share it and must not mutate it)."""
    head = (pan, tilt)
    fetch = load_fetch()
    model = fetch.model
    locked = [model.getJointId(name) for name in HEAD_JOINTS]
    reference = joint_values_to_pin(model, dict(zip(HEAD_JOINTS, head, strict=True)))
    reduced, (collision,) = pin.buildReducedModel(model, [fetch.collision_model], locked, reference)
    lower, upper, velocity = [], [], []
    for name in ARM_WITH_TORSO:
        joint = reduced.joints[reduced.getJointId(name)]
        if joint.nq == 2:  # continuous: bounded to one turn for planning
            lower.append(-np.pi)
            upper.append(np.pi)
        else:
            lower.append(reduced.lowerPositionLimit[joint.idx_q])
            upper.append(reduced.upperPositionLimit[joint.idx_q])
        velocity.append(reduced.velocityLimit[joint.idx_v])
    links = sorted({_link_of(reduced, g) for g in collision.geometryObjects})
    self_pairs = tuple(
        pair
        for pair in itertools.combinations(links, 2)
        if _pair(*pair) not in fetch.disabled_pairs
    )
    return RobotSpec(
        model=reduced,
        collision_model=collision,
        joint_names=ARM_WITH_TORSO,
        lower=np.array(lower),
        upper=np.array(upper),
        max_velocity=np.array(velocity),
        ee_frame=EE_FRAME,
        self_collision_pairs=self_pairs,
    )
