"""vesph_jax: differentiable JAX SPH for viscoelastic (Oldroyd-B) free-surface flow."""

__version__ = "0.1.0"
