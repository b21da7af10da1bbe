"""The UR5 approach / lift / precision-lift environment (SPEC section 3), one package:

- `types`: `EnvConfig` (static), `EnvParams` (traced), `EnvState` with the world's `Physics`,
  `StepMetrics`, `Frame`, and the checks that tie fields together;
- `ur5`: `UR5Env`, the single-environment core (reset, control step, observation, reward,
  termination);
- `tasks`: what an episode is (approach, lift, precision lift) and the rewards;
- `arm`: what tasks, interfaces and the core need of the arm (grasp, TCP, the law's inputs,
  the payload feedforward), and `Rig`, what a task or an interface may read of the env;
- `interfaces`: how the law reaches the arm (the two admittance laws through the servos, the
  torque law);
- `engines`: the engine contract and the engines by name (`env.engine`);
- `engine_mjx`: MJX, every world inside the jitted program (the GPU engine);
- `engine_mujoco`: C MuJoCo on the CPU's threads, called from inside the jitted program;
- `batched`: `Environment`, the batched wrapper with the time limit and automatic resets.

Everything a user or another module needs is importable from here (`from vicjax import env`).
"""

from vicjax import kinematics
from vicjax.env.batched import Environment
from vicjax.env.engines import ENGINES, Engine, engine_class
from vicjax.env.interfaces import (
    AdmittanceInterface,
    ThesisCodeAdmittance,
    TorqueInterface,
    make_interface,
)
from vicjax.env.tasks import (
    CUBE_SPAWN_HIGH,
    CUBE_SPAWN_LOW,
    LIFT_HEIGHT,
    TASKS,
    THESIS_LIFT_GOAL_XY,
    UPPER_HIGH,
    UPPER_LOW,
    ApproachTask,
    LiftTask,
    PrecisionLiftTask,
    Start,
    make_task,
    precision_reward,
    task_class,
    task_classes,
    task_summary,
    thesis_reward,
)
from vicjax.env.types import (
    GOAL_MODES,
    LAWS,
    MASS_LIMIT,
    MAX_JOINT_SPEED,
    OBS_MODES,
    PHASES,
    SERVOS,
    WORKSPACE_HIGH,
    WORKSPACE_LOW,
    EnvConfig,
    EnvParams,
    EnvState,
    Frame,
    Physics,
    StepMetrics,
    check_config,
    check_mass_range,
)
from vicjax.env.ur5 import UR5Env, float_dtype

__all__ = [
    "CUBE_SPAWN_HIGH",
    "CUBE_SPAWN_LOW",
    "ENGINES",
    "GOAL_MODES",
    "LAWS",
    "LIFT_HEIGHT",
    "MASS_LIMIT",
    "MAX_JOINT_SPEED",
    "OBS_MODES",
    "PHASES",
    "SERVOS",
    "TASKS",
    "THESIS_LIFT_GOAL_XY",
    "UPPER_HIGH",
    "UPPER_LOW",
    "WORKSPACE_HIGH",
    "WORKSPACE_LOW",
    "AdmittanceInterface",
    "ApproachTask",
    "Engine",
    "EnvConfig",
    "EnvParams",
    "EnvState",
    "Environment",
    "Frame",
    "LiftTask",
    "Physics",
    "PrecisionLiftTask",
    "Start",
    "StepMetrics",
    "ThesisCodeAdmittance",
    "TorqueInterface",
    "UR5Env",
    "check_config",
    "check_mass_range",
    "engine_class",
    "float_dtype",
    "kinematics",
    "make_interface",
    "make_task",
    "task_class",
    "task_classes",
    "task_summary",
    "precision_reward",
    "thesis_reward",
]
