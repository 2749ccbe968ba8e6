#!/usr/bin/env python3
"""Cross-checks rayslam's IMU preintegration and IMU factor against GTSAM's (PyPI gtsam, test-only): for the same
readings, noise and biases, the preintegrated ΔR, Δp, Δv, the covariance and the bias Jacobians equal
PreintegratedImuMeasurementsManifold's to 1e-9 (relative), and the factor's residual equals ImuFactor's error
(ImuFactorErrorMode.Legacy) for random states. Random readings, plus 1 s windows of the real KITTI IMU that ships
with the wheel (gtsam/Data/KittiEquivBiasedImu.txt). Skips (exit 77) without gtsam.

Conventions bridged here, each exact: GTSAM keeps the covariance's position and velocity rows in the frame of ΔR
(Σ_gtsam = D Σ Dᵀ, D = diag(I, ΔRᵀ, ΔRᵀ)); its error is e = −diag(I, R_jᵀR_i, R_jᵀR_i)·r; its bias Jacobians are
read from predict(), which is linear in the bias for Δp, Δv and Exp-linear for ΔR.

    gtsam_imu_crosscheck.py IMU_PREINTEGRATE_BINARY [--trials N] [--seed S]
"""
import argparse
import os
import subprocess
import sys

try:
    import numpy as np
    import gtsam
except ImportError as e:  # the peer is test-only: absent means skipped, not failed
    print("gtsam_imu_crosscheck: %s: skipped" % e)
    sys.exit(77)

G = 9.81


def rayslam_run(tool, noise, bias, steps, states):
    lines = ["%.17g %.17g %.17g %.17g" % tuple(noise), " ".join("%.17g" % x for x in bias), str(len(steps))]
    lines += [" ".join("%.17g" % x for x in s) for s in steps]
    lines.append(str(len(states)))
    for (si, sj, b) in states:
        for s in (si, sj):
            q = s.attitude().toQuaternion()
            lines.append(" ".join("%.17g" % x for x in [q.x(), q.y(), q.z(), q.w()] + list(s.position()) +
                                  list(s.velocity())))
        lines.append(" ".join("%.17g" % x for x in b))
    out = subprocess.run([tool], input="\n".join(lines) + "\n", capture_output=True, text=True, check=True).stdout
    rows = [np.array([float(v) for v in l.split()]) for l in out.strip().split("\n")]
    r = {"dt": rows[0][0], "R": rows[1].reshape(3, 3), "p": rows[2], "v": rows[3], "cov": rows[4].reshape(9, 9),
         "J": rows[5].reshape(9, 6), "res": rows[6:]}
    return r


def gtsam_params(noise):
    p = gtsam.PreintegrationParams.MakeSharedU(G)
    p.setGyroscopeCovariance(np.eye(3) * noise[0] ** 2)
    p.setAccelerometerCovariance(np.eye(3) * noise[1] ** 2)
    p.setIntegrationCovariance(np.zeros((3, 3)))
    p.setImuFactorErrorMode(gtsam.ImuFactorErrorMode.Legacy)
    return p


def integrate(pim, steps):
    for s in steps:
        pim.integrateMeasurement(np.array(s[3:6]), np.array(s[0:3]), s[6])
    return pim


def bias_jacobian(pim, bias):
    """∂[θ, p, v]/∂[b_a, b_g] from predict() at the identity state: exact for Δp, Δv (linear in the bias) and, for
    the θ row, Log(ΔRᵀ ΔR(b + h e)) / h with h small (ΔR(b) = ΔR Exp(J δb_g))."""
    s0 = gtsam.NavState(gtsam.Rot3(), np.zeros(3), np.zeros(3))
    T = pim.deltaTij()
    g = np.array([0, 0, -G])

    def deltas(b):
        pr = pim.predict(s0, gtsam.imuBias.ConstantBias(b[:3], b[3:]))
        return pr.attitude(), pr.position() - 0.5 * g * T * T, pr.velocity() - g * T

    R0, p0, v0 = deltas(bias)
    J = np.zeros((9, 6))
    for c in range(6):
        h = 1.0 if c < 3 else 1e-4
        e = np.zeros(6)
        e[c] = h
        Rc, pc, vc = deltas(bias + e)
        J[0:3, c] = gtsam.Rot3.Logmap(R0.between(Rc)) / h
        J[3:6, c] = (pc - p0) / h
        J[6:9, c] = (vc - v0) / h
    return J


def random_state(rng):
    return gtsam.NavState(gtsam.Rot3.Expmap(rng.normal(size=3)), 3 * rng.normal(size=3), rng.normal(size=3))


