"""The RatChat baseline agent: RatSLAM builds the experience map, a concept learner names places.

It plays ``ratsim/RoomLabeling-v0`` through the public env API only: each observation's
odometry and camera image go to :class:`ratslam.system.RatSLAM`; during learning phases
the teacher's label is stored with the active experience; when a recognition phase
begins the concept network is trained (eq. 7, the config's epochs) on every label taught
so far, with inputs from the current map (the paper's incremental teaching: section 1, then
sections 1 and 2). In recognition phases the action is the network's recall (or
'uncertain' by the 2/3 rule; a learner that answers such steps along its trajectory gets
the phase's steps so far through the recall's ``carry``, restarted each phase). In learning
phases it repeats the teacher's label.

Beside its own answers it keeps what the plain baseline (the label of the nearest
labelled experience) would have answered, and after each training the network's and
the baseline's labels for every step of the learning phase just taught, so a benchmark
can score the paper's learning-phase accuracy. The map's links go to the learner with
the positions (used when its zones are measured along the links), and with each step the
robot's map offset from its active experience (its odometry since entering it; used when
the learner centres zones on the robot).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Mapping, Sequence

import numpy as np

from ratslam.concepts import ConceptConfig, ConceptLearner, NearestLabelBaseline

PHASE_KINDS = ("learning", "recognition", "learning", "recognition")


@dataclass(frozen=True)
class RatChatAgentConfig:
    """The agent's parts: a RatSLAM preset (plus overrides) and the concept learner."""

    slam_preset: str = "indoor"
    slam_overrides: Mapping[str, Any] | None = None
    concepts: ConceptConfig = field(default_factory=ConceptConfig)
    seed: int = 0


class RatChatAgent:
    """RatSLAM + RatChat concept learner; ``act(observation) -> action``."""

    def __init__(self, concepts: Sequence[str], config: RatChatAgentConfig | None = None) -> None:
        self.config = config or RatChatAgentConfig()
        self.concepts = tuple(concepts)
        self.uncertain_action = len(self.concepts)
        self.reset()

    def reset(self) -> None:
        """Forget everything: a new map, an untrained network, no labels."""
        from ratslam.config import load_config
        from ratslam.system import RatSLAM

        cfg = self.config
        self.slam = RatSLAM(load_config(cfg.slam_preset, overrides=cfg.slam_overrides))
        self.learner = ConceptLearner(cfg.concepts, concepts=self.concepts, seed=cfg.seed)
        self.baseline = NearestLabelBaseline()
        self.time = 0.0
        self.step = 0
        self.phase = 0
        self.trained_sections: list[int] = []
        self.experiences: list[int] = []      # active experience per step
        self.offsets: list[np.ndarray] = []   # map (dx, dy) from the active experience to the robot, per step
        self._seen: set[int] = set()          # experiences active at an earlier step
        self._entered, self._made_here = -1, False
        self.phases: list[int] = []           # phase index per step
        self.labels: list[str | None] = []    # the agent's answer per step (None = uncertain)
        self.teacher_labels: list[str | None] = []  # the teacher's label per step (None: none)
        self.baseline_labels: list[str | None] = []
        self.learning_labels: dict[int, list[str | None]] = {}        # phase -> network relabel
        self.learning_baseline_labels: dict[int, list[str | None]] = {}
        self.training_reports: list = []
        self.carry = None                     # the learner's outputs accumulated along this phase

    # -- the map -----------------------------------------------------------------------
    def positions(self) -> np.ndarray:
        """Map (x, y) of every experience, indexed by experience id."""
        return np.asarray(self.slam.experience_map.poses, float)[:, :2]

    def links(self) -> np.ndarray:
        """The map's active links as an ``L x 2`` array of experience ids."""
        links = self.slam.experience_map.links()
        return np.column_stack([links["src"], links["dst"]]).astype(np.int64)

    def offset(self, experience: int) -> np.ndarray:
        """Map (dx, dy) from the active experience to the robot, where the robot made that experience.

        On the pass that made an experience the robot entered it at its own position, so its
        odometry since then places it inside the experience. An experience re-entered later
        was entered wherever the pose cells reached its zone: there the offset is 0 (the robot
        is taken to be at the experience); measured on office-rooms, the re-entry offsets
        (0.3-0.5 m, from the pose cells) lost more steps than they won.
        """
        emap = self.slam.experience_map
        if experience != self._entered:
            self._entered, self._made_here = experience, experience not in self._seen
            self._seen.add(experience)
        if emap.current < 0 or not self._made_here:
            return np.zeros(2)
        return emap.robot_pose()[:2] - np.asarray(emap.poses, float)[emap.current, :2]

    def _perceive(self, observation: Mapping[str, np.ndarray]) -> int:
        v, omega, dt = (float(x) for x in np.asarray(observation["odometry"], float))
        if dt > 0:
            self.slam.on_odometry(v, omega, dt)
            self.time += dt
        image = np.asarray(observation["image"])
        if image.ndim == 3 and image.shape[2] == 1:
            image = image[:, :, 0]
        self.slam.on_image(image, self.time)
        return int(self.slam.active_experience)

    # -- teaching ----------------------------------------------------------------------
    def _train_and_relabel(self) -> None:
        """Train on every label so far; relabel the learning phase that just ended."""
        positions, links = self.positions(), self.links()
        report = self.learner.train(positions, links=links)
        self.training_reports.append(report)
        learned_phase = self.phase - 1
        steps = [k for k, p in enumerate(self.phases) if p == learned_phase]
        ids = np.asarray([self.experiences[k] for k in steps], dtype=np.int64)
        offsets = np.asarray([self.offsets[k] for k in steps], float).reshape(-1, 2)
        self.learning_labels[learned_phase] = list(self.learner.recall(positions, ids, links=links,
                                                                       offsets=offsets).labels) \
            if ids.size else []
        self.learning_baseline_labels[learned_phase] = list(self.baseline.predict(positions, ids)) \
            if ids.size else []
        self.trained_sections.append(learned_phase // 2 + 1)

    def act(self, observation: Mapping[str, Any]) -> int:
        """Perceive one step and return the label action for it."""
        experience = self._perceive(observation)
        phase = int(observation["phase"])
        if phase != self.phase:
            self.phase = phase
            self.carry = None
            if PHASE_KINDS[phase] == "recognition" and self.learner.n_examples:
                self._train_and_relabel()
        label_index = int(observation["label"])
        self.experiences.append(experience)
        self.offsets.append(self.offset(experience))
        self.phases.append(phase)
        self.step += 1
        taught = PHASE_KINDS[phase] == "learning" and 0 <= label_index < len(self.concepts)
        self.teacher_labels.append(self.concepts[label_index] if taught else None)
        if taught:
            name = self.concepts[label_index]
            self.learner.add_examples([experience], [name], offsets=[self.offsets[-1]])
            self.baseline.add_examples([experience], [name])
            self.labels.append(name)
            self.baseline_labels.append(name)
            return label_index
        positions = self.positions()
        recall = self.learner.recall(positions, [experience], links=self.links(), offsets=[self.offsets[-1]],
                                     carry=self.carry)
        self.carry = recall.carry
        answer = recall.labels[0] if self.learner.n_examples else None
        self.labels.append(answer)
        self.baseline_labels.append(self.baseline.predict(positions, [experience])[0])
        return self.uncertain_action if answer is None else self.concepts.index(answer)
