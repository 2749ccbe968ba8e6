#!/usr/bin/env python3
"""pycolmap (COLMAP's LO-RANSAC) on bench_geometry's inputs: PnP (estimate_and_refine_absolute_pose) and the
essential matrix (estimate_essential_matrix), with bench_geometry's threshold, confidence and 10 000-sample cap, one
thread, and its success metrics. Run `bench_geometry --dump DIR` first, then `python bench/pycolmap_geometry.py DIR`.
Prints one line per benchmark: median time of 5 runs over all frames / pairs, success rate, median errors."""
import math
import statistics
import sys
import time

import numpy as np

try:
    import pycolmap
except ImportError:
    print("pycolmap_geometry: pycolmap is not installed (pip install pycolmap)")
    sys.exit(77)


def quat_to_matrix(w, x, y, z):
    n = math.sqrt(w * w + x * x + y * y + z * z)
    w, x, y, z = w / n, x / n, y / n, z / n
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                     [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                     [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])


def read(path, tag, width):
    with open(path) as f:
        head = f.readline().split()
        cam = dict(fx=float(head[1]), fy=float(head[2]), cx=float(head[3]), cy=float(head[4]),
                   w=int(head[5]), h=int(head[6]), threshold=float(head[8]), confidence=float(head[10]))
        items = []
        line = f.readline()
        while line:
            p = line.split()
            assert p[0] == tag
            n = int(p[1])
            q = [float(v) for v in p[2:9]]
            data = np.array([[float(v) for v in f.readline().split()] for _ in range(n)]).reshape(n, width)
            items.append((quat_to_matrix(*q[:4]), np.array(q[4:7]), data))
            line = f.readline()
    return cam, items


def rot_deg(Ra, Rb):
    c = (np.trace(Ra.T @ Rb) - 1) / 2
    return math.degrees(math.acos(max(-1.0, min(1.0, c))))


def timed(fn, items, repeats=5):
    times, out = [], None
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = [fn(it) for it in items]
        times.append(time.perf_counter() - t0)
    return statistics.median(times), out


def ransac_options(opts, cam):
    opts.max_error = cam["threshold"]
    opts.confidence = cam["confidence"]
    opts.max_num_trials = 10000
    opts.min_num_trials = 0  # adaptive stopping alone, as bench_geometry's RANSACs
    opts.random_seed = 0
    opts.num_threads = 1


def main(d):
    for p in (0, 30, 60):
        cam, frames = read(f"{d}/pnp_{p}.txt", "frame", 5)
        camera = pycolmap.Camera(model="PINHOLE", width=cam["w"], height=cam["h"],
                                 params=[cam["fx"], cam["fy"], cam["cx"], cam["cy"]])
        est = pycolmap.AbsolutePoseEstimationOptions()
        ransac_options(est.ransac, cam)
        ref = pycolmap.AbsolutePoseRefinementOptions()

        def pnp(it):
            return pycolmap.estimate_and_refine_absolute_pose(np.ascontiguousarray(it[2][:, :2]),
                                                              np.ascontiguousarray(it[2][:, 2:]), camera, est, ref)

        t, res = timed(pnp, frames)
        rot, cen, ok = [], [], 0
        for (R, tr, _), r in zip(frames, res):
            if r is None:
                continue
            T = r["cam_from_world"]
            Re, te = T.rotation.matrix(), np.asarray(T.translation)
            dr = rot_deg(Re, R)
            dc = np.linalg.norm(-Re.T @ te + R.T @ tr)
            if dr < 1 and dc < 0.05:
                ok += 1
                rot.append(dr)
                cen.append(dc)
        print(f"pycolmap PnP {p:2d} %: {1000 * t:8.1f} ms per {len(frames)} frames, success {ok / len(frames):.2f}, "
              f"{statistics.median(rot) if rot else float('nan'):.4f} deg / "
              f"{1000 * statistics.median(cen) if cen else float('nan'):.2f} mm")

        cam, pairs = read(f"{d}/pairs_{p}.txt", "pair", 4)
        eo = pycolmap.RANSACOptions()
        ransac_options(eo, cam)

        def essential(it):
            return pycolmap.estimate_essential_matrix(np.ascontiguousarray(it[2][:, :2]),
                                                      np.ascontiguousarray(it[2][:, 2:]), camera, camera, eo)

        t, res = timed(essential, pairs)
        rot, dirs, ok = [], [], 0
        for (R, tr, _), r in zip(pairs, res):
            if r is None:
                continue
            T = r["cam2_from_cam1"]
            Re, te = T.rotation.matrix(), np.asarray(T.translation)
            dr = rot_deg(Re, R)
            c = float(te @ tr) / (np.linalg.norm(te) * np.linalg.norm(tr))
            dd = math.degrees(math.acos(max(-1.0, min(1.0, c))))
            if dr < 1 and dd < 5:
                ok += 1
                rot.append(dr)
                dirs.append(dd)
        print(f"pycolmap essential {p:2d} %: {1000 * t:8.1f} ms per {len(pairs)} pairs, success {ok / len(pairs):.2f}, "
              f"{statistics.median(rot) if rot else float('nan'):.3f} deg / "
              f"{statistics.median(dirs) if dirs else float('nan'):.2f} deg")


if __name__ == "__main__":
    if len(sys.argv) != 2:
        sys.exit("usage: pycolmap_geometry.py DIR (from bench_geometry --dump DIR)")
    main(sys.argv[1])