def compare(tool, noise, bias, steps, rng, worst, n_states=5):
    pim = integrate(gtsam.PreintegratedImuMeasurementsManifold(
        gtsam_params(noise), gtsam.imuBias.ConstantBias(bias[:3], bias[3:])), steps)
    states = []
    for _ in range(n_states):
        si = random_state(rng)
        b = bias + np.concatenate([0.02 * rng.normal(size=3), 0.002 * rng.normal(size=3)])
        pred = pim.predict(si, gtsam.imuBias.ConstantBias(b[:3], b[3:]))
        sj = random_state(rng) if rng.random() < 0.5 else gtsam.NavState(
            pred.attitude().compose(gtsam.Rot3.Expmap(0.05 * rng.normal(size=3))),
            pred.position() + 0.1 * rng.normal(size=3), pred.velocity() + 0.1 * rng.normal(size=3))
        states.append((si, sj, b))
    r = rayslam_run(tool, noise, bias, steps, states)

    def rel(a, b):
        return float(np.max(np.abs(a - b)) / max(1.0, np.max(np.abs(b))))

    dR = pim.deltaRij().matrix()
    worst["dt"] = max(worst["dt"], abs(r["dt"] - pim.deltaTij()) / pim.deltaTij())
    worst["delta"] = max(worst["delta"], rel(r["R"], dR), rel(r["p"], pim.deltaPij()), rel(r["v"], pim.deltaVij()))
    D = np.eye(9)
    D[3:6, 3:6] = dR.T
    D[6:9, 6:9] = dR.T
    cov_g = pim.preintMeasCov()
    worst["covariance"] = max(worst["covariance"],
                              float(np.max(np.abs(D @ r["cov"] @ D.T - cov_g)) / np.max(np.abs(cov_g))))
    worst["bias_jacobian"] = max(worst["bias_jacobian"], rel(r["J"], bias_jacobian(pim, bias)))
    for (si, sj, b), res in zip(states, r["res"]):
        e_gtsam = sj.localCoordinates(pim.predict(si, gtsam.imuBias.ConstantBias(b[:3], b[3:])))
        M = sj.attitude().matrix().T @ si.attitude().matrix()
        e_ours = -np.concatenate([res[0:3], M @ res[3:6], M @ res[6:9]])
        worst["factor_error"] = max(worst["factor_error"], rel(e_ours, e_gtsam))


def check_error_formula(rng):
    """The Legacy error used above is ImuFactor.evaluateError in this GTSAM version (checked on its default
    preintegration, which ImuFactor takes)."""
    p = gtsam_params([1e-3, 1e-2])
    pim = gtsam.PreintegratedImuMeasurements(p, gtsam.imuBias.ConstantBias())
    for _ in range(20):
        pim.integrateMeasurement(rng.normal(size=3) + [0, 0, G], rng.normal(size=3), 0.005)
    f = gtsam.ImuFactor(0, 1, 2, 3, 4, pim)
    worst = 0.0
    for _ in range(20):
        si, sj = random_state(rng), random_state(rng)
        b = gtsam.imuBias.ConstantBias(0.1 * rng.normal(size=3), 0.01 * rng.normal(size=3))
        e = f.evaluateError(si.pose(), si.velocity(), sj.pose(), sj.velocity(), b)
        worst = max(worst, float(np.max(np.abs(e - sj.localCoordinates(pim.predict(si, b))))))
    return worst


def kitti_windows(max_windows):
    path = os.path.join(os.path.dirname(gtsam.__file__), "Data", "KittiEquivBiasedImu.txt")
    if not os.path.exists(path):
        return []
    data = np.loadtxt(path, skiprows=2)  # Time dt ax ay az wx wy wz (the first row's dt is a timestamp)
    windows = []
    for start in range(0, len(data) - 100, max(1, (len(data) - 100) // max_windows))[:max_windows]:
        w = data[start:start + 100]
        windows.append([list(r[5:8]) + list(r[2:5]) + [r[1]] for r in w])
    return windows


def gtsam_version():
    try:
        from importlib.metadata import version
        return version("gtsam")
    except Exception:  # noqa: BLE001 - only for the report line
        return "?"


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("tool")
    ap.add_argument("--trials", type=int, default=200)
    ap.add_argument("--seed", type=int, default=20261222)
    ap.add_argument("--tolerance", type=float, default=1e-9)
    args = ap.parse_args()
    rng = np.random.default_rng(args.seed)
    keys = ["dt", "delta", "covariance", "bias_jacobian", "factor_error"]
    worst = {k: 0.0 for k in keys}
    for trial in range(args.trials):
        n = int(rng.integers(1, 400))
        noise = [10 ** rng.uniform(-4, -2), 10 ** rng.uniform(-3, -1), 1e-5, 1e-3]
        bias = np.concatenate([0.1 * rng.normal(size=3), 0.01 * rng.normal(size=3)])
        steps = [list(rng.normal(size=3)) + list(3 * rng.normal(size=3) + [0, 0, G]) + [rng.uniform(0.001, 0.02)]
                 for _ in range(n)]
        compare(args.tool, noise, bias, steps, rng, worst)
    synthetic = dict(worst)
    windows = kitti_windows(40)
    kitti = {k: 0.0 for k in keys}
    for steps in windows:  # the metadata's densities (AccelerometerSigma 0.01, GyroscopeSigma 1.75e-4)
        compare(args.tool, [1.75e-4, 0.01, 2.91e-6, 1.67e-4], np.zeros(6), steps, rng, kitti)
    formula = check_error_formula(rng)
    print("gtsam %s, %d random problems (1-400 readings), max relative difference: %s" % (
        gtsam_version(), args.trials, ", ".join("%s %.2e" % (k, synthetic[k]) for k in keys)))
    print("real KITTI IMU, %d windows of 100 readings (1 s): %s" % (
        len(windows), ", ".join("%s %.2e" % (k, kitti[k]) for k in keys)))
    print("ImuFactor.evaluateError vs the Legacy formula: %.2e" % formula)
    bad = [k for k in keys if not (synthetic[k] <= args.tolerance and kitti[k] <= args.tolerance)]
    if formula > 1e-12:
        bad.append("ImuFactor's error is not x_j.localCoordinates(predict(x_i, b)) in this GTSAM version")
    if bad:
        print("FAILED: %s above %g" % (", ".join(bad), args.tolerance))
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
