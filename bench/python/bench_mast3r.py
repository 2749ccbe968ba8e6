"""rayslam.mast3r at 512×384 on CUDA tensors (and the CPU for the same calls), the shapes of bench_gpu's rows: the
projective LM for one pair, refinement of one pair (fp16 descriptors), and the ray-mode backend over 20 keyframes
and 58 directed edges, 10 iterations. The matching calls get a rendered pair of the synthetic network rayslam-demo
runs, prepared as MASt3R-SLAM prepares them (the LM: image i's rays with their image gradients, image j's points in
frame i as target rays, the pixel grid as the start; refinement: from the LM's matches truncated to integers) — their
memory access follows how coherent neighbouring matches are, so random inputs would measure another workload. The
backend gets inputs of the right shapes (a plane seen by shifted cameras, every match valid). Prints one JSON line
of medians (ms).

    python bench/python/bench_mast3r.py [--repeats 20] [--cpu-repeats 3]   (--cpu-repeats 0: CUDA only)
"""
from __future__ import annotations

import argparse
import json
import statistics
import time

import numpy as np

import rayslam.mast3r as backends
from rayslam import Sim3, SyntheticNetwork, _rayslam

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
    return dict(Twc=Twc, Xs=Xs, Cs=Cs, ii=ii, jj=jj, idx=idx, valid=valid, Q=Q, **match_inputs())


def match_inputs():
    """A rendered pair: camera j 5 cm and 5° from camera i."""
    h = np.radians(5.0) / 2
    poses = np.array([[0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0], [0.05, 0.01, 0.02, 0.0, np.sin(h), 0.0, np.cos(h)]])
    ii, ji = SyntheticNetwork(poses, width=W, height=H, noise="default", seed=1).pair(0, 1)
    unit = lambda X: X / np.linalg.norm(X, axis=-1, keepdims=True)
    r = unit(ii["X"].astype(np.float64))
    rays = np.concatenate([r, np.gradient(r, axis=1), np.gradient(r, axis=0)], -1)[None].astype(np.float32)
    q = unit(ji["X"].reshape(1, H * W, 3).astype(np.float64)).astype(np.float32)
    u, v = np.meshgrid(np.arange(W), np.arange(H))
    p0 = np.stack([u.ravel(), v.ravel()], -1)[None].astype(np.float32)
    p, _ = backends.iter_proj(rays, q, p0, 10, 1e-8, 1e-6)
    return dict(rays=rays, q=q, p0=p0, D11=ii["D"][None].astype(np.float16),
                D21=ji["D"].reshape(1, H * W, 24).astype(np.float16), p1=p.astype(np.int64))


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
    for name, fn in calls(a, False).items() if args.cpu_repeats > 0 else ():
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
