"""Algorithm 1 of the paper: guidance search, guided motion, critique, reward update, repeated.

The loop is generic in three parts so that BLIND and its baselines share it: the task model
(graph or grid), the motion generator that follows a guidance path (Guided TrajOpt or the
Cartesian planner) and the reward learner (BIRL, constant penalties, random weights).
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from enum import StrEnum
from typing import Protocol

import numpy as np

from blind_engine.learning.learners import RewardLearner
from blind_engine.loop.config import BlindCfg
from blind_engine.loop.critique import Accept, Candidate, Critic, Critique
from blind_engine.loop.guidance import RankedPath, bellman_ford_path, ranked_paths
from blind_engine.task.model import TaskModel


@dataclass(frozen=True, eq=False)
class Motion:
    """A trajectory produced from a guidance path, cut into one segment per path edge."""

    success: bool
    status: str
    #: joint-space waypoints, shape (T+1, 8)
    trajectory: np.ndarray
    #: (start_step, end_step) of each edge of the guidance path
    segment_steps: tuple[tuple[int, int], ...]
    #: end-effector position at each waypoint, metres, shape (T+1, 3)
    ee_positions: np.ndarray
    #: per guidance target (interior path node), whether the motion reached it
    targets_met: tuple[bool, ...]


class Grower(Protocol):
    """Plans new trajectories into G_exp when its paths run out (`blind_engine.methods.growth`)."""

    def grow(
        self, model: TaskModel, learner: RewardLearner, rng: np.random.Generator
    ) -> tuple[TaskModel, int] | None:
        """The task model on the grown G_exp and the trajectories added, or None if none was."""
        ...


class PathFollower(Protocol):
    """GuidedTrajOpt (Algorithm 1, line 6) or another way to follow a guidance path."""

    def follow(self, model: TaskModel, path: tuple[int, ...], rng: np.random.Generator) -> Motion:
        """A motion from the model's start to its goal configuration through the path's poses."""
        ...


@dataclass(frozen=True, eq=False)
class IterationRecord:
    """What happened in one iteration of Algorithm 1."""

    #: 1-based query number
    iteration: int
    #: reward weights used for the guidance search, (k,), or None (PBLIND, TRAJOPT)
    weights: np.ndarray | None
    #: guidance path P as node indices (empty for TRAJOPT)
    path: tuple[int, ...]
    #: the critic's labels per segment, or None when it accepted
    labels: tuple[bool, ...] | None
    #: status of the motion generator
    planner_status: str
    #: per guidance target, whether the motion reached it
    targets_met: tuple[bool, ...]
    #: CPU seconds of this process spent in the guidance search (CPU rather than wall time, so
    #: that figures hold on a shared machine)
    guidance_time: float
    #: CPU seconds spent in Guided TrajOpt (or the Cartesian planner)
    planning_time: float
    #: CPU seconds spent learning from this iteration's critique (BIRL), 0 when accepted
    learning_time: float
    #: motions planned for this candidate (the segment likelihood tries the next-ranked path
    #: when a motion is less likely good than its path promised)
    planned: int = 1
    #: trajectories added to G_exp before this candidate
    grown: int = 0
    #: the segment likelihood's log P(every segment good) of the candidate as planned, or None
    log_safe: float | None = None


class EpisodeEnd(StrEnum):
    """How an episode ended."""

    #: the critic approved a candidate
    ACCEPTED = "accepted"
    #: the critic did not approve any of budget candidates
    BUDGET_SPENT = "budget spent"
    #: a one-shot method's only candidate was rejected (TRAJOPT)
    REJECTED = "rejected"


def teaching_effort(success: bool, shown: int, budget: int) -> int:
    """Candidates shown until approval; a failure counts as the whole budget (the paper's rule,
    Sec. VI-A: a problem "is considered a failure if it requires the human to critique more
    than 20 trajectories")."""
    return shown if success else budget


@dataclass(frozen=True, eq=False)
class EpisodeResult:
    """Outcome of one method on one problem with one critic."""

    success: bool
    #: how it ended, as a code
    end: EpisodeEnd
    #: how it ended, in words
    status: str
    #: `teaching_effort(success, shown, budget)`; None for a method without a critic (TRAJOPT)
    teaching_effort: int | None
    #: the approved trajectory, (T+1, 8), or None
    trajectory: np.ndarray | None
    #: joint-space length of the approved trajectory, rad (torso in m), or None
    path_length: float | None
    #: one record per candidate shown
    records: tuple[IterationRecord, ...]
    #: method name (blind_engine.methods.METHOD_NAMES)
    method: str
    #: feature set of the reward
    features: str
    #: the task model at the end (grown, if experience grew) and the learned reward of its edges
    #: (E,) at the end, for learners whose reward is not w . phi (the segment likelihood's
    #: posterior mean log P(good)); None otherwise
    model: TaskModel | None = None
    final_reward: np.ndarray | None = None
    #: why a graph method ran on the workspace grid (no G_exp could be planned), or None
    fallback: str | None = None


def path_length(trajectory: np.ndarray) -> float:
    """Joint-space length sum_t ||q_{t+1} - q_t||."""
    return float(np.linalg.norm(np.diff(trajectory, axis=0), axis=1).sum())


class BlindEpisode:
    """Algorithm 1 (lines 4-12) as a resumable session: `propose`, then `tell` the verdict.

    `run` drives it with a Critic; a service can instead call propose/tell as messages arrive.
    `fallback` says why a graph method's model is the workspace grid (no G_exp), if it is.
    """

    def __init__(
        self,
        model: TaskModel,
        follower: PathFollower,
        learner: RewardLearner,
        cfg: BlindCfg,
        rng: np.random.Generator,
        method: str = "blind",
        grower: Grower | None = None,
        fallback: str | None = None,
    ) -> None:
        self.model, self.follower, self.learner = model, follower, learner
        self.cfg, self.rng, self.method, self.grower = cfg, rng, method, grower
        self.fallback = fallback
        self.records: list[IterationRecord] = []
        self._pending: tuple[Candidate, tuple[int, ...], Motion, dict] | None = None
        self._outcome: EpisodeResult | None = None
        self._growths = 0

    @property
    def done(self) -> bool:
        """Whether the episode has ended (accepted or out of budget)."""
        return self._outcome is not None

    def propose(self) -> Candidate:
        """GuidanceSearch and the guided motion (lines 5-6): the next candidate to review."""
        if self.done or self._pending is not None:
            raise RuntimeError(
                f"propose() needs a running episode with no candidate awaiting review "
                f"(done={self.done}, pending={self._pending is not None})"
            )
        t0 = time.process_time()
        if self._posterior:
            path, motion, notes = self._posterior_candidate()
        else:
            path = self.next_path()
            t1 = time.process_time()
            motion = self.follower.follow(self.model, path, self.rng)
            notes = {"guidance_time": t1 - t0, "planning_time": time.process_time() - t1}
        candidate = Candidate(
            iteration=len(self.records) + 1,
            trajectory=motion.trajectory,
            segment_steps=motion.segment_steps,
            ee_positions=motion.ee_positions,
        )
        self._pending = (candidate, path, motion, notes)
        return candidate

    @property
    def _posterior(self) -> bool:
        """Whether the learner has posterior samples to rank paths by (PosteriorLearner)."""
        return hasattr(self.learner, "sample_rewards")

    def next_path(self) -> tuple[int, ...]:
        """The guidance path GuidanceSearch picks from what has been learned so far (under a
        posterior the top-ranked one not shown before, before any growth of G_exp), without
        planning its motion."""
        if self._posterior:
            ranked = ranked_paths(self.model, self.learner)
            return (self._unshown(ranked) or ranked)[0].path
        return bellman_ford_path(self.model, self.learner.reward(self.rng))

    def _unshown(self, ranked: list[RankedPath]) -> list[RankedPath]:
        """The ranked paths not shown before, compared by their interior nodes (which keep their
        indices when G_exp grows): a shown path's motion was rejected, and Guided TrajOpt would
        plan the same motion from it again."""
        shown = {record.path[1:-1] for record in self.records}
        return [option for option in ranked if option.path[1:-1] not in shown]

    def _posterior_candidate(self) -> tuple[tuple[int, ...], Motion, dict]:
        """Active choice under a posterior: paths not shown before ranked by their probability
        that every segment is good; G_exp grown first when every ranked path has been shown or
        even the best is unlikely good; the motions of up to cfg.tries paths planned until one
        is as likely good as its path promised (within verify_ratio); the likeliest motion
        planned is the candidate. A shown path is shown again only when G_exp cannot grow."""
        c, learner = self.cfg, self.learner
        t0 = time.process_time()
        ranked = ranked_paths(self.model, learner)
        options = self._unshown(ranked)
        grown, t_grow = 0, 0.0
        if (
            self.grower is not None
            and self.records
            and self._growths < c.max_growths
            and (not options or options[0].log_safe < np.log(max(c.grow_below, 1e-300)))
        ):
            t1 = time.process_time()
            result = self.grower.grow(self.model, learner, self.rng)
            t_grow = time.process_time() - t1
            self._growths += 1
            if result is not None:
                self.model, grown = result
                learner.rebase(self.model)
                ranked = ranked_paths(self.model, learner)
                options = self._unshown(ranked)
        guidance = time.process_time() - t0 - t_grow
        best, planned, t1 = None, 0, time.process_time()
        for option in (options or ranked)[: c.tries]:
            motion = self.follower.follow(self.model, option.path, self.rng)
            planned += 1
            log_safe = learner.motion_score(motion.trajectory, motion.segment_steps)
            if best is None or log_safe + option.fixed > best[2] + best[3]:
                best = (option.path, motion, log_safe, option.fixed)
            if log_safe >= option.log_safe + np.log(c.verify_ratio):
                break
        assert best is not None
        notes = {
            "guidance_time": guidance,
            "planning_time": time.process_time() - t1 + t_grow,
            "planned": planned,
            "grown": grown,
            "log_safe": best[2],
        }
        return best[0], best[1], notes

    def tell(self, verdict: Accept | Critique) -> None:
        """Take the critic's verdict on the pending candidate (lines 7-11)."""
        if self._pending is None:
            raise RuntimeError("tell() needs a candidate from propose() first")
        candidate, path, motion, notes = self._pending
        weights = self.learner.weights()
        t_learn, labels = 0.0, None
        if isinstance(verdict, Critique):
            verdict.check(candidate)
            labels = verdict.labels
            t0 = time.process_time()
            self.learner.learn(
                self.model.edge_ids(path),
                np.array(labels),
                self.rng,
                trajectory=motion.trajectory,
                segment_steps=motion.segment_steps,
            )
            t_learn = time.process_time() - t0
        elif not isinstance(verdict, Accept):
            raise TypeError(f"a verdict is Accept or Critique, got {type(verdict).__name__}")
        self._pending = None
        self.records.append(
            IterationRecord(
                iteration=candidate.iteration,
                weights=weights,
                path=path,
                labels=labels,
                planner_status=motion.status,
                targets_met=motion.targets_met,
                learning_time=t_learn,
                **notes,
            )
        )
        if labels is None:
            status = f"accepted at query {candidate.iteration}"
            self._finish(EpisodeEnd.ACCEPTED, status, motion.trajectory)
        elif candidate.iteration >= self.cfg.budget:
            status = f"not accepted within the budget of {self.cfg.budget}"
            self._finish(EpisodeEnd.BUDGET_SPENT, status, None)

    def _finish(self, end: EpisodeEnd, status: str, trajectory: np.ndarray | None) -> None:
        success = end is EpisodeEnd.ACCEPTED
        if self.fallback is not None:
            status = f"{status}, on the workspace grid ({self.fallback})"
        self._outcome = EpisodeResult(
            success=success,
            end=end,
            status=status,
            teaching_effort=teaching_effort(success, len(self.records), self.cfg.budget),
            trajectory=trajectory,
            path_length=None if trajectory is None else path_length(trajectory),
            records=tuple(self.records),
            method=self.method,
            features=self.cfg.features,
            model=self.model,
            final_reward=self.learner.log_good() if hasattr(self.learner, "log_good") else None,
            fallback=self.fallback,
        )

    def result(self) -> EpisodeResult:
        """The outcome; raises RuntimeError while the episode is still running."""
        if self._outcome is None:
            raise RuntimeError(f"episode still running after {len(self.records)} queries")
        return self._outcome

    def run(self, critic: Critic) -> EpisodeResult:
        """Propose and review until the critic accepts or the budget is spent."""
        while not self.done:
            self.tell(critic.review(self.propose()))
        return self.result()
