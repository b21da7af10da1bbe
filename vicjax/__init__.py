"""vicjax: learning variable impedance control for a UR5 lifting unknown masses, in JAX + MJX."""

__version__ = "0.1.0"
