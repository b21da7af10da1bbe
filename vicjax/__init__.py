"""vicjax: learning variable impedance control for a UR5 lifting unknown masses, in JAX + MJX.

Importing vicjax sets one process-wide XLA option before JAX starts its CPU backend: one
thread per CPU operation (`--xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads=1`).
The law and the arm model are hundreds of small batched operations; split over threads, each
costs more in hand-offs than it saves (measured on the 2-core CPU, 2026-12-15: the arm model
for 1024 worlds 3.5 ms -> 0.94 ms a call, the torque law 7.6 -> 3.7 ms; TD3 updates and MJX
steps unchanged), and the C MuJoCo engine's own threads get the cores. An XLA_FLAGS that
already names either option is left as it is.
"""

import os as _os

__version__ = "0.1.0"


def _one_thread_per_cpu_op() -> None:
    flags = _os.environ.get("XLA_FLAGS", "")
    if "intra_op_parallelism_threads" in flags or "xla_cpu_multi_thread_eigen" in flags:
        return
    extra = "--xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads=1"
    _os.environ["XLA_FLAGS"] = f"{flags} {extra}".strip()


_one_thread_per_cpu_op()
