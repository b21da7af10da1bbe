"""The place task (env.task = "place", issue 34): a grasped cube of unknown mass is carried to
hover above a target on the table, set down on it, released, and left there.

Owns everything that is the task's own: its addition to the scene (a touch sensor under the
cube, so the engines report the table's push on it), its episode (start, target, the law's
setpoint and the fingers over the episode's five stages), its success and its reward terms.
It is registered by one line in `vicjax.env.tasks` and nothing else names it.

Why stiffness should vary here. Hovering within success_dist of the point above the target
with a cube of mass m needs K_z >= m g / success_dist (about 3.9 kN/m at 4 kg and 1 cm). The
set-down presses the cube into the table with K_z place_depth on top of its weight (the
setpoint ends place_depth below the resting point, so the cube surely lands), and the table's
push may exceed the weight by at most force_limit (at 1 cm and 20 N, K_z below about 2 kN/m),
the landing's impact on top of that. No single K_z does both for a heavy cube.

The episode's stages (fractions of env.episode_steps, `STAGES`; with 50 steps: 0-14, 15-29,
30-34, 35-39, 40-49):
1. hover: x_d CARRY above the target (the cube starts CARRY above a spawn point, grasped);
2. set down: x_d ramps down in equal steps to place_depth below the resting point (the TCP at
   the cube's centre on the table), a few cm/s, so that the landing is a touch and not a drop;
3. press: x_d stays there;
4. release: the fingers open, x_d at the resting point;
5. retreat: x_d RETREAT above the resting point, the fingers open.
A step counts towards "held" (`within`) in the hover when the TCP is within success_dist of x_d,
and from the set-down on when the cube rests on the table (its centre within REST_TOL of its
resting height, so a bounce breaks it) within success_dist of the target in x and y, and the
table's push has never exceeded the weight by more than force_limit. Held at the end is
therefore: put down gently, in place, let go, and left there for the last hold_steps steps.
The target is drawn in the cube's spawn box every episode (env.goal is not read).

This file is also the pattern for a new task: a class (here on `LiftTask`) that declares its
`name`, `summary` (what env.task = name means, in a line), `phase`, `judged_by`,
`runs_to_time_limit` and `comparison`; its scene `additions`; its
own traced `settings` (`SETTINGS`: default, range, meaning; the config's [task] section, read
by the step from `EnvParams.task`); and the hooks it changes (`start`, `setpoint`, `fingers`,
`dropped`, `contact`, `within`, `reward`). Then one line in `vicjax.env.tasks._REGISTRY`, a
config under experiments/, and its tests; nothing else names it.
"""

from __future__ import annotations

import dataclasses
from typing import ClassVar

import jax.numpy as jnp

from vicjax import dynamics as dyn
from vicjax import robot
from vicjax.env import arm
from vicjax.env.arm import Rig
from vicjax.env.tasks import (
    CUBE_SPAWN_HIGH,
    CUBE_SPAWN_LOW,
    LiftTask,
    Setting,
    Start,
    precision_reward,
    settings_params,
    uniform,
)
from vicjax.env.types import EnvConfig, EnvParams, Physics

CARRY = 0.06  # m, the start's and the hover's height above the resting point
RETREAT = 0.05  # m above the resting point, once released
# fractions of the episode where the set-down (a ramp down), the press, the release and the
# retreat begin
STAGES = (0.3, 0.6, 0.7, 0.8)
REST_TOL = 0.003  # m: the cube rests when its centre is this close to resting height
TOUCH = "cube_touch"  # the sensor under the cube
# Its slab is 3 mm larger than the cube's bottom face on every side (a box on a plane touches at
# its corners) and 3 mm thick each way, so the pads (which end 5 mm above the bottom) never
# touch inside it.
TOUCH_MARGIN, TOUCH_HALF_THICK = 0.003, 0.003


# The task's own settings (the config's [task] section, `EnvParams.task`)
SETTINGS = {
    "place_depth": Setting(0.01, 0.0, 0.1, "m the set-down's setpoint lies below the cube's "
                           "resting point"),
    "force_limit": Setting(20.0, 0.0, 1e4, "N the table's push on the cube may exceed its "
                           "weight (held needs it)"),
    "force_cost": Setting(1.0, 0.0, 1e6, "cost per step per N of the push beyond weight + "
                          "force_limit"),
}  # fmt: skip
PlaceParams = settings_params("PlaceParams", SETTINGS)


