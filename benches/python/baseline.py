#!/usr/bin/env python3
"""The same backward induction and Monte Carlo as the Rust toolkit, written
the way a researcher would in NumPy/SciPy: vectorised over the grid nodes
(DP) and over the trials (Monte Carlo), with scipy.ndimage for the blur.

    python3 benches/python/baseline.py problem.npz rust.json

`problem.npz` and `rust.json` come from the Rust side
(`experiments/examples/baseline_problem.rs`, run by `benches/compare.sh`):
the whitened problem of the default sweep (paper preset, 11 θ, grid 65),
the per-stage boxes, the plant, and the Rust figures. This script solves
the same grids, checks that its optimal costs agree with Rust's to 1e-6
relative, times both parts, and prints the ratios.
"""
import json
import sys
import time

import numpy as np
from scipy.ndimage import convolve1d


def kernel(h, lumped):
    """Sampled Gaussian blur kernel (variance 1 − h²/6 on the lumped axis)."""
    var = max(1.0 - h * h / 6.0, 0.25) if lumped else 1.0
    reach = int(np.ceil((7.0 + h) / h))
    x = np.arange(-reach, reach + 1) * h
    w = np.exp(-0.5 * x * x / var)
    return w / w.sum()


class Grid:
    def __init__(self, nodes, half):
        self.n = len(half)
        self.nodes = nodes
        self.half = np.asarray(half, dtype=float)
        self.h = 2.0 * self.half / (nodes - 1)
        c = (nodes - 1) // 2
        axes = [(np.arange(nodes) - c) * self.h[i] for i in range(self.n)]
        mesh = np.meshgrid(*axes, indexing="ij")
        self.points = np.stack([m.ravel() for m in mesh], axis=1)
        self.stride = [nodes ** (self.n - 1 - i) for i in range(self.n)]
        self.total = nodes ** self.n
        self.centre = sum(s * c for s in self.stride)

    def interpolate(self, v, y, far):
        """Curvature-corrected multilinear interpolation of nodal values v
        at the points y (rows); `far` outside the box."""
        top = self.nodes - 1
        f = (y + self.half) / self.h
        inside = np.all((f >= -1e-9) & (f <= top + 1e-9), axis=1)
        f = np.clip(f, 0.0, top)
        b = np.minimum(np.floor(f).astype(np.int64), self.nodes - 2)
        t = f - b
        lin = np.zeros(len(y))
        curv = np.zeros((len(y), self.n))
        for corner in range(1 << self.n):
            w = np.ones(len(y))
            idx = np.zeros(len(y), dtype=np.int64)
            js = []
            for i in range(self.n):
                bit = (corner >> (self.n - 1 - i)) & 1
                w = w * (t[:, i] if bit else 1.0 - t[:, i])
                idx = idx + (b[:, i] + bit) * self.stride[i]
                js.append(b[:, i] + bit)
            lin = lin + w * v[idx]
            for i in range(self.n):
                s = self.stride[i]
                cc = np.where(js[i] == 0, idx + s, np.where(js[i] == self.nodes - 1, idx - s, idx))
                curv[:, i] = curv[:, i] + w * (v[cc - s] - 2.0 * v[cc] + v[cc + s])
        out = lin
        for i in range(self.n):
            out = out - 0.5 * t[:, i] * (1.0 - t[:, i]) * curv[:, i]
        return np.where(inside, out, far)


