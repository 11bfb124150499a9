"""Guard against the silent CPU miscompile of jax/jaxlib 0.10.2, jax-ml/jax#39103 ("jax.jit
returns wrong results for vmapped matrix-vector product followed by reduction"): a jitted vmapped
mat-vec followed by a sum gave 267911424 instead of 268435456 (float64, n = 16385) and
1071645696 instead of 1073741824 (float32, n = 32769). 0.10.1 is correct; jax-md's upstream also
excludes 0.11.1 (../shared/jax-stack-notes.md). The reproducer is the issue's own; the exact value
is (n − 1)² (the last row is (n − 1, 0, 0) and the matrix is the identity), exact in both dtypes.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import jaxlib
import pytest

BROKEN = {"0.10.2", "0.11.1"}


def _last_row_norm2(dtype, n):
    i = jnp.arange(n, dtype=dtype)
    x = jnp.stack((i, jnp.zeros_like(i), jnp.zeros_like(i)), axis=1)
    matrix = jnp.eye(3, dtype=dtype)

    def f(x):
        return jax.vmap(lambda row: jnp.sum((matrix @ row) ** 2))(x)

    return float(f(x)[-1]), float(jax.jit(f)(x)[-1])


@pytest.mark.parametrize(
    "dtype, n", [(jnp.float64, 16_385), (jnp.float32, 32_769)], ids=["float64", "float32"]
)
def test_jit_vmap_matvec_sum_matches_eager(dtype, n):
    eager, jitted = _last_row_norm2(dtype, n)
    exact = float((n - 1) ** 2)  # 268435456 (float64 case), 1073741824 (float32 case)
    assert eager == exact
    assert jitted == eager, f"jax {jax.__version__}: jit gave {jitted}, eager {eager}"


def test_installed_jax_is_not_a_known_broken_release():
    assert jax.__version__ not in BROKEN, f"jax {jax.__version__} miscompiles (jax-ml/jax#39103)"
    assert jaxlib.__version__ not in BROKEN, f"jaxlib {jaxlib.__version__} miscompiles"
