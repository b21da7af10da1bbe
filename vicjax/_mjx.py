"""MJX, imported once and quietly: mujoco-mjx prints two lines on stdout when its optional Warp
backend is missing (vicjax uses the JAX backend), which would clutter every command's output."""

import contextlib
import io

with contextlib.redirect_stdout(io.StringIO()):
    from mujoco import mjx
    from mujoco.mjx._src.support import jac_dot  # not re-exported by mjx

__all__ = ["jac_dot", "mjx"]
