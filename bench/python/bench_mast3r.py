"""rayslam.mast3r at 512×384 on CUDA tensors (and the CPU for the same calls), the shapes of bench_gpu's rows: the
projective LM for one pair, refinement of one pair (fp16 descriptors), and the ray-mode backend over 20 keyframes
and 58 directed edges, 10 iterations. Synthetic inputs of the right shapes (a plane seen by shifted cameras): the
kernels' work per call does not depend on the values. Prints one JSON line of medians (ms).

    python bench/python/bench_mast3r.py [--repeats 20] [--cpu-repeats 3]
"""
from __future__ import annotations

import argparse
import json
import statistics
import time

import numpy as np

import rayslam.mast3r as backends
from rayslam import Sim3, _rayslam

W, H, N, E = 512, 384, 20, 58


def problem(rng):
    u, v = np.meshgrid(np.arange(W), np.arange(H))
    X = np.stack([(u - W / 2) / 400.0 * 2.0, (v - H / 2) / 400.0 * 2.0, np.full(u.shape, 2.0)], -1).reshape(-1, 3)
    Xs = np.repeat(X[None].astype(np.float32), N, 0) + 0.001 * rng.normal(size=(N, W * H, 3)).astype(np.float32)
    Cs = np.full((N, W * H, 1), 2.0, np.float32)
    pairs = [(k, k + 1) for k in range(N - 1)] + [(k, k + 2) for k in range(N - 10)]
    ii = np.array([a for a, b in pairs] + [b for a, b in pairs], np.int64)[:E]
    jj = np.array([b for a, b in pairs] + [a for a, b in pairs], np.int64)[:E]
    idx = np.repeat(np.arange(W * H, dtype=np.int64)[None], E, 0)
    valid = np.ones((E, W * H, 1), bool)
    Q = np.full((E, W * H, 1), 2.0, np.float32)
    xi = np.zeros((N, 7))
    xi[:, 0] = 0.01 * np.arange(N)
    xi[1:] += 0.001 * rng.normal(size=(N - 1, 7))
    Twc = Sim3.exp(xi).astype(np.float32)
    r = X / np.linalg.norm(X, axis=1, keepdims=True)
    rays = np.concatenate([r, np.full((W * H, 6), 1e-3)], 1).reshape(1, H, W, 9).astype(np.float32)
    q = r[None].astype(np.float32)
    p0 = np.stack([u.ravel(), v.ravel()], -1)[None].astype(np.float32) + 0.3
    D11 = rng.normal(size=(1, H, W, 24)).astype(np.float16)
    D21 = rng.normal(size=(1, H * W, 24)).astype(np.float16)
    p1 = p0.astype(np.int64)
    return dict(Twc=Twc, Xs=Xs, Cs=Cs, ii=ii, jj=jj, idx=idx, valid=valid, Q=Q, rays=rays, q=q, p0=p0, D11=D11,
                D21=D21, p1=p1)


def calls(a, dev):
    def backend():
        T = a["Twc"].clone() if dev else a["Twc"].copy()
        backends.gauss_newton_rays(T, a["Xs"], a["Cs"], a["ii"], a["jj"], a["idx"], a["valid"], a["Q"], 0.003, 10.0,
                                   0.0, 1.5, 10, 0.0)
    return {
        "iter_proj": lambda: backends.iter_proj(a["rays"], a["q"], a["p0"], 10, 1e-8, 1e-6),
        "refine_matches_fp16": lambda: backends.refine_matches(a["D11"], a["D21"], a["p1"], 3, 5),
        "gauss_newton_rays_20kf_58e_10it": backend,
    }


def median_ms(fn, repeats, sync):
    fn()  # warm-up (contexts, allocations)
    t = []
    for _ in range(repeats):
        sync()
        t0 = time.perf_counter()
        fn()
        sync()
        t.append(1e3 * (time.perf_counter() - t0))
    return statistics.median(t)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeats", type=int, default=20)
    ap.add_argument("--cpu-repeats", type=int, default=3)
    args = ap.parse_args()
    a = problem(np.random.default_rng(1))
    out = {}
    for name, fn in calls(a, False).items():
        out["cpu_" + name] = median_ms(fn, args.cpu_repeats, lambda: None)
    try:
        import torch
    except ImportError:
        torch = None
    if torch is not None and torch.cuda.is_available() and _rayslam.cuda_available():
        g = {k: torch.from_numpy(v).cuda() for k, v in a.items()}
        out["card"] = torch.cuda.get_device_name()
        for name, fn in calls(g, True).items():
            out["cuda_" + name] = median_ms(fn, args.repeats, torch.cuda.synchronize)
    print(json.dumps({k: (round(v, 3) if isinstance(v, float) else v) for k, v in out.items()}))


if __name__ == "__main__":
    main()
