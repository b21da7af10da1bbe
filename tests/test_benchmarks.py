"""The benchmark scripts (they run on the GPU machine only) load and parse their arguments."""

import _bench
import pytest


@pytest.mark.parametrize(
    "name", sorted(p.stem for p in _bench.BENCHMARKS.glob("*.py") if not p.stem.startswith("_"))
)
def test_every_benchmark_script_loads_and_parses(name, capsys):
    """Each benchmark runs only on the GPU machine, where a broken import or argument parser
    costs a device call: each must load and answer --help. Catches a helper removed from
    `_report` or a module renamed under a script."""
    mod = _bench.load(name)
    with pytest.raises(SystemExit) as exit_:
        mod.main(["--help"])
    assert exit_.value.code == 0
    assert "usage" in capsys.readouterr().out
