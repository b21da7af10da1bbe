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

`mass` is the world's cube mass (kg, traced): each engine gives every world its own. Where the
scene has sensors (a task's addition, e.g. the place task's touch sensor under the cube), the
returned Physics carries each sensor's largest reading over the call's physics steps
(`Physics.sensed`): a contact's peak lasts a few milliseconds, far less than a control period.
Engines: "mjx" (`engine_mjx.MjxEngine`: MJX, everything in one XLA program, the GPU engine) and
"mujoco" (`engine_mujoco.MujocoEngine`: C MuJoCo on the CPU's threads, called from inside the
jitted program). Each is imported only when chosen, so a C MuJoCo run never loads MJX.

Each engine class declares what the trainer must know of it (`Engine`): its name and how many
devices one process may give it (`devices_per_process`: C MuJoCo steps a process's worlds
through one pool of host models on that host's threads, so 1; MJX any). `ENGINES` is read from
the registry below, the one place an engine is named: adding one is its module and a line.
"""

from __future__ import annotations

from typing import Any, ClassVar, Protocol


class Engine(Protocol):
    """The engine contract (the module docstring): what the environment and the trainer use."""

    name: ClassVar[str]  # its env.engine name
    devices_per_process: ClassVar[int | None]  # the most devices one process may give it

    @classmethod
    def create(cls, robot) -> Engine: ...

    def run(self, mass, phys, ctrl) -> Any: ...

    def run_closed(self, mass, phys, steps: int, control) -> Any: ...


def _mjx() -> type[Engine]:
    from vicjax.env.engine_mjx import MjxEngine

    return MjxEngine


def _mujoco() -> type[Engine]:
    from vicjax.env.engine_mujoco import MujocoEngine

    return MujocoEngine


_REGISTRY = {"mjx": _mjx, "mujoco": _mujoco}  # name -> the engine class, imported when asked
ENGINES = tuple(_REGISTRY)


def engine_class(name: str) -> type[Engine]:
    """The engine class called `name` (ValueError naming env.engine for another name)."""
    if name not in _REGISTRY:
        raise ValueError(f"env.engine must be one of {list(ENGINES)}, got {name!r}")
    cls = _REGISTRY[name]()
    assert cls.name == name, (cls, name)
    return cls


def make(name: str, robot) -> Engine:
    """The engine called `name` for a loaded scene (`vicjax.robot.Robot`)."""
    return engine_class(name).create(robot)
