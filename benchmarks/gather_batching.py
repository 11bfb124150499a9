"""Why a vmapped batch is slower per member on a CPU: one pair pass's gather + row sum, batched.

    python benchmarks/gather_batching.py [--rounds 5]

The pattern of every pair pass (`equations.row_sums`): gather six per-particle columns at the
dense list's neighbour indices (N rows × K slots) and sum each row. Timed, float64, for B = 8
members with N = 1,438 and K = 51 (the half drop at Δx = 4e-4 with its images): the vmapped
function (`jax.vmap` of one member's pass), the same on indices offset into one flattened
(B·N) array with the (B, N, K, COLS) gather ("flat") and as B·N rows of one system ("rows"),
the eight members' passes unrolled in one jitted program, and eight calls of the single-member
program. Medians of `--rounds` rounds of 50 calls each, in ms per batch.
Synthetic random indices: the point is the cost of the layout, not of the physics.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

jax.config.update("jax_enable_x64", True)
B, N, K, COLS = 8, 1438, 51, 6


def pair_pass(a, j):
    g = a[j]  # (N, K, COLS)
    return jnp.sum(g * g[..., :1], axis=1)


def flat_pass(a, j):
    off = (jnp.arange(B, dtype=j.dtype) * N)[:, None, None]
    g = a.reshape(B * N, COLS)[j + off]
    return jnp.sum(g * g[..., :1], axis=2)


def rows_pass(a, j):
    # the batch as B·N rows of one system: the single-member shape (rows, K, COLS), summed
    # over axis 1
    off = (jnp.arange(B, dtype=j.dtype) * N)[:, None, None]
    g = a.reshape(B * N, COLS)[(j + off).reshape(B * N, K)]
    return jnp.sum(g * g[..., :1], axis=1).reshape(B, N, COLS)


def unrolled(a, j):
    return jnp.stack([pair_pass(a[b], j[b]) for b in range(B)])


def _ms(f, *x, n=50):
    jax.block_until_ready(f(*x))
    t0 = time.perf_counter()
    for _ in range(n):
        r = f(*x)
    jax.block_until_ready(r)
    return (time.perf_counter() - t0) / n * 1e3


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=5)
    args = ap.parse_args(argv)
    rng = np.random.default_rng(0)
    a = jnp.asarray(rng.standard_normal((B, N, COLS)))
    idx = jnp.asarray(rng.integers(0, N, (B, N, K)).astype(np.int32))
    fns = {
        "vmap": jax.jit(jax.vmap(pair_pass)),
        "flat": jax.jit(flat_pass),
        "rows": jax.jit(rows_pass),
        "unrolled": jax.jit(unrolled),
    }
    one = jax.jit(pair_pass)
    ref = fns["vmap"](a, idx)
    for f in fns.values():
        np.testing.assert_allclose(f(a, idx), ref, rtol=1e-12)
    rows = {k: [] for k in (*fns, "8 single calls")}
    for _ in range(args.rounds):  # interleaved rounds: the ratios compare side by side
        for k, f in fns.items():
            rows[k].append(_ms(f, a, idx))
        rows["8 single calls"].append(sum(_ms(one, a[b], idx[b]) for b in range(B)))
    med = {k: float(np.median(v)) for k, v in rows.items()}
    for k, v in med.items():
        print(f"{k:16s} {v:8.3f} ms per batch of {B}  ({v / med['8 single calls']:.2f}x)")
    out = Path(__file__).resolve().parent / "results" / "gather_batching.json"
    out.write_text(
        json.dumps(
            {
                "command": "python benchmarks/gather_batching.py " + " ".join(argv or []),
                "shape": {"B": B, "N": N, "K": K, "columns": COLS},
                "median_ms": med,
                "rounds_ms": rows,
                "device": str(jax.devices()[0]),
                "jax": jax.__version__,
            },
            indent=1,
        )
    )


if __name__ == "__main__":
    import sys

    main(sys.argv[1:])
