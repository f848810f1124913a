"""The experience graph G_exp of Sec. V-A and the task model G built on it.

G_exp's nodes are time-parameterised waypoints of M trajectories planned on the observed map;
G adds the problem's start and goal.
"""

from __future__ import annotations

import io
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from blind_engine.task.features import FeatureMap
from blind_engine.task.model import TaskModel


@dataclass(frozen=True, eq=False)
class Attempt:
    """One solve of a G_exp problem: the trajectory and how far it is from meeting the map's
    constraints."""

    #: shape (T+1, 8)
    trajectory: np.ndarray
    #: the solver's worst constraint violation left (metres of clearance; 0: the constraints hold)
    shortfall: float = 0.0


#: solves problem j of G_exp (j = 0: the task's own; the planner makes up problems near it for
#: j >= 1) with the generator given -> the attempt
TrajectoryPlanner = Callable[[int, np.random.Generator], Attempt]

#: forward kinematics of the end effector: configs (n, 8) -> positions (n, 3), rotations (n, 3, 3)
EePoses = Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]]

#: workspace-cell activations (E, K) of straight joint-space motions from (E, 8) to (E, 8)
EdgeCells = Callable[[np.ndarray, np.ndarray], sp.csr_matrix]


@dataclass(frozen=True)
class ExperienceCfg:
    """How G_exp's trajectories are cut into nodes and how often a failed one is retried."""

    #: interior waypoints kept per trajectory, at times k / (K + 1), k = 1..K
    waypoints: int = 8
    #: planning attempts allowed per trajectory before giving up on filling all M
    attempts_per_trajectory: int = 3

    def __post_init__(self) -> None:
        if self.waypoints < 1 or self.attempts_per_trajectory < 1:
            raise ValueError(
                f"need waypoints >= 1 and attempts_per_trajectory >= 1, got "
                f"{self.waypoints}, {self.attempts_per_trajectory}"
            )


@dataclass(frozen=True, eq=False)
class ExperienceGraph:
    """G_exp: interior waypoints of M trajectories with end-effector poses (Sec. V-A).

    Its out-edges (made with the problem's start and goal in `task_model`) go from waypoint
    (t_Ai, pi_A(t_Ai)) to, in every trajectory B, the waypoint of smallest time strictly later
    than t_Ai (the paper allows t_Bk - t_Ai >= 0; strictly later makes G a DAG).
    """

    #: joint configuration per node, shape (N, 8)
    configs: np.ndarray
    #: normalised time in (0, 1) per node, shape (N,)
    times: np.ndarray
    #: source trajectory of each node, shape (N,)
    trajectory_ids: np.ndarray
    #: end-effector position per node, metres, shape (N, 3)
    positions: np.ndarray
    #: end-effector rotation per node, shape (N, 3, 3)
    rotations: np.ndarray
    #: the planned trajectories the nodes come from, shape (M, T+1, 8)
    trajectories: np.ndarray
    #: how far each trajectory is from meeting the observed map's constraints (m; 0: met),
    #: shape (M,)
    shortfalls: np.ndarray

    def __post_init__(self) -> None:
        N = len(self.configs)
        shapes = {
            "times": (N,),
            "trajectory_ids": (N,),
            "positions": (N, 3),
            "rotations": (N, 3, 3),
            "shortfalls": (len(self.trajectories),),
        }
        for name, shape in shapes.items():
            if np.shape(getattr(self, name)) != shape:
                raise ValueError(
                    f"{name} must have shape {shape}, got {np.shape(getattr(self, name))}"
                )
        if N and not (np.all(self.times > 0) and np.all(self.times < 1)):
            raise ValueError(
                f"node times must lie in (0, 1), got {self.times.min()}..{self.times.max()}"
            )

    def to_npz_bytes(self) -> bytes:
        """The graph as the bytes of an .npz archive (the caller writes the file)."""
        buf = io.BytesIO()
        np.savez_compressed(buf, **{k: getattr(self, k) for k in _FIELDS})
        return buf.getvalue()

    @classmethod
    def from_npz_bytes(cls, data: bytes) -> ExperienceGraph:
        """A graph from the bytes of `to_npz_bytes` (an archive saved before graphs held
        failed attempts has no shortfalls: all its trajectories met the constraints)."""
        with np.load(io.BytesIO(data), allow_pickle=False) as z:
            arrays = {k: z[k] for k in _FIELDS if k in z.files}
        if "trajectories" in arrays and "shortfalls" not in arrays:
            arrays["shortfalls"] = np.zeros(len(arrays["trajectories"]))
        missing = [k for k in _FIELDS if k not in arrays]
        if missing:
            raise ValueError(f"npz archive lacks the arrays {missing}")
        return cls(**arrays)