def lumped_last_axis(grid, d, send):
    """Lumped projection of (1 − δ)·D along the last axis, the switching
    point located by linear interpolation of D (second-order jump)."""
    nn = grid.nodes
    D = d.reshape(-1, nn)
    S = send.reshape(-1, nn)
    d0, d1 = D[:, :-1], D[:, 1:]
    s0, s1 = S[:, :-1], S[:, 1:]
    with np.errstate(divide="ignore", invalid="ignore"):
        t = np.clip(d0 / (d0 - d1), 0.0, 1.0)
    t = np.where(s0 != s1, t, 0.0)

    def moments(a, b):
        f00 = lambda s: -(1.0 - s) ** 3 / 3.0
        f01 = lambda s: s * s / 2.0 - s ** 3 / 3.0
        f11 = lambda s: s ** 3 / 3.0
        return f00(b) - f00(a), f01(b) - f01(a), f11(b) - f11(a)

    def bump(a, b):
        f0 = lambda s: s * s / 2.0 - 2.0 * s ** 3 / 3.0 + s ** 4 / 4.0
        f1 = lambda s: s ** 3 / 3.0 - s ** 4 / 4.0
        return f0(b) - f0(a), f1(b) - f1(a)

    zero, one = np.zeros_like(t), np.ones_like(t)
    full = moments(zero, one)
    fb = bump(zero, one)
    lo_m, lo_b = moments(zero, t), bump(zero, t)  # (no send, send)
    hi_m, hi_b = moments(t, one), bump(t, one)  # (send, no send)
    none = ~s0 & ~s1
    left = ~s0 & s1
    right = s0 & ~s1
    pick = lambda a, b, c: np.where(none, a, np.where(left, b, np.where(right, c, 0.0)))
    i00 = pick(full[0], lo_m[0], hi_m[0])
    i01 = pick(full[1], lo_m[1], hi_m[1])
    i11 = pick(full[2], lo_m[2], hi_m[2])
    b0 = pick(fb[0], lo_b[0], hi_b[0])
    b1 = pick(fb[1], lo_b[1], hi_b[1])
    j = np.clip(np.arange(nn), 1, nn - 2)
    second = D[:, j - 1] - 2.0 * D[:, j] + D[:, j + 1]
    c = 0.25 * (second[:, :-1] + second[:, 1:])
    u = np.zeros_like(D)
    u[:, :-1] += d0 * i00 + d1 * i01 - c * b0
    u[:, 1:] += d0 * i01 + d1 * i11 - c * b1
    return u.ravel()


def solve(a_tilde, m_tilde, halves, noisy, nodes, theta):
    """V_0(0) of the optimal triggering problem by backward induction."""
    stages = m_tilde.shape[0]
    grids = {}

    def grid(k):
        key = tuple(halves[k])
        if key not in grids:
            grids[key] = Grid(nodes, halves[k])
        return grids[key]

    g = np.zeros(grid(stages).total)
    far = 0.0
    for k in range(stages - 1, -1, -1):
        gk, gn = grid(k), grid(k + 1)
        pts = gk.points
        vmax = theta + g[gn.centre]
        q = np.einsum("ij,jk,ik->i", pts, m_tilde[k], pts)
        d = q + gn.interpolate(g, pts @ a_tilde.T, far) - vmax
        if k == 0:
            return vmax + min(d[gk.centre], 0.0)
        u = lumped_last_axis(gk, d, d > 0.0)
        u = u.reshape((nodes,) * gk.n)
        for i in range(gk.n):
            if noisy[i]:
                u = convolve1d(u, kernel(gk.h[i], i == gk.n - 1), axis=i, mode="constant", cval=0.0)
        g = u.ravel() + vmax
        far = vmax


