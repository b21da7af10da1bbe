"""vicjax: learning variable impedance control for a UR5 lifting unknown masses, in JAX + MJX.

Importing vicjax sets one process-wide XLA option before JAX starts its CPU backend: one
thread per CPU operation (`--xla_cpu_multi_thread_eigen=false`).
The law and the arm model are hundreds of small batched operations; split over threads, each
costs more in hand-offs than it saves (measured on the 2-core CPU, 2026-12-15: the arm model
for 1024 worlds 3.5 ms -> 0.94 ms a call, the torque law 7.6 -> 3.7 ms; TD3 updates and MJX
steps unchanged), and the C MuJoCo engine's own threads get the cores. An XLA_FLAGS that
already names the option is left as it is. (It once came with a bare
`intra_op_parallelism_threads=1`, which is no XLA flag: XLA stops reading XLA_FLAGS at such a
word, so every flag after it, a user's too, was silently ignored.)
"""

import os as _os

__version__ = "0.1.0"


def _one_thread_per_cpu_op() -> None:
    flags = _os.environ.get("XLA_FLAGS", "")
    if "xla_cpu_multi_thread_eigen" in flags:
        return
    extra = "--xla_cpu_multi_thread_eigen=false"
    _os.environ["XLA_FLAGS"] = f"{flags} {extra}".strip()


_one_thread_per_cpu_op()
