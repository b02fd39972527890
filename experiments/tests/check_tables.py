"""Checks a dp_solve output folder with numpy: shapes, dtypes, invariants.

Usage: python3 check_tables.py DIR
"""
import json
import os
import sys

import numpy as np

out = sys.argv[1]
summary = json.load(open(os.path.join(out, "summary.json")))
assert os.path.exists(os.path.join(out, "COMPLETE")), "no completion marker"
keys = ["theta", "optimal_cost", "optimal_rate", "optimal_mse", "voip_cost", "voip_rate",
        "aoi_cost", "age_optimal_cost", "gap_voip", "grid", "discretisation_error"]
for r in summary["results"]:
    for k in keys:
        assert k in r, f"summary.json result lacks {k}"
    d = os.path.join(out, f"theta_{r['theta']}")
    meta = json.load(open(os.path.join(d, "meta.json")))
    K, N = meta["stages"], meta["grid"]
    V = np.load(os.path.join(d, "V.npy"))
    rho = np.load(os.path.join(d, "rho.npy"))
    dec = np.load(os.path.join(d, "decision.npy"))
    axes = np.load(os.path.join(d, "axes.npz"))
    n = V.ndim - 1
    assert V.shape == (K,) + (N,) * n, V.shape
    assert rho.shape == V.shape and dec.shape == V.shape
    assert V.dtype == np.float64 and rho.dtype == np.float64, (V.dtype, rho.dtype)
    assert dec.dtype == np.uint8 and set(np.unique(dec)) <= {0, 1}
    assert axes["whitening"].shape == (n, n)
    for i in range(n):
        a = axes[f"axis_{i}"]
        assert a.shape == (K, N), a.shape
        assert np.all(np.diff(a, axis=1) > 0)
        assert np.allclose(a[:, (N - 1) // 2], 0.0)
    assert np.all(np.isfinite(V)) and np.all(np.isfinite(rho))
    # V is even: V(xi) = V(-xi), i.e. the array reversed on every grid axis.
    flipped = V[(slice(None),) + (slice(None, None, -1),) * n]
    assert np.allclose(V, flipped, rtol=1e-12, atol=1e-14)
    # Sending costs theta + G_{k+1}(0): every send node holds the stage maximum.
    vmax = V.reshape(K, -1).max(axis=1)
    sends = dec.reshape(K, -1) == 1
    flat = V.reshape(K, -1)
    assert np.allclose(np.where(sends, flat, vmax[:, None]), vmax[:, None], rtol=1e-12)
print(f"ok: {len(summary['results'])} theta folders checked")
