#!/usr/bin/env python3
"""Cross-checks rayslam's radial-tangential and equidistant cameras against OpenCV's projectPoints and
fisheye.projectPoints on random calibrations and random points: equal to 1e-9 px. Skips (exit 77) without cv2.

    opencv_crosscheck.py PROJECT_POINTS_BINARY [--trials N] [--seed S]
"""
import argparse
import subprocess
import sys

try:
    import numpy as np
    import cv2
except ImportError as e:  # the peer is test-only: absent means skipped, not failed
    print("opencv_crosscheck: %s: skipped" % e)
    sys.exit(77)


def rayslam_project(tool, model, params, w, h, pts):
    text = "%s %d %d %s\n" % (model, w, h, " ".join("%.17g" % p for p in params))
    text += "".join("%.17g %.17g %.17g\n" % tuple(p) for p in pts)
    out = subprocess.run([tool], input=text, capture_output=True, text=True, check=True).stdout.split("\n")
    uv = np.full((len(pts), 2), np.nan)
    for i, line in enumerate(out[:len(pts)]):
        if line != "invalid":
            uv[i] = [float(v) for v in line.split()]
    return uv


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("tool")
    ap.add_argument("--trials", type=int, default=50)
    ap.add_argument("--points", type=int, default=200)
    ap.add_argument("--seed", type=int, default=20261219)
    args = ap.parse_args()
    rng = np.random.default_rng(args.seed)
    worst = {"radtan": 0.0, "equidistant": 0.0}
    compared = {"radtan": 0, "equidistant": 0}
    for trial in range(args.trials):
        w, h = 640, 480
        f = rng.uniform(300, 700, 2)
        c = np.array([w / 2, h / 2]) + rng.uniform(-20, 20, 2)
        K = np.array([[f[0], 0, c[0]], [0, f[1], c[1]], [0, 0, 1.0]])
        # Points in front of the camera within about 45° of the axis (inside both models' valid regions).
        z = rng.uniform(0.5, 10, args.points)
        xy = rng.uniform(-0.8, 0.8, (args.points, 2)) * z[:, None]
        pts = np.column_stack([xy, z])
        zero = np.zeros(3)
        for model in ("radtan", "equidistant"):
            if model == "radtan":
                d = np.array([rng.uniform(-0.3, 0.3), rng.uniform(-0.1, 0.1), rng.uniform(-2e-3, 2e-3),
                              rng.uniform(-2e-3, 2e-3), rng.uniform(-0.02, 0.02)])
                ref, _ = cv2.projectPoints(pts.reshape(-1, 1, 3), zero, zero, K, d)
            else:
                d = np.array([rng.uniform(-0.05, 0.05), rng.uniform(-0.01, 0.01), rng.uniform(-3e-3, 3e-3),
                              rng.uniform(-5e-4, 5e-4)])
                ref, _ = cv2.fisheye.projectPoints(pts.reshape(-1, 1, 3), zero, zero, K, d)
            ref = ref.reshape(-1, 2)
            params = [f[0], f[1], c[0], c[1]] + list(d)
            ours = rayslam_project(args.tool, model, params, w, h, pts)
            ok = np.all(np.isfinite(ours), axis=1)
            if ok.sum() < 0.9 * len(pts):
                print("opencv_crosscheck: %s trial %d: only %d of %d points valid" % (model, trial, ok.sum(), len(pts)))
                return 1
            err = np.linalg.norm(ours[ok] - ref[ok], axis=1).max()
            worst[model] = max(worst[model], err)
            compared[model] += int(ok.sum())
    print("opencv_crosscheck: OpenCV %s, %d trials: radtan %d points, max %.3g px; equidistant %d points, max %.3g px"
          % (cv2.__version__, args.trials, compared["radtan"], worst["radtan"], compared["equidistant"],
             worst["equidistant"]))
    return 0 if max(worst.values()) <= 1e-9 else 1


if __name__ == "__main__":
    sys.exit(main())
