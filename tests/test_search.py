"""vicjax.search: the compass search that finds the strongest constant and schedule baselines.
Pure NumPy: fast, no engine."""

import numpy as np
import pytest

from vicjax.search import compass


def _recording(f):
    calls = []

    def evaluate(points):
        calls.append(np.array(points))
        return np.array([f(p) for p in points])

    return evaluate, calls


def test_compass_finds_the_optimum_to_its_resolution_inside_the_box():
    """A concave quadratic with its peak inside the box: found to within min_step on every
    axis, every point scored in the box, each batch at most the 2 D neighbours. Catches a
    step halved on success (it stalls far from the peak), a sign flipped (it descends) and a
    batch of one point at a time."""
    peak = np.array([3100.0, 2450.0, 5210.0])
    f = lambda x: -np.sum(((x - peak) / 1000.0) ** 2)  # noqa: E731
    evaluate, calls = _recording(f)
    res = compass(evaluate, [4000.0] * 3, 1000.0, 50.0, 0.0, 8000.0)
    assert np.all(np.abs(res.x - peak) <= 50.0), res.x
    assert res.value == pytest.approx(f(res.x)) and res.value > res.start_value
    pts = np.concatenate(calls)
    assert np.all(pts >= 0.0) and np.all(pts <= 8000.0)
    assert max(len(c) for c in calls) <= 6 and res.batches == len(calls)
    assert res.evals == len(pts) and len(set(map(tuple, pts))) == len(pts)  # none scored twice
    values = [v for _, v in res.path]
    assert values == sorted(values) and len(set(values)) == len(values)  # strictly better


def test_compass_never_returns_a_point_worse_than_its_start():
    """x0 at a peak: every neighbour is worse, so the result is x0 itself. Catches a search
    that moves to the best neighbour whether or not it beats the current point."""
    f = lambda x: -np.sum(np.abs(x - 1.0))  # noqa: E731
    res = compass(_recording(f)[0], [1.0, 1.0], 0.5, 0.1, -5.0, 5.0)
    np.testing.assert_array_equal(res.x, [1.0, 1.0])
    assert res.value == res.start_value == 0.0


def test_compass_stays_in_the_box_and_in_its_budget():
    """A peak outside the box: the result sits on the bound; `max_evals` is never exceeded;
    a bad evaluate or start is refused. Catches unclipped steps and a budget counted per batch."""
    f = lambda x: float(x[0])  # noqa: E731
    res = compass(_recording(f)[0], [0.0], 1.0, 0.01, -1.0, 2.5)
    assert res.x[0] == 2.5
    evaluate, calls = _recording(lambda x: -np.sum(x**2))
    res = compass(evaluate, [5.0] * 4, 0.001, 1e-6, -10.0, 10.0, max_evals=20)
    assert res.evals <= 20 and sum(len(c) for c in calls) == res.evals
    with pytest.raises(ValueError, match="shape"):
        compass(lambda p: np.zeros(len(p) + 1), [0.0], 1.0, 0.1, -1.0, 1.0)
    with pytest.raises(ValueError, match="outside"):
        compass(evaluate, [11.0], 1.0, 0.1, -10.0, 10.0)


