"""Tests for vicjax.optim: Adam against a float64 NumPy reference, clipping, traced lr."""

import jax
import jax.numpy as jnp
import numpy as np

from vicjax.optim import AdamState, adam, apply_updates, clip_by_global_norm, global_norm

N_STEPS = 100


def f32(x):
    """A hyperparameter as JAX sees it (float32), in float64 for the reference."""
    return float(np.float32(x))


def numpy_adam(params, grad_fn, n_steps, lr, b1=0.9, b2=0.999, eps=1e-8, max_grad_norm=None):
    """Reference Adam in float64, written independently of vicjax.optim. Returns the params
    after every step."""
    lr, b1, b2, eps = f32(lr), f32(b1), f32(b2), f32(eps)
    params = {k: np.asarray(v, np.float64) for k, v in params.items()}
    m = {k: np.zeros_like(v) for k, v in params.items()}
    v = {k: np.zeros_like(p) for k, p in params.items()}
    history = []
    for t in range(1, n_steps + 1):
        g = grad_fn(params, t - 1)
        if max_grad_norm is not None:
            norm = np.sqrt(sum(np.sum(x**2) for x in g.values()))
            g = {k: x * min(1.0, f32(max_grad_norm) / norm) for k, x in g.items()}
        for k in params:
            m[k] = b1 * m[k] + (1 - b1) * g[k]
            v[k] = b2 * v[k] + (1 - b2) * g[k] ** 2
            m_hat = m[k] / (1 - b1**t)
            v_hat = v[k] / (1 - b2**t)
            params[k] = params[k] - lr * m_hat / (np.sqrt(v_hat) + eps)
        history.append({k: p.copy() for k, p in params.items()})
    return history


def jax_adam(params, grads, n_steps, opt):
    """Run ``opt`` under one jit: ``grads`` is either a list of per-step gradient dicts or a
    function params -> grads (traced)."""
    params = {k: jnp.asarray(v, jnp.float32) for k, v in params.items()}

    @jax.jit
    def run(params, grads_seq):
        def body(carry, g_t):
            p, state = carry
            g = grads(p) if callable(grads) else g_t
            updates, state = opt.update(g, state)
            p = apply_updates(p, updates)
            return (p, state), p

        init = (params, opt.init(params))
        (_, state), hist = jax.lax.scan(body, init, grads_seq, length=n_steps)
        return hist, state

    grads_seq = None if callable(grads) else {k: np.stack([g[k] for g in grads]) for k in grads[0]}
    hist, state = run(params, grads_seq)
    history = [{k: np.asarray(v[t]) for k, v in hist.items()} for t in range(n_steps)]
    return history, state


def assert_histories_close(hist_jax, hist_np, rtol=1e-5, atol=1e-6):
    assert len(hist_jax) == len(hist_np)
    for pj, pn in zip(hist_jax, hist_np, strict=True):
        for k in pn:
            np.testing.assert_allclose(np.asarray(pj[k], np.float64), pn[k], rtol=rtol, atol=atol)


def stored(grads):
    """The per-step float32 gradients of ``random_problem`` as a reference grad_fn."""
    return lambda p, t: {k: g.astype(np.float64) for k, g in grads[t].items()}


def random_problem(seed=0, scale_per_step=None):
    """Float32-representable initial params and a fixed sequence of float32 gradients, so that
    both implementations start from identical numbers."""
    rng = np.random.default_rng(seed)
    params = {"w": rng.normal(size=(4, 3)), "b": rng.normal(size=(3,))}
    params = {k: v.astype(np.float32).astype(np.float64) for k, v in params.items()}
    grads = [
        {
            k: rng.normal(size=v.shape) * (1.0 if scale_per_step is None else scale_per_step[t])
            for k, v in params.items()
        }
        for t in range(N_STEPS)
    ]
    grads = [{k: g.astype(np.float32) for k, g in gs.items()} for gs in grads]
    return params, grads


def test_adam_matches_numpy_random_grads():
    params, grads = random_problem()
    hist_np = numpy_adam(params, stored(grads), N_STEPS, lr=1e-2)
    hist_jax, state = jax_adam(params, grads, N_STEPS, adam(1e-2))
    assert_histories_close(hist_jax, hist_np)
    assert isinstance(state, AdamState)
    assert state.count.dtype == jnp.int32 and int(state.count) == N_STEPS