_FIELDS = (
    "configs",
    "times",
    "trajectory_ids",
    "positions",
    "rotations",
    "trajectories",
    "shortfalls",
)


def at_times(trajectory: np.ndarray, times: np.ndarray) -> np.ndarray:
    """A uniformly timed trajectory (T+1, dof) at normalised times (m,) in [0, 1], interpolated."""
    steps = len(trajectory) - 1
    s = np.clip(times, 0.0, 1.0) * steps
    i = np.minimum(np.floor(s).astype(int), steps - 1)
    frac = (s - i)[:, None]
    return (1 - frac) * trajectory[i] + frac * trajectory[i + 1]


def discretise(trajectory: np.ndarray, waypoints: int) -> tuple[np.ndarray, np.ndarray]:
    """Interior waypoints (K, dof) of a uniformly timed trajectory at times k / (K + 1)."""
    times = np.arange(1, waypoints + 1) / (waypoints + 1)
    return times, at_times(trajectory, times)


class NoExperienceError(RuntimeError):
    """Every problem of G_exp failed: the world leaves the graph methods nothing to plan on."""


def build_experience_graph(
    plan: TrajectoryPlanner,
    ee_poses: EePoses,
    n_trajectories: int,
    cfg: ExperienceCfg,
    rng: np.random.Generator,
    near_miss: float,
) -> ExperienceGraph:
    """CreateGexp (Algorithm 1, line 2): M = n_trajectories trajectories of problems near the
    task's, by `plan`.

    Attempt j gets its own child generator; a failed attempt is replaced by the next j, up to
    M * attempts_per_trajectory attempts. Where fewer than M meet the constraints, the failed
    attempts that miss them by at most near_miss (m) follow, least shortfall first, up to M;
    NoExperienceError if that leaves none. The planner passes d_s, so that a near miss still
    keeps out of the map's voxels: held-out Stove worlds whose start or goal lies inside them
    had no G_exp, all 30 attempts 2-24 mm short, and the critic judges a candidate, not the map.
    Each trajectory is cut into cfg.waypoints interior waypoints (its start and goal are the
    task model's).
    """
    met: list[Attempt] = []
    short: list[Attempt] = []
    attempts = n_trajectories * cfg.attempts_per_trajectory
    for j in range(attempts):
        if len(met) == n_trajectories:
            break
        attempt = plan(j, np.random.default_rng(rng.integers(2**63)))
        if attempt.shortfall <= 0:
            met.append(attempt)
        elif attempt.shortfall <= near_miss:
            short.append(attempt)
    short.sort(key=lambda a: a.shortfall)
    kept = (met + short)[:n_trajectories]
    if not kept:
        raise NoExperienceError(
            f"no trajectory of G_exp came within {near_miss} m of the map's "
            f"constraints in {attempts} attempts"
        )
    return graph_of(
        np.stack([np.asarray(a.trajectory, dtype=float) for a in kept]),
        ee_poses,
        cfg.waypoints,
        np.array([a.shortfall for a in kept], dtype=float),
    )


