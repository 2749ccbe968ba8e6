#!/usr/bin/env python3
"""GTSAM's preintegration on bench_inertial's kind of readings (200 Hz, rates about 1 rad/s), one thread, through the
Python binding: PreintegratedImuMeasurementsManifold (the scheme rayslam implements) and the default tangent one.
The binding's own cost per call is estimated with a call that converts the same two arrays and does no work (the
ConstantBias constructor) and subtracted.

    python bench/gtsam_imu.py [--readings N] [--repeats R]
"""
import argparse
import statistics
import sys
import time

try:
    import numpy as np
    import gtsam
except ImportError as e:
    print("gtsam_imu: %s: skipped" % e)
    sys.exit(0)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--readings", type=int, default=20000)
    ap.add_argument("--repeats", type=int, default=5)
    args = ap.parse_args()
    rng = np.random.default_rng(5)
    gyro = [rng.normal(size=3) for _ in range(args.readings)]
    accel = [rng.normal(size=3) + [0, 0, 9.81] for _ in range(args.readings)]
    p = gtsam.PreintegrationParams.MakeSharedU(9.81)
    p.setGyroscopeCovariance(np.eye(3) * 1.6968e-4 ** 2)
    p.setAccelerometerCovariance(np.eye(3) * 2.0e-3 ** 2)
    p.setIntegrationCovariance(np.zeros((3, 3)))
    for name, cls in (("manifold", gtsam.PreintegratedImuMeasurementsManifold),
                      ("tangent (default)", gtsam.PreintegratedImuMeasurements)):
        per, base = [], []
        for _ in range(args.repeats):
            pim = cls(p, gtsam.imuBias.ConstantBias())
            t0 = time.perf_counter()
            for a, w in zip(accel, gyro):
                pim.integrateMeasurement(a, w, 0.005)
            t1 = time.perf_counter()
            for a, w in zip(accel, gyro):
                gtsam.imuBias.ConstantBias(a, w)
            t2 = time.perf_counter()
            per.append((t1 - t0) / args.readings * 1e9)
            base.append((t2 - t1) / args.readings * 1e9)
        m, b = statistics.median(per), statistics.median(base)
        print("gtsam %-18s integrateMeasurement: median %.0f ns per reading through Python, %.0f ns of it the "
              "binding's per-call cost (ConstantBias(a, w)): about %.0f ns in C++" % (name, m, b, m - b))


if __name__ == "__main__":
    main()