def test_adam_matches_numpy_quadratic():
    rng = np.random.default_rng(1)
    curv = {"x": rng.uniform(0.5, 2.0, size=(5,)), "y": rng.uniform(0.5, 2.0, size=(2, 2))}
    centre = {"x": rng.normal(size=(5,)) * 3, "y": rng.normal(size=(2, 2)) * 3}
    params = {"x": np.zeros(5), "y": np.zeros((2, 2))}
    curv32 = {k: np.float32(v) for k, v in curv.items()}
    centre32 = {k: np.float32(v) for k, v in centre.items()}

    def grad_np(p, t):
        return {k: curv32[k].astype(np.float64) * (p[k] - centre32[k]) for k in p}

    def loss(p):
        return 0.5 * sum(jnp.sum(curv32[k] * (p[k] - centre32[k]) ** 2) for k in p)

    hist_np = numpy_adam(params, grad_np, N_STEPS, lr=1e-2, b1=0.8, b2=0.99, eps=1e-6)
    hist_jax, _ = jax_adam(params, jax.grad(loss), N_STEPS, adam(1e-2, b1=0.8, b2=0.99, eps=1e-6))
    assert_histories_close(hist_jax, hist_np)
    # and it did descend
    loss_np = lambda p: sum(np.sum(curv[k] * (p[k] - centre[k]) ** 2) for k in p)  # noqa: E731
    assert loss_np(hist_jax[-1]) < 0.5 * loss_np(params)


def test_adam_matches_numpy_with_clipping():
    # gradient scales that put the global norm both above and below the threshold
    scales = np.where(np.arange(N_STEPS) % 2 == 0, 10.0, 0.05)
    params, grads = random_problem(seed=2, scale_per_step=scales)
    hist_np = numpy_adam(params, stored(grads), N_STEPS, lr=1e-2, max_grad_norm=1.0)
    hist_jax, _ = jax_adam(params, grads, N_STEPS, adam(1e-2, max_grad_norm=1.0))
    assert_histories_close(hist_jax, hist_np)
    # clipping really changed the trajectory
    hist_unclipped = numpy_adam(params, stored(grads), N_STEPS, lr=1e-2)
    assert not np.allclose(hist_unclipped[-1]["w"], hist_np[-1]["w"], rtol=1e-3)


def test_global_norm_and_clip():
    tree = {"a": np.array([3.0, 0.0], np.float32), "b": (np.array([[4.0]], np.float32),)}
    np.testing.assert_allclose(global_norm(tree), 5.0, rtol=1e-6)
    clipped = clip_by_global_norm(tree, 1.0)
    np.testing.assert_allclose(global_norm(clipped), 1.0, rtol=1e-6)
    np.testing.assert_allclose(clipped["a"], [0.6, 0.0], rtol=1e-6)
    same = clip_by_global_norm(tree, 10.0)
    np.testing.assert_allclose(same["b"][0], tree["b"][0])
    zeros = clip_by_global_norm({"a": np.zeros(3, np.float32)}, 1.0)
    assert np.all(np.isfinite(zeros["a"])) and np.all(np.asarray(zeros["a"]) == 0.0)


def test_traced_hyperparameters_under_vmap():
    """lr (and b1, max_grad_norm) as tracers under vmap equal separate runs with floats."""
    params, grads = random_problem(seed=3)
    grads_seq = {k: jnp.asarray(np.stack([g[k] for g in grads[:20]])) for k in grads[0]}
    p0 = {k: jnp.asarray(v, jnp.float32) for k, v in params.items()}
    lrs = (1e-3, 1e-2, 3e-2)

    def run(lr, b1, max_norm):
        opt = adam(lr, b1=b1, max_grad_norm=max_norm)

        def body(carry, g):
            p, state = carry
            updates, state = opt.update(g, state)
            return (apply_updates(p, updates), state), None

        (p, _), _ = jax.lax.scan(body, (p0, opt.init(p0)), grads_seq)
        return p

    batched = jax.jit(jax.vmap(run))(
        jnp.array(lrs, jnp.float32), jnp.full(3, 0.9, jnp.float32), jnp.full(3, 2.0, jnp.float32)
    )
    for i, lr in enumerate(lrs):
        single = jax.jit(lambda: run(lr, 0.9, 2.0))()  # noqa: B023 (called immediately)
        for k in params:
            np.testing.assert_allclose(batched[k][i], single[k], rtol=1e-6, atol=1e-7)
    assert not np.allclose(batched["w"][0], batched["w"][2])
