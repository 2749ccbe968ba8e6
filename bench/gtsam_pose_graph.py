#!/usr/bin/env python3
"""GTSAM 4.3 (PyPI) on bench_pose_graph's g2o files, on g2o's objective: Gauss-Newton and Levenberg-Marquardt from
the file's poses, pose 0 held by a constraint, at most 100 iterations, the relative decrease 1e-6 (bench_pose_graph's
stop rule). Prints per file and optimiser the iterations, the final g2o chi2 and the median time of --repetitions
solves (graph and values built outside the timing, as bench_pose_graph times the solve).

g2o's error is e = [t(D), vec(q(D))], vec(q) ~ theta/2; GTSAM's Pose3 BetweenFactor error is Logmap(D) = [theta, t]
to first order. readG2o's own noise model takes the file's information matrix as if it were in GTSAM's order and
scale, which weights rotations 4x differently: a different function. Here each edge's information is mapped to the
same quadratic form, Omega_gtsam = P^T J^T Omega_g2o J P with J = diag(I, I/2) and P swapping [theta, t] into
[t, theta], so both solvers minimise g2o's chi2 to second order; the final chi2 printed is g2o's, from GTSAM's poses.

  OPENBLAS_NUM_THREADS=1 python bench/gtsam_pose_graph.py [--repetitions 5] FILE.g2o...
"""
import argparse
import statistics
import sys
import time

try:
    import gtsam
    import numpy as np
except ImportError:
    print("gtsam_pose_graph: gtsam (and numpy) is not installed (pip install gtsam)", file=sys.stderr)
    sys.exit(77)


def read_g2o(path):
    """VERTEX_SE3:QUAT and EDGE_SE3:QUAT records: poses {id: Pose3}, edges [(a, b, Pose3, 6x6 information)]."""
    poses, edges = {}, []

    def pose(v):
        x, y, z, qx, qy, qz, qw = v
        return gtsam.Pose3(gtsam.Rot3.Quaternion(qw, qx, qy, qz), gtsam.Point3(x, y, z))

    with open(path) as f:
        for line in f:
            tok = line.split()
            if not tok:
                continue
            if tok[0] == "VERTEX_SE3:QUAT":
                poses[int(tok[1])] = pose([float(t) for t in tok[2:9]])
            elif tok[0] == "EDGE_SE3:QUAT":
                a, b = int(tok[1]), int(tok[2])
                upper = [float(t) for t in tok[10:31]]
                om = np.zeros((6, 6))
                k = 0
                for i in range(6):
                    for j in range(i, 6):
                        om[i, j] = om[j, i] = upper[k]
                        k += 1
                edges.append((a, b, pose([float(t) for t in tok[3:10]]), om))
    return poses, edges


def g2o_equivalent_information(om):
    J = np.diag([1, 1, 1, 0.5, 0.5, 0.5])
    P = np.zeros((6, 6))
    P[3:, :3] = np.eye(3)  # GTSAM's theta (its first three) are g2o's last three
    P[:3, 3:] = np.eye(3)
    M = P.T @ J.T @ om @ J @ P  # rows/columns in GTSAM's [theta, t]
    return 0.5 * (M + M.T)


def g2o_chi2(edges, values):
    c = 0.0
    for a, b, z, om in edges:
        d = z.inverse().compose(values.atPose3(a).inverse().compose(values.atPose3(b)))
        q = d.rotation().toQuaternion()
        s = -1.0 if q.w() < 0 else 1.0
        e = np.concatenate([d.translation(), s * np.array([q.x(), q.y(), q.z()])])
        c += float(e @ om @ e)
    return c


def solve(path, repetitions):
    poses, edges = read_g2o(path)
    graph = gtsam.NonlinearFactorGraph()
    for a, b, z, om in edges:
        noise = gtsam.noiseModel.Gaussian.Information(g2o_equivalent_information(om))
        graph.add(gtsam.BetweenFactorPose3(a, b, z, noise))
    first = min(poses)
    graph.add(gtsam.NonlinearEqualityPose3(first, poses[first]))
    values = gtsam.Values()
    for k, p in poses.items():
        values.insert(k, p)
    rows = []
    for name, params, optimizer in (("GN", gtsam.GaussNewtonParams(), gtsam.GaussNewtonOptimizer),
                                    ("LM", gtsam.LevenbergMarquardtParams(), gtsam.LevenbergMarquardtOptimizer)):
        params.setRelativeErrorTol(1e-6)
        params.setAbsoluteErrorTol(0.0)
        params.setMaxIterations(100)
        params.setLinearSolverType("MULTIFRONTAL_CHOLESKY")
        times, result, iterations = [], None, 0
        for _ in range(repetitions):
            opt = optimizer(graph, values, params)
            t0 = time.perf_counter()
            result = opt.optimize()
            times.append(time.perf_counter() - t0)
            iterations = opt.iterations()
        rows.append((name, iterations, g2o_chi2(edges, result), statistics.median(times)))
    return len(poses), len(edges), rows


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--repetitions", type=int, default=5)
    ap.add_argument("files", nargs="+")
    a = ap.parse_args()
    print(f"gtsam {getattr(gtsam, '__version__', '?')}")
    for f in a.files:
        n, m, rows = solve(f, a.repetitions)
        for name, it, chi2, t in rows:
            print(f"{f}: {n} poses, {m} edges; GTSAM {name}: {it} iterations, g2o chi2 {chi2:.6f}, {1e3 * t:.1f} ms "
                  f"(median of {a.repetitions})")


if __name__ == "__main__":
    main()
