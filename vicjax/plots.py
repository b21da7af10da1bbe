"""Every figure vicjax draws, from numbers already on the host (Matplotlib, Agg backend).

Owns: the learning curves of one run (`curves.png`, from its metrics rows), the figures of
an evaluation round (TCP trajectories against goals, per-axis distance, the stiffness chosen
for light and heavy cubes) and a sweep's learning curves with 95% confidence bands over
seeds.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def training_curves(rows: list[dict], path: Path) -> Path:
    """curves.png of one run against env steps: episode reward, success rate (overall and
    per mass bin), final distance per axis, dropped and diverged rates, critic and actor
    loss. `rows` are metrics.csv rows (strings or numbers)."""
    plt = _plt()

    def col(name):
        return np.array([float(r[name]) if r.get(name) not in (None, "") else np.nan for r in rows])

    x = col("env_steps")
    panels = [
        ("episode reward", ["episode_reward"]),
        (
            "success (solid) and held (dashed)",
            [k for k in rows[0] if k.startswith(("success", "held"))],
        ),
        ("final |x_d - p| per axis (m)", ["dist_x", "dist_y", "dist_z"]),
        ("failures", ["dropped_rate", "diverged_rate"]),
        ("critic loss", ["critic_loss"]),
        ("actor loss", ["actor_loss"]),
    ]
    fig, axes = plt.subplots(2, 3, figsize=(15, 7.5))
    for ax, (title, names) in zip(axes.ravel(), panels, strict=True):
        for name in names:
            ax.plot(x, col(name), label=name, lw=1.5, ls="--" if name.startswith("held") else "-")
        ax.set_title(title)
        ax.set_xlabel("env steps")
        ax.grid(alpha=0.3)
        if len(names) > 1:
            ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def episodes(ev, out: Path, dt: float, n: int = 5) -> list[Path]:
    """trajectories.png, distance_per_axis.png and stiffness.png of an evaluation round."""
    plt = _plt()

    pos = np.concatenate([np.asarray(ev.start.pos)[None], np.asarray(ev.frames.pos)])
    dist, k, live, goal, mass = (
        np.asarray(x) for x in (ev.frames.dist, ev.frames.stiffness, ev.live, ev.goal, ev.mass)
    )
    n = min(n, pos.shape[1])
    t = np.arange(pos.shape[0]) * dt
    written = []

    fig, axes = plt.subplots(1, 3, figsize=(13, 3.8), sharex=True)
    for i in range(n):
        steps = int(live[:, i].sum())
        for a, ax in enumerate(axes):
            line = ax.plot(t[: steps + 1], pos[: steps + 1, i, a], label=f"{mass[i]:.2f} kg")[0]
            ax.axhline(goal[i, a], color=line.get_color(), ls=":", lw=1)
    for a, ax in enumerate(axes):
        ax.set_title(f"TCP {'xyz'[a]} (dotted: goal)")
        ax.set_xlabel("time (s)")
        ax.set_ylabel("m")
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8)
    fig.suptitle(f"Trajectories of the trained policy, {n} episodes")
    fig.tight_layout()
    written.append(out / "trajectories.png")
    fig.savefig(written[-1], dpi=120)
    plt.close(fig)

    fig, axes = plt.subplots(1, 3, figsize=(13, 3.8), sharex=True)
    steps = np.arange(1, dist.shape[0] + 1)
    masked = np.where(live[..., None], dist, np.nan)
    for a, ax in enumerate(axes):
        for i in range(n):
            ax.plot(steps, masked[:, i, a], lw=1, alpha=0.8)
        ax.plot(steps, np.nanmean(masked[:, :, a], axis=1), color="k", lw=2, label="mean")
        ax.set_title(f"|x_d - p| along {'xyz'[a]}")
        ax.set_xlabel("step")
        ax.set_ylabel("m")
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8)
    fig.tight_layout()
    written.append(out / "distance_per_axis.png")
    fig.savefig(written[-1], dpi=120)
    plt.close(fig)

    # the thesis's point: the stiffness chosen should depend on the (unobserved) mass
    order = np.argsort(mass)
    picks = np.unique(np.concatenate([order[:2], order[-2:]]))
    fig, axes = plt.subplots(1, 3, figsize=(13, 3.8), sharex=True)
    kk = np.where(live[..., None], k, np.nan)
    for i in picks:
        for a, ax in enumerate(axes):
            ax.plot(t[1:], kk[:, i, a], label=f"{mass[i]:.2f} kg")
    for a, ax in enumerate(axes):
        ax.set_title(f"stiffness k_{'xyz'[a]} chosen")
        ax.set_xlabel("time (s)")
        ax.set_ylabel("N/m")
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8)
    fig.tight_layout()
    written.append(out / "stiffness.png")
    fig.savefig(written[-1], dpi=120)
    plt.close(fig)
    return written


def sweep_curves(out: Path, members, rows: list[list[dict]], swept: list[str]) -> list[Path]:
    """Learning curves (episode reward, final distance per axis) with 95% confidence bands
    over seeds: members that differ only in their seed form one curve. One figure per variant
    (`learning_curves_<variant>.png`) when the sweep has variants, else `learning_curves.png`."""
    plt = _plt()

    by_variant: dict[str, dict[str, list[list[dict]]]] = {}
    for m, r in zip(members, rows, strict=True):
        label = ", ".join(f"{k.split('.')[-1]}={m.values[k]}" for k in swept if k != "variant")
        by_variant.setdefault(m.values.get("variant", ""), {}).setdefault(
            label or "run", []
        ).append(r)
    panels = [
        ("episode_reward", "episode reward"),
        ("dist_x", "final |dx| (m)"),
        ("dist_y", "final |dy| (m)"),
        ("dist_z", "final |dz| (m)"),
    ]
    written = []
    for variant, curves in by_variant.items():
        fig, axes = plt.subplots(1, 4, figsize=(18, 4))
        for label, runs in curves.items():
            x = np.array([r["env_steps"] for r in runs[0]])
            for ax, (col, title) in zip(axes, panels, strict=True):
                y = np.array([[r[col] for r in run] for run in runs], dtype=float)
                mean = np.nanmean(y, axis=0)
                n = np.sum(np.isfinite(y), axis=0)
                sem = (
                    np.nanstd(y, axis=0, ddof=1) / np.sqrt(np.maximum(n, 1)) if len(runs) > 1 else 0
                )
                line = ax.plot(x, mean, label=f"{label} (n={len(runs)})")[0]
                ax.fill_between(
                    x, mean - 1.96 * sem, mean + 1.96 * sem, color=line.get_color(), alpha=0.2
                )
                ax.set_title(title)
                ax.set_xlabel("env steps per member")
                ax.grid(alpha=0.3)
        axes[0].legend(fontsize=7)
        head = f"{variant}: " if variant else ""
        fig.suptitle(f"{head}mean over seeds, shaded: 95% confidence interval")
        fig.tight_layout()
        name = f"learning_curves_{variant}.png" if variant else "learning_curves.png"
        fig.savefig(out / name, dpi=110)
        plt.close(fig)
        written.append(out / name)
    return written


def comparison_stiffness(comparison: dict, variants: dict, path: Path, period: float) -> Path:
    """stiffness_by_mass.png of a sweep's comparison (vicjax.compare): per variant (name ->
    member positions, `compare.by_variant`), the learned stiffness against time, mean over
    seeds, for each mass bin (k_x and k_z; k_y follows k_x), the best constant's K_z dotted."""
    plt = _plt()
    fig, axes = plt.subplots(
        1, len(variants), figsize=(4.6 * len(variants), 3.8), squeeze=False, sharey=True
    )
    best_z = comparison["best_constant"]["stiffness_n_per_m"][2]
    for ax, (name, idx) in zip(axes[0], variants.items(), strict=True):
        members = [comparison["members"][i] for i in idx]
        colors = ("tab:blue", "tab:green", "tab:red")
        for b, color in zip(("1_2kg", "2_3kg", "3_4kg"), colors, strict=True):
            if b not in members[0]["stiffness_vs_step_n_per_m"]:
                continue
            k = np.mean([m["stiffness_vs_step_n_per_m"][b] for m in members], axis=0)
            t = np.arange(1, k.shape[1] + 1) * period
            ax.plot(t, k[2], color=color, label=f"k_z {b}")
            ax.plot(t, k[0], color=color, ls="--", lw=1, label=f"k_x {b}")
        ax.axhline(best_z, color="k", ls=":", lw=1, label="best constant k_z")
        ax.set_title(name, fontsize=9)
        ax.set_xlabel("time (s)")
        ax.grid(alpha=0.3)
    axes[0][0].set_ylabel("N/m")
    axes[0][0].legend(fontsize=7)
    fig.suptitle(f"Learned stiffness by cube mass (mean over {len(idx)} seeds)")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def verdict_stiffness(data: dict, path: Path) -> Path:
    """stiffness_by_mass.png of a verdict (`vicjax.verdict.stiffness_by_mass`): per axis, each
    seed's learned mean K against the mass bin's centre, the searched constant oracle's K and
    the schedule oracle's mean K over the episode (each where the verdict searched it)."""
    plt = _plt()
    centre = np.mean(data["mass_kg"], axis=1)
    fig, axes = plt.subplots(1, 3, figsize=(12, 3.6), sharex=True)
    for a, (ax, name) in enumerate(zip(axes, ("K_x", "K_y", "K_z"), strict=True)):
        for i, ks in enumerate(data["seeds"].values()):
            y = [np.nan if k is None else k[a] for k in ks]
            ax.plot(centre, y, color="tab:blue", lw=0.8, alpha=0.6,
                    label="learned, one line a seed" if i == 0 else None)  # fmt: skip
        if "constant_oracle" in data:  # a verdict may be judged without its oracles
            ax.plot(centre, [k[a] for k in data["constant_oracle"]], "k-o", ms=3,
                    label="searched constant oracle")  # fmt: skip
        if "schedule_oracle" in data:
            ax.plot(centre, [k[a] for k in data["schedule_oracle"]], "--s", color="tab:red",
                    ms=3, label="searched schedule oracle (mean over time)")  # fmt: skip
        ax.set_title(name, fontsize=9)
        ax.set_xlabel("cube mass (kg)")
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("mean stiffness over the episode (N/m)")
    axes[0].legend(fontsize=7)
    fig.suptitle(f"Learned stiffness against the mass ({len(data['seeds'])} seeds, test episodes)")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path