@pytest.mark.parametrize("pattern", [False, True])
def test_a_search_stopped_after_any_batch_resumes_to_the_same_result(pattern):
    """The state `on_batch` hands out (through JSON, as the verdict saves it), given back as
    `resume`, finishes exactly as the uninterrupted search: the same point, value, counts
    and path, and no point scored twice. Catches a resume that restarts the step size (it
    would rescore and wander), forgets the points already scored, or loses the start value
    (or, with the pattern move, the move the next batch scores); and a state from another
    search (another start, or the other kind) taken for this one."""
    import json

    f = lambda x: -np.sum((x - np.array([0.3, -1.7, 2.2])) ** 2)  # noqa: E731
    full = compass(_recording(f)[0], [0.0] * 3, 1.0, 0.05, -3.0, 3.0, pattern=pattern)
    states = []
    compass(_recording(f)[0], [0.0] * 3, 1.0, 0.05, -3.0, 3.0, on_batch=states.append,
            pattern=pattern)  # fmt: skip
    assert len(states) == full.batches - 1  # one after every batch but the start's
    for cut in (0, len(states) // 2, len(states) - 1):
        saved = json.loads(json.dumps(states[cut].as_dict()))
        evaluate, calls = _recording(f)
        res = compass(evaluate, [0.0] * 3, 1.0, 0.05, -3.0, 3.0, resume=saved, pattern=pattern)
        np.testing.assert_array_equal(res.x, full.x)
        assert (res.value, res.start_value, res.evals, res.batches) == (
            full.value, full.start_value, full.evals, full.batches)  # fmt: skip
        assert [v for _, v in res.path] == [v for _, v in full.path]
        again = {tuple(p) for c in calls for p in c}
        assert not again & {tuple(p) for p in saved["seen"]}  # nothing scored twice
        assert sum(len(c) for c in calls) == full.evals - saved["evals"]
    if pattern:
        assert any(st.pending is not None for st in states)  # the move was carried over
    with pytest.raises(ValueError, match="another search"):
        compass(_recording(f)[0], [1.0] * 3, 1.0, 0.05, -3.0, 3.0, resume=states[0].as_dict(),
                pattern=pattern)  # fmt: skip
    with pytest.raises(ValueError, match=f"pattern={pattern}"):
        compass(_recording(f)[0], [0.0] * 3, 1.0, 0.05, -3.0, 3.0, resume=states[0].as_dict(),
                pattern=not pattern)  # fmt: skip


@pytest.mark.parametrize("pattern", [False, True])
def test_a_search_stopped_by_its_batch_budget_says_so_and_goes_on_exactly(pattern):
    """`max_batches` stops the search after that many whole batches (the start's counted):
    the result says it has not converged, is no worse than its start and no better than the
    whole search, and its `state` (through JSON) resumes to the whole search's result. The
    unbudgeted search says it converged. Catches a budget counted in points or cut mid-batch
    (the resume would differ), a stopped search reported as converged (a verdict would call a
    lower bound the best schedule), and a state that loses its place."""
    import json

    f = lambda x: -np.sum((x - np.array([0.3, -1.7, 2.2])) ** 2)  # noqa: E731
    args = ([0.0] * 3, 1.0, 0.05, -3.0, 3.0)
    full = compass(_recording(f)[0], *args, pattern=pattern)
    assert full.converged and full.batches > 4
    cut = compass(_recording(f)[0], *args, pattern=pattern, max_batches=4)
    assert cut.batches == 4 and not cut.converged
    assert cut.start_value <= cut.value <= full.value
    states = []
    compass(_recording(f)[0], *args, pattern=pattern, on_batch=states.append)
    after4 = states[2]  # on_batch runs after every batch but the start's
    assert (cut.state.x, cut.state.step, cut.state.evals) == (after4.x, after4.step, after4.evals)
    res = compass(_recording(f)[0], *args, pattern=pattern,
                  resume=json.loads(json.dumps(cut.state.as_dict())))  # fmt: skip
    np.testing.assert_array_equal(res.x, full.x)
    assert (res.value, res.evals, res.batches, res.converged) == (
        full.value, full.evals, full.batches, True)  # fmt: skip
    with pytest.raises(ValueError, match="max_batches"):
        compass(_recording(f)[0], *args, max_batches=0)


def test_the_pattern_move_climbs_many_coordinates_a_batch():
    """30 dimensions (a 10-segment schedule's), a separable concave objective: with the
    pattern move the search ends at the same peak (to min_step) in under half the plain
    search's batches; each batch after the first holds the 2 D neighbours not yet scored and
    one point more,
    which is x plus every coordinate's better neighbour that beat x in the batch before.
    Catches a pattern move built from neighbours that lost (a sign flipped: it is never
    taken, and the batches do not fall), one of a single coordinate, and a move scored
    without its neighbours."""
    peak = np.linspace(500.0, 5500.0, 30)
    f = lambda x: -np.sum(((x - peak) / 1000.0) ** 2)  # noqa: E731
    plain = compass(_recording(f)[0], [3000.0] * 30, 1000.0, 50.0, 0.0, 8000.0)
    evaluate, calls = _recording(f)
    res = compass(evaluate, [3000.0] * 30, 1000.0, 50.0, 0.0, 8000.0, pattern=True)
    for r in (plain, res):
        assert np.all(np.abs(r.x - peak) <= 50.0), r.x
    assert res.batches < plain.batches / 2, (res.batches, plain.batches)
    assert res.value >= plain.value - 1e-9
    first, second = calls[1], calls[2]  # calls[0] is the start alone
    assert len(first) == 60 and len(second) == 59 + 1  # x's neighbour back to x0 was scored
    x0 = np.full(30, 3000.0)
    scores = np.array([f(p) for p in first])
    expected = x0.copy()
    for i in range(30):
        ups = [(s, p[i]) for p, s in zip(first, scores, strict=True) if p[i] != x0[i]]
        best_s, best_x = max(ups)
        if best_s > f(x0):
            expected[i] = best_x
    np.testing.assert_array_equal(second[-1], expected)
    assert np.count_nonzero(expected != x0) >= 2