def _touch(spec) -> None:
    robot.add_touch_under(spec, "cube", TOUCH, TOUCH_MARGIN, TOUCH_HALF_THICK)


@dataclasses.dataclass(frozen=True, eq=False)
class PlaceTask(LiftTask):
    """Carry, set down, release (the module docstring). judged by its return, as the precision
    lift: the return pays for the hover, the placement, the stiffness and the contact force."""

    steps: int = 50  # env.episode_steps: the stages' boundaries are fractions of it
    name: ClassVar[str] = "place"
    summary: ClassVar[str] = "carry, set down gently on a target, release (vicjax.env.place)"
    judged_by: ClassVar[tuple[str, ...]] = ("reward",)
    runs_to_time_limit: ClassVar[bool] = True
    comparison: ClassVar[str] = "return"
    additions: ClassVar = staticmethod(_touch)
    settings: ClassVar = SETTINGS
    Params: ClassVar = PlaceParams

    @classmethod
    def from_config(cls, cfg: EnvConfig):
        return cls(goal_mode=cfg.goal, steps=cfg.episode_steps)

    def bounds(self) -> tuple[int, int, int, int]:
        """The first step of the set-down, the press, the release and the retreat."""
        return tuple(int(round(f * self.steps)) for f in STAGES)

    def start(self, env: Rig, keys, cube, dtype) -> Start:
        r = env.robot
        lifted = cube.at[2].add(CARRY)
        q, qpos = arm.grasped(r, lifted, env.cfg.reset_ik_iters)
        target = uniform(keys.goal, CUBE_SPAWN_LOW, CUBE_SPAWN_HIGH, dtype)
        rest = jnp.concatenate([target, jnp.full((1,), r.cube_half, dtype)])
        return Start(qpos, q, rest, jnp.zeros((), dtype), rest[2])

    def setpoint(self, goal, t, params: EnvParams):
        down, press, release, retreat = self.bounds()
        # the set-down: a ramp from the hover to place_depth below the rest, reached at `press`
        frac = jnp.clip((t - down + 1) / (press - down), 0.0, 1.0)
        depth = params.task.place_depth
        ramp = CARRY + frac * (-depth - CARRY)
        late = jnp.where(t < release, -depth, jnp.where(t < retreat, 0.0, RETREAT))
        dz = jnp.where(t < down, CARRY, jnp.where(t < press, ramp, late))
        return goal.at[2].add(jnp.asarray(dz, goal.dtype))

    def fingers(self, env: Rig, d: Physics, t) -> Physics:
        r = env.robot
        opening = jnp.where(t >= self.bounds()[2], r.finger_open, 0.0).astype(d.ctrl.dtype)
        return d._replace(ctrl=d.ctrl.at[r.finger_act].set(opening))

    def dropped(self, env: Rig, d: Physics, tcp, t, params: EnvParams):
        held = super().dropped(env, d, tcp, t, params)
        return held & (t < self.bounds()[2])  # let go of on purpose from the release on

    @staticmethod
    def contact(env: Rig, d: Physics, mass):
        """N by which the table's push on the cube exceeded its weight at the step's peak."""
        push = d.sensed[robot.sensor_adr(env.robot, TOUCH)]
        return push - mass * dyn.GRAVITY

    def within(self, env: Rig, d: Physics, goal, diff, t, peak_force, params: EnvParams):
        r = env.robot
        force_ok = peak_force <= params.task.force_limit
        hover = jnp.linalg.norm(diff) <= params.success_dist
        cube = d.qpos[r.cube_qpos[:3]]
        off = cube - goal  # goal: the cube's centre resting on the target
        placed = (jnp.linalg.norm(off[:2]) <= params.success_dist) & (jnp.abs(off[2]) <= REST_TOL)
        return jnp.where(t < self.bounds()[0], hover, placed & force_ok)

    @staticmethod
    def reward(diff, arrived, near, stiffness, force, params: EnvParams):
        """precision_reward's three terms (distance to x_d, a bonus per step that counts towards
        held, the stiffness cost) and a fourth, contact: -force_cost per N by which the table's
        push exceeded the weight by more than force_limit."""
        over = jnp.maximum(force - params.task.force_limit, 0.0)
        return precision_reward(diff, near, stiffness, params) - params.task.force_cost * over