def graph_of(
    trajectories: np.ndarray,
    ee_poses: EePoses,
    waypoints: int,
    shortfalls: np.ndarray | None = None,
) -> ExperienceGraph:
    """G_exp of trajectories (M, T+1, 8), each cut into `waypoints` interior waypoints, with their
    shortfalls (M,) from the map's constraints (default: all met)."""
    times, configs, ids = [], [], []
    for j, trajectory in enumerate(trajectories):
        t, q = discretise(trajectory, waypoints)
        times.append(t)
        configs.append(q)
        ids.append(np.full(len(t), j))
    configs_all = np.vstack(configs)
    positions, rotations = ee_poses(configs_all)
    return ExperienceGraph(
        configs=configs_all,
        times=np.concatenate(times),
        trajectory_ids=np.concatenate(ids),
        positions=np.asarray(positions, dtype=float),
        rotations=np.asarray(rotations, dtype=float),
        trajectories=np.asarray(trajectories, dtype=float),
        shortfalls=np.zeros(len(trajectories)) if shortfalls is None else shortfalls,
    )


def grown(graph: ExperienceGraph, trajectories: np.ndarray, ee_poses: EePoses) -> ExperienceGraph:
    """G_exp with more trajectories (R, T+1, 8) that meet the constraints, cut like its own; its
    nodes keep their indices."""
    waypoints = int(np.sum(graph.trajectory_ids == 0))
    return graph_of(
        np.concatenate([graph.trajectories, trajectories]),
        ee_poses,
        waypoints,
        np.concatenate([graph.shortfalls, np.zeros(len(trajectories))]),
    )


def experience_edges(
    times: np.ndarray, trajectory_ids: np.ndarray, start: int, goal: int
) -> tuple[np.ndarray, np.ndarray]:
    """Edges (src, dst) of G by the paper's rule with strictly later times.

    Node `start` has time 0 and `goal` time 1; both belong to every trajectory, so each node
    links to the next-later waypoint of every trajectory, or to the goal after its last one.
    """
    src, dst = [], []
    members = [
        np.flatnonzero(trajectory_ids == b) for b in np.unique(trajectory_ids[trajectory_ids >= 0])
    ]
    for u in [start, *np.flatnonzero(trajectory_ids >= 0)]:
        targets = set()
        for nodes in members:
            later = nodes[times[nodes] > times[u]]
            targets.add(int(later[np.argmin(times[later])]) if len(later) else goal)
        src.extend([int(u)] * len(targets))
        dst.extend(sorted(targets))
    return np.array(src, dtype=np.int64), np.array(dst, dtype=np.int64)


def task_model(
    graph: ExperienceGraph,
    start: np.ndarray,
    goal: np.ndarray,
    start_pose: np.ndarray,
    goal_pose: np.ndarray,
    make_features: Callable[[np.ndarray], FeatureMap],
    length_weight: float,
    switch_cost: float = 0.0,
    edge_cells: EdgeCells | None = None,
) -> TaskModel:
    """CreateTaskModel (Algorithm 1, line 3): G_exp plus the problem's start and goal.

    start_pose and goal_pose are the end effector's (4, 4) poses there; make_features fits a
    feature set to the nodes' end-effector positions (n, 3); edge_cells, if given, gives the
    workspace-cell activations of each edge's joint-space motion (the segment likelihood's).
    """
    N = len(graph.configs)
    s, g = N, N + 1
    positions = np.vstack([graph.positions, start_pose[None, :3, 3], goal_pose[None, :3, 3]])
    rotations = np.concatenate([graph.rotations, start_pose[None, :3, :3], goal_pose[None, :3, :3]])
    configs = np.vstack([graph.configs, start, goal])
    times = np.concatenate([graph.times, [0.0, 1.0]])
    ids = np.concatenate([graph.trajectory_ids, [-1, -1]])
    src, dst = experience_edges(times, ids, s, g)
    fmap = make_features(positions)
    return TaskModel(
        positions=positions,
        rotations=rotations,
        configs=configs,
        times=times,
        src=src,
        dst=dst,
        features=fmap(positions[src], positions[dst]),
        feature_names=fmap.names,
        edge_length=np.linalg.norm(configs[dst] - configs[src], axis=1),
        length_weight=length_weight,
        start=s,
        goal=g,
        trajectory_ids=ids,
        switch_cost=switch_cost,
        cells=None if edge_cells is None else edge_cells(configs[src], configs[dst]),
        trajectories=graph.trajectories,
    )
