"""The README demo from Python: the whole SLAM system on the synthetic MASt3R-like predictor, along the real TUM
fr1_xyz trajectory of ../shared/data (or a synthetic loop where it is absent), scored by the ATE.

    python examples/python/slam_synthetic.py [--frames 80] [--stride 10] [--width 512] [--height 384]
                                             [--noise default] [--policy par] [--seed 1]
                                             [--trajectory FILE|synthetic:loop]

The last stdout line is JSON: frames, keyframes, lost_frames, ate_all_m, ate_kf_m, seconds. The configuration is
rayslam-demo's (the reference's plus its three tracking departures), so with the same options the numbers equal the
C++ demo's.
"""
from __future__ import annotations

import argparse
import json
import math
import pathlib
import sys
import time

import numpy as np

import rayslam


def synthetic_loop(n: int) -> np.ndarray:
    """rayslam-demo's synthetic:loop: a slow quarter turn, TUM rows."""
    a = 0.5 * math.pi * np.arange(n) / n
    xi = np.zeros((n, 3))
    xi[:, 1] = a
    q = rayslam.SO3.exp(xi)
    return np.column_stack([np.arange(n) / 30.0, np.sin(a), np.zeros(n), 0.3 * a, q])


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=80)
    ap.add_argument("--stride", type=int, default=10)
    ap.add_argument("--width", type=int, default=512)
    ap.add_argument("--height", type=int, default=384)
    ap.add_argument("--noise", default="default", choices=["none", "default", "heavy"])
    ap.add_argument("--policy", default="par", choices=["seq", "par"])
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--trajectory", default=None,
                    help="a trajectory file or synthetic:loop (default: fr1_xyz of ../shared/data)")
    a = ap.parse_args()

    root = pathlib.Path(__file__).resolve().parents[2]
    path = a.trajectory or str(root.parent / "shared/data/trajectories/tum_rgbd/fr1_xyz_groundtruth.txt")
    if a.trajectory == "synthetic:loop":
        traj = synthetic_loop(a.frames * a.stride)
    elif a.trajectory or pathlib.Path(path).exists():
        traj = rayslam.read_trajectory(path)
    else:
        print(f"slam_synthetic: {path} is absent: using a synthetic loop", file=sys.stderr)
        traj = synthetic_loop(a.frames * a.stride)
    gt = traj[: a.frames * a.stride : a.stride]

    net = rayslam.SyntheticNetwork(np.ascontiguousarray(gt[:, 1:]), width=a.width, height=a.height, noise=a.noise,
                                   seed=a.seed)
    cfg = rayslam.SystemConfig()
    cfg.width, cfg.height = a.width, a.height
    cfg.use_tracking_departures()
    slam = rayslam.System(cfg, net, policy=a.policy)
    t0 = time.perf_counter()
    for f, row in enumerate(gt):
        r = slam.process(f, float(row[0]))
        if r["outcome"] not in ("tracked", "initialized") or f % 20 == 0:
            print(f"frame {f}/{len(gt) - 1}: {r['outcome']} (keyframe {r['keyframe']}, match {r['match_frac']:.2f})",
                  file=sys.stderr)
    slam.wait_backend()
    seconds = time.perf_counter() - t0

    poses = slam.frame_poses()
    tracked = poses["keyframe"] >= 0
    est = np.column_stack([poses["timestamp"], poses["T_WC"][:, :7]])[tracked]
    kfs = slam.keyframes()
    est_kf = np.column_stack([kfs["timestamp"], kfs["T_WC"][:, :7]])
    state = slam.state()
    out = {
        "frames": int(len(poses["frame"])),
        "keyframes": int(len(kfs["frame"])),
        "lost_frames": int(state["lost_frames"]),
        "ate_all_m": rayslam.ate(gt, est)["rmse"] if len(est) >= 3 else None,
        "ate_kf_m": rayslam.ate(gt, est_kf)["rmse"] if len(est_kf) >= 3 else None,
        "seconds": round(seconds, 3),
    }
    print(json.dumps(out))
    return 0 if out["lost_frames"] == 0 else 2


if __name__ == "__main__":
    sys.exit(main())
