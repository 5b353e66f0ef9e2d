"""The Red Room domain (Section 7, Figure 14, Table 2 of the paper) simulated in pybullet.

A uBot-like mobile manipulator in a 355 cm x 245 cm room must press a button, then pull a
handle (which opens a door in the east wall), drive through the door and press a switch in the
compartment behind it. It learns to sequence its innate controllers by exploration and value
iteration (:func:`learn_task`), then the learned controller sequence is executed from perturbed
start poses and logged at 8 Hz (:func:`record_demonstrations`) to give CST demonstrations that
segment into the 10 skills of Table 2 (:data:`EXPECTED_SKILLS`).

Typical use::

    from cst_bayes.domains.red_room import learn_task, record_demonstrations, declared_ranges

    result = learn_task(seed=0)
    demos = record_demonstrations(n=5, seed=0, policy=result.policy)

The whole experiment (learning, demonstrations, CST segmentation and merging, replay of the
skills from perturbed starts, outputs) is :func:`cst_bayes.domains.red_room.experiment.run`
(``./run demo``, ``cst-bayes red-room``); the replay is :mod:`.replay`, the CST configuration
:mod:`.config`, and docs/red_room.md gives the settings and why.

Everything runs headless (pybullet DIRECT) and is deterministic given the seeds.
"""

from cst_bayes.domains.red_room.controllers import (
    CONTROLLERS,
    HAND_LABELS,
    HAND_PRIMITIVES,
    ControllerResult,
    run_controller,
)
from cst_bayes.domains.red_room.learning import (
    OPTIMAL_POLICY,
    AbstractState,
    LearningResult,
    TransitionModel,
    abstract_state,
    applicable,
    learn_task,
)
from cst_bayes.domains.red_room.recorder import (
    EXPECTED_SKILLS,
    DemonstrationFailed,
    declared_ranges,
    perturbed_start_poses,
    record_demonstration,
    record_demonstrations,
    run_policy,
    run_until_skill,
    skill_of,
    skill_sequence,
)
from cst_bayes.domains.red_room.render import draw_room, render_array, render_image
from cst_bayes.domains.red_room.room import OBJECT_SPECS, OBJECTS, START_POSE, ObjectSpec
from cst_bayes.domains.red_room.sim import (
    ACTION_COLUMNS,
    COLUMNS,
    CONTROL_HZ,
    FEATURE_COLUMNS,
    RedRoom,
    TaskState,
)

__all__ = [
    "RedRoom", "TaskState", "learn_task", "LearningResult", "AbstractState", "TransitionModel",
    "abstract_state", "applicable", "OPTIMAL_POLICY", "record_demonstrations",
    "record_demonstration", "run_policy", "run_until_skill", "declared_ranges",
    "perturbed_start_poses",
    "EXPECTED_SKILLS", "skill_of", "skill_sequence", "DemonstrationFailed", "render_image",
    "render_array", "draw_room", "OBJECTS", "OBJECT_SPECS", "ObjectSpec", "START_POSE",
    "COLUMNS", "FEATURE_COLUMNS", "ACTION_COLUMNS", "CONTROL_HZ", "CONTROLLERS",
    "HAND_PRIMITIVES", "HAND_LABELS", "ControllerResult", "run_controller",
]
