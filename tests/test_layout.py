"""The module boundaries of the design rules, read from the source (no import, no compile)."""

import ast
from pathlib import Path

import pytest

PKG = Path(__file__).resolve().parents[1] / "vicjax"
CLI = ("train", "evaluate", "sweep", "pick", "demo")


def _imports(name: str) -> set[str]:
    tree = ast.parse((PKG / f"{name}.py").read_text())
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module:
            out.add(node.module)
            if node.module == "vicjax":
                out |= {f"vicjax.{a.name}" for a in node.names}
    return out


@pytest.mark.parametrize("cli", CLI)
def test_command_line_modules_never_import_each_other(cli):
    """Catches a command-line job reaching into another (the old evaluate importing train's
    Programs): what they share lives in vicjax.runner."""
    other = {f"vicjax.{c}" for c in CLI if c != cli}
    assert not (_imports(cli) & other)


@pytest.mark.parametrize("cli", ["train", "evaluate"])
def test_train_and_evaluate_are_thin_over_their_library(cli):
    """`train` and `evaluate` parse arguments and report; the work is vicjax.training's and
    vicjax.evaluation's, which a notebook or a benchmark calls without argv. Catches library
    work (a function or class beside main and parse_args) moving back into a command line."""
    tree = ast.parse((PKG / f"{cli}.py").read_text())
    defined = {n.name for n in tree.body if isinstance(n, ast.FunctionDef | ast.ClassDef)}
    assert defined <= {"main", "parse_args"}, defined
    assert {"train": "vicjax.training", "evaluate": "vicjax.evaluation"}[cli] in _imports(cli)


@pytest.mark.parametrize(
    "name", ["dynamics", "arm_model", "kinematics", "td3", "nn", "optim", "replay", "trainer"]
)
def test_core_knows_nothing_of_mujoco_or_the_config(name):
    """The law, the law's model of the arm and the learner are pure array code; the trainer
    gets a TrainSpec, never the config. Catches a MuJoCo or config import creeping into them
    (the arm model reading the simulator instead of its own parameters)."""
    bad = {"mujoco", "vicjax.robot", "vicjax._mjx", "vicjax.config"}
    if name != "trainer":
        bad |= {"vicjax.env"}
    assert not {m for m in _imports(name) if m in bad or m.startswith("mujoco.")}


def test_only_the_adapters_import_other_libraries():
    """The core is vicjax's own; each other library is reached through its adapter alone
    (Brax, gymnax, SB3; Gymnasium through vicjax.gym). Catches flax or optax creeping into
    the learner, or an adapter's library imported by a core module."""
    own = {
        "brax": {"brax_env"}, "flax": {"gymnax_env"}, "optax": set(), "gymnax": {"gymnax_env"},
        "stable_baselines3": {"sb3_env"}, "gymnasium": {"gym", "sb3_env"}, "torch": set(),
        "sbx": set(), "rejax": set(),
    }  # fmt: skip
    for path in PKG.glob("*.py"):
        for m in _imports(path.stem):
            lib = m.split(".")[0]
            assert lib not in own or path.stem in own[lib], (path.name, m)


@pytest.mark.parametrize(
    "name",
    ["env/ur5", "env/tasks", "env/place", "env/interfaces", "env/arm", "env/types", "env/batched"],
)
def test_only_the_engines_touch_a_physics_engine(name):
    """The engine is a strategy chosen by name in `env/engines.py`: the environment, its tasks
    and interfaces import neither MuJoCo nor MJX and never name an engine. Catches UR5Env
    branching on the engine, or the law reading an engine's internals."""
    mods = _imports(name)
    assert not {m for m in mods if m.split(".")[0] == "mujoco" or m == "vicjax._mjx"}
    assert not {m for m in mods if m.startswith("vicjax.env.engine_")}
    if name != "env/types":  # where the engines' names are declared (ENGINES)
        tree = ast.parse((PKG / f"{name}.py").read_text())
        names = {n.value for n in ast.walk(tree) if isinstance(n, ast.Constant)}
        assert not names & {"mjx", "mujoco"}


@pytest.mark.parametrize(
    "name", ["env/tasks", "env/place", "env/interfaces", "env/arm", "env/types"]
)
def test_the_environments_parts_never_import_the_environment(name):
    """Tasks and interfaces read the arm through `vicjax.env.arm` and are typed by its `Rig`,
    so `vicjax.env.ur5` (which builds them) is imported by none of them, not even for type
    checking. Catches the circle ur5 <-> tasks / interfaces coming back."""
    assert "vicjax.env.ur5" not in _imports(name)


def test_no_module_tests_a_task_or_an_engine_by_its_name():
    """What a task or an engine means is declared on its class (`env/tasks.py`'s judged_by,
    runs_to_time_limit, comparison; `env/engines.py`'s devices_per_process), so no module
    compares env.task, env.phase's task or env.engine with a name. Catches a
    `spec.env.task == "precision"` or `engine == "mujoco"` branch coming back (the trainer,
    the sweep and the comparison would then miss a new task or engine)."""
    found = []
    for path in sorted(PKG.rglob("*.py")):
        tree = ast.parse(path.read_text())
        for node in ast.walk(tree):
            if not isinstance(node, ast.Compare):
                continue
            sides = [node.left, *node.comparators]
            named = any(
                isinstance(s, ast.Attribute) and s.attr in ("task", "engine") for s in sides
            )
            literal = any(isinstance(s, ast.Constant) and isinstance(s.value, str) for s in sides)
            if named and literal:
                found.append(f"{path.relative_to(PKG)}:{node.lineno}")
    assert not found, found


def test_a_task_in_a_room_of_its_own_is_named_only_by_its_registry_line():
    """A task kept in a module of its own (`vicjax/env/place.py`) is added by that module and
    one line of `env/tasks.py`'s registry: no other module of the package names its module or
    class (the config's doc of env.task comes from the task's `summary`). Catches the package
    importing the task eagerly again (`env/__init__` once did) or a module's text naming it,
    each an edit a newcomer's next task would have to copy."""
    tree = ast.parse((PKG / "env" / "tasks.py").read_text())
    (registry,) = [
        n.value for n in tree.body
        if isinstance(n, ast.Assign) and getattr(n.targets[0], "id", "") == "_REGISTRY"
    ]  # fmt: skip
    entries = [v.value for v in registry.values if isinstance(v, ast.Constant)]
    assert entries, "no task in a module of its own"
    for entry in entries:
        module, _, cls = entry.partition(":")
        own = PKG.parent / (module.replace(".", "/") + ".py")
        assert own.exists(), entry
        parent, _, leaf = module.rpartition(".")
        names = (module, cls, f"from {parent} import {leaf}")
        found = [
            f"{p.relative_to(PKG)}: {n}"
            for p in sorted(PKG.rglob("*.py")) if p not in (own, PKG / "env" / "tasks.py")
            for n in names if n in p.read_text()
        ]  # fmt: skip
        assert not found, found