def monte_carlo(p, theta, trials, seed):
    """VoIP at θ on the paper plant, vectorised over trials."""
    A, B, W, Q, R, Qf, R0 = (p[k] for k in ("A", "B", "W", "Q", "R", "Qf", "R0"))
    L, M = p["L"], p["M"]
    tau, T = (int(v) for v in p["delay_horizon"])
    stages = M.shape[0]
    n, m = B.shape
    rng = np.random.default_rng(seed)
    sw = np.linalg.cholesky(W + 1e-300 * np.eye(n))
    x = rng.standard_normal((trials, n)) @ np.linalg.cholesky(R0 + 1e-300 * np.eye(n)).T
    xs = np.zeros((T + 2, trials, n))
    us = np.zeros((T + 1, trials, m))
    sent = np.zeros((T + 1, trials), dtype=bool)
    xhat = np.zeros((trials, n))
    xcheck = np.zeros((trials, n))
    sends = np.zeros(trials)
    lqg = np.zeros(trials)
    for k in range(T + 1):
        xs[k] = x
        eta = x - xcheck
        delta = np.einsum("ti,ij,tj->t", eta, M[k], eta) > theta if k < stages else np.zeros(trials, bool)
        sent[k] = delta
        sends += delta
        if k >= tau:
            arr = sent[k - tau]
            if arr.any():
                xr = xs[k - tau][arr]
                for j in range(k - tau, k):
                    xr = xr @ A.T + us[j][arr] @ B.T
                xhat[arr] = xr
        u = xhat @ L[k].T
        us[k] = u
        lqg += np.einsum("ti,ij,tj->t", x, Q, x) + np.einsum("ti,ij,tj->t", u, R, u)
        w = rng.standard_normal((trials, n)) @ sw.T
        base = np.where(delta[:, None], x, xcheck)
        x = x @ A.T + u @ B.T + w
        xcheck = base @ A.T + u @ B.T
        xhat = xhat @ A.T + u @ B.T
    lqg += np.einsum("ti,ij,tj->t", x, Qf, x)
    total = (lqg + theta * sends) / (T + 1)
    return total.mean(), total.std(ddof=1) / np.sqrt(trials), trials * (T + 1)


def main():
    p = dict(np.load(sys.argv[1]))
    rust = json.load(open(sys.argv[2]))
    repeats = int(sys.argv[3]) if len(sys.argv) > 3 else 3
    nodes = int(p["nodes"][0])
    thetas = p["thetas"]

    def sweep():
        return [solve(p["a_tilde"], p["m_tilde"], p["halves"][i], p["noisy"], nodes, th) for i, th in enumerate(thetas)]

    costs = sweep()
    dp_times = []
    for _ in range(repeats):
        s = time.perf_counter()
        sweep()
        dp_times.append(time.perf_counter() - s)
    # Relative difference; at θ = 0 both costs are exactly 0 (always send,
    # free), which counts as agreement.
    rel = max(abs(c - r) / max(abs(r), 1e-300) if c != r else 0.0 for c, r in zip(costs, p["rust_cost"]))
    mc_times = []
    for _ in range(repeats):
        s = time.perf_counter()
        mean, se, steps = monte_carlo(p, rust["mc_theta"], 1000, 1)
        mc_times.append(time.perf_counter() - s)
    dp_np, mc_np = float(np.median(dp_times)), float(np.median(mc_times))
    print(f"DP sweep (11 θ, grid {nodes}², {p['m_tilde'].shape[0]} stages, solves only):")
    print(f"  NumPy/SciPy   {dp_np:8.3f} s   (median of {repeats}, one process)")
    print(f"  Rust          {rust['dp_seconds']:8.3f} s   (median of the Rust runs, {rust['threads']} threads)")
    print(f"  ratio         {dp_np / rust['dp_seconds']:8.1f} x")
    print(f"  largest relative difference in the optimal costs: {rel:.2e}  (required ≤ 1e-6)")
    print(f"Monte Carlo (VoIP θ = {rust['mc_theta']}, 1000 trials, {steps} plant-steps):")
    print(f"  NumPy         {mc_np:8.4f} s   {steps / mc_np / 1e6:7.2f} M plant-steps/s")
    print(f"  Rust          {rust['mc_seconds']:8.4f} s   {rust['mc_plant_steps'] / rust['mc_seconds'] / 1e6:7.2f} M plant-steps/s")
    print(f"  ratio         {mc_np / rust['mc_seconds']:8.1f} x")
    z = abs(mean - rust["mc_total_cost"]) / np.hypot(se, rust["mc_total_cost_se"])
    print(f"  total cost    NumPy {mean:.5f} ± {se:.5f}, Rust {rust['mc_total_cost']:.5f} ± {rust['mc_total_cost_se']:.5f} (|Δ|/SE = {z:.2f}; independent streams)")
    if not rel <= 1e-6:
        sys.exit("the two DP implementations disagree: the ratio means nothing")


if __name__ == "__main__":
    main()
