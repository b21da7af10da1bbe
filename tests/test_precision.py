"""The precision lift's definition (issue 13) without MuJoCo compilation: its reward terms,
the rules that tie it to the lift and to episodes that run to the limit, its experiment
configs against the physics they rely on, and the constant-K grid's bookkeeping."""

from pathlib import Path

import _bench
import jax.numpy as jnp
import numpy as np
import pytest

from vicjax import config as vcfg
from vicjax import env as E

ROOT = Path(__file__).resolve().parents[1]
PRECISION = sorted((ROOT / "experiments" / "precision_lift").glob("*.toml"))
G = 9.81


def test_precision_reward_terms():
    """-100 |x_d - p| + hold_bonus inside the radius - stiffness_cost per kN/m of mean |K|.
    Catches the hold bonus paid outside the radius, the stiffness cost with the wrong sign
    or scale, and a negative (thesis-code) K earning reward instead of paying."""
    p = E.EnvParams(hold_bonus=10.0, stiffness_cost=2.0)
    diff = jnp.array([0.0, 0.003, 0.004])  # 5 mm
    k = jnp.array([1000.0, 2000.0, 3000.0])  # mean 2 kN/m
    inside = E.precision_reward(diff, True, k, p)
    outside = E.precision_reward(diff, False, k, p)
    assert float(inside) == pytest.approx(-0.5 + 10.0 - 4.0)
    assert float(inside - outside) == pytest.approx(10.0)
    assert float(E.precision_reward(diff, True, -k, p)) == pytest.approx(float(inside))
    softer = E.precision_reward(diff, True, k / 2, p)
    assert float(softer - inside) == pytest.approx(2.0)  # half the stiffness, half the cost
    free = E.precision_reward(diff, True, k, p._replace(stiffness_cost=0.0))
    assert float(free) == pytest.approx(9.5)


def test_the_task_picks_its_strategy_and_its_rules():
    """env.task = "precision" builds the precision lift's task; it needs the lift and
    episodes that do not end at the first arrival (errors name the field). Catches the
    thesis reward silently used for a precision config."""
    cfg = vcfg.load(PRECISION[0])
    env = E.UR5Env.create(cfg.spec().env)
    assert isinstance(env.task, E.PrecisionLiftTask)
    assert env.task.reward is E.PrecisionLiftTask.reward
    assert not isinstance(E.UR5Env.create(E.EnvConfig(phase="lift")).task, E.PrecisionLiftTask)
    with pytest.raises(vcfg.ConfigError, match="env.end_on_success must be false"):
        vcfg.load(PRECISION[0], ["env.end_on_success=true"])
    with pytest.raises(vcfg.ConfigError, match="needs env.phase = 'lift'"):
        vcfg.load(PRECISION[0], ['env.phase="approach"'])
    with pytest.raises(vcfg.ConfigError, match="env.task must be one of"):
        vcfg.load(PRECISION[0], ['env.task="precise"'])


def test_every_task_declares_what_the_trainer_and_the_comparison_ask():
    """The registry is the one list of tasks: env.task's choices are read from it, each
    (phase, task) pair builds its own class, and each class says how a baseline is scored
    and which comparison a sweep runs. Catches a task registered under another's name or
    phase, the precision lift scored by success (its best constant would then be the one
    that passes through the goal, not the one that holds it) and a thesis task sent to the
    return-based comparison."""
    from vicjax.env import tasks

    assert E.TASKS == tasks.TASKS == ("thesis", "precision", "place")
    seen = set()
    for cls in tasks.task_classes():
        assert (cls.phase, cls.name) not in seen
        seen.add((cls.phase, cls.name))
        assert tasks.task_class(cls.phase, cls.name) is cls
        assert set(cls.judged_by) <= {"success", "held", "reward"} and cls.judged_by
        assert cls.comparison in ("thesis", "return")
        # a task held to its limit is scored by what it pays for, never by the first arrival
        assert cls.runs_to_time_limit == (cls.judged_by == ("reward",))
    assert tasks.task_class("lift", "precision") is E.PrecisionLiftTask
    assert E.PrecisionLiftTask.comparison == "return" and E.LiftTask.comparison == "thesis"
    assert tasks.task_class("approach", "thesis") is E.ApproachTask
    with pytest.raises(ValueError, match="needs env.phase = 'lift'"):
        tasks.task_class("approach", "precision")


@pytest.mark.parametrize("path", PRECISION, ids=lambda p: p.stem)
def test_precision_configs_can_hold_the_heaviest_cube_and_observe_time(path):
    """Each precision experiment can hold its heaviest cube within success_dist at its
    stiffest K (torque: the spring's static sag m g / K_z, measured on a CPU to within 1 mm
    by benchmarks/constant_k_grid.py) yet its lightest cube needs far less; it observes the
    time (so its time limit is a termination) and is judged by held success. Catches a
    stiffness range in which no K holds 4 kg, or in which the top K is cheap enough that one
    constant wins every mass."""
    cfg = vcfg.load(path)
    e = cfg.env
    assert e.task == "precision" and not e.end_on_success and cfg.spec().env.time_observed
    k_top = e.k_range[1] * (100.0 if e.law == "thesis_code" else 1.0)  # N/m
    lo, hi = e.mass_range
    assert hi * G / k_top < e.success_dist  # the stiffest spring holds the heaviest cube
    assert lo * G / e.success_dist < 0.5 * k_top  # the lightest needs less than half of it
    # the stiffness it would pay for at the top, per episode, is worth more than the bonus
    # for a few held steps: the choice of K matters to the return
    assert e.stiffness_cost * k_top / 1000.0 * e.episode_steps > 3 * e.hold_bonus


def test_constant_grid_best_per_mass_and_single_loss():
    """benchmarks/constant_k_grid.best: the best K per mass, the best single K over all
    masses (equal weight) and what it loses per mass. Catches the single K chosen by its
    best mass instead of the mean, and the loss measured with the wrong sign."""
    grid = _bench.load("constant_k_grid")
    res = {
        "masses_kg": [1.0, 4.0],
        "stiffness_n_per_m": [[1000.0] * 3, [2500.0] * 3, [4000.0] * 3],
        "return": [[300.0, 250.0, 180.0], [-100.0, 60.0, 90.0]],
    }
    b = grid.best(res)
    assert [x["stiffness_n_per_m"][2] for x in b["best_per_mass"]] == [1000.0, 4000.0]
    assert b["best_single"]["stiffness_n_per_m"][2] == 2500.0  # mean 155 beats 135 and 100
    np.testing.assert_allclose(b["single_loss_per_mass"], [50.0, 30.0])
    assert b["single_loss_mean"] == pytest.approx(40.0)
