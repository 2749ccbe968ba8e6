#!/usr/bin/env python3
"""GTSAM 4.3 (PyPI) on the bundle-adjustment problems of bench_ba: BAL files (SfmData.FromBalFile) and Bundler files
(SfmData.FromBundlerFile), every camera (pose, f, k1, k2: PinholeCamera<Cal3Bundler>) and point free, unit noise, so
the error is BAL's cost; Levenberg-Marquardt with the relative decrease 1e-10 and at most 100 iterations (bench_ba's
stop rule). Prints per file the initial and final cost, iterations and the median time of --repetitions solves
(graph and values built outside the timing, as bench_ba times the solve).

  python bench/gtsam_ba.py [--repetitions 3] FILE...   (.out files are read as Bundler, others as BAL)
"""
import argparse
import statistics
import sys
import time

try:
    import gtsam
except ImportError:
    print("gtsam_ba: gtsam is not installed (pip install gtsam)", file=sys.stderr)
    sys.exit(77)


def solve(path, repetitions):
    data = gtsam.SfmData.FromBundlerFile(path) if path.endswith(".out") else gtsam.SfmData.FromBalFile(path)
    graph = data.generalSfmFactors()  # GeneralSFMFactor<PinholeCamera<Cal3Bundler>, Point3>, unit noise, no priors
    values = gtsam.initialCamerasAndPointsEstimate(data)  # cameras at keys 0..C-1, points at p0..
    params = gtsam.LevenbergMarquardtParams()
    params.setRelativeErrorTol(1e-10)
    params.setAbsoluteErrorTol(0.0)
    params.setMaxIterations(100)
    times, result, iterations = [], None, 0
    for _ in range(repetitions):
        opt = gtsam.LevenbergMarquardtOptimizer(graph, values, params)
        t0 = time.perf_counter()
        result = opt.optimize()
        times.append(time.perf_counter() - t0)
        iterations = opt.iterations()
    return (data.numberCameras(), data.numberTracks(), graph.error(values), graph.error(result), iterations,
            statistics.median(times))


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--repetitions", type=int, default=3)
    ap.add_argument("files", nargs="+")
    a = ap.parse_args()
    print(f"gtsam {getattr(gtsam, '__version__', '?')}")
    for f in a.files:
        c, p, f0, f1, it, t = solve(f, a.repetitions)
        print(f"{f}: {c} cameras, {p} points; cost {f0:.10e} -> {f1:.10e} in {it} iterations, {1e3 * t:.2f} ms "
              f"(median of {a.repetitions})")


if __name__ == "__main__":
    main()
