"""The physics engines the environment steps its worlds with, chosen by name (`env.engine`,
SPEC section 6), the way Brax's `PipelineEnv` picks a physics pipeline.

Owns the choice of engine by name and the engine contract (the world's state it steps is
`vicjax.env.types.Physics`: qpos, qvel, ctrl; with the scene's warm start disabled and no
activations, that is all either engine needs to go on). An engine steps ONE world (the
environment vmaps it; a batched engine sees the whole batch at once):

- `run(mass, phys, ctrl) -> Physics`: len(ctrl) physics steps, ctrl[i] applied during step i
  (open loop: the admittance interfaces' servo targets over a control period);
- `run_closed(mass, phys, steps, control) -> Physics`: `steps` physics steps, each applying
  `control(phys)` computed from that step's own state (the torque law).

`mass` is the world's cube mass (kg, traced): each engine gives every world its own. Engines:
"mjx" (`engine_mjx.MjxEngine`: MJX, everything in one XLA program, the GPU engine) and
"mujoco" (`engine_mujoco.MujocoEngine`: C MuJoCo on the CPU's threads, called from inside the
jitted program). Each is imported only when chosen, so a C MuJoCo run never loads MJX.
"""

from __future__ import annotations

from vicjax.env.types import ENGINES


def make(name: str, robot):
    """The engine called `name` for a loaded scene (`vicjax.robot.Robot`)."""
    if name == "mjx":
        from vicjax.env.engine_mjx import MjxEngine

        return MjxEngine.create(robot)
    if name == "mujoco":
        from vicjax.env.engine_mujoco import MujocoEngine

        return MujocoEngine.create(robot)
    raise ValueError(f"env.engine must be one of {list(ENGINES)}, got {name!r}")
