"""rayslam.System over Python predictors: the README demo from Python equals rayslam-demo; predictor errors
(exceptions with their traceback, wrong shapes, NaN) leave the System usable; the asynchronous backend calls the
predictor from its thread; torch predictions."""
from __future__ import annotations

import json
import os
import pathlib
import subprocess
import sys

import numpy as np
import pytest

import rayslam

ROOT = pathlib.Path(__file__).resolve().parents[2]


def small_trajectory(n=12):
    """A short sideways path (TUM rows) that makes a few keyframes at 64×48."""
    t = np.arange(n) / 10.0
    xi = np.zeros((n, 3))
    xi[:, 1] = 0.06 * np.arange(n)
    return np.column_stack([t, 0.05 * np.arange(n), np.zeros(n), np.zeros(n), rayslam.SO3.exp(xi)])


def make(predictor=None, n=12, **cfg_fields):
    gt = small_trajectory(n)
    net = rayslam.SyntheticNetwork(np.ascontiguousarray(gt[:, 1:]), width=64, height=48, noise="default", seed=3)
    cfg = rayslam.SystemConfig()
    cfg.width, cfg.height = 64, 48
    for k, v in cfg_fields.items():
        setattr(cfg, k, v)
    return gt, net, cfg, rayslam.System(cfg, predictor(net) if predictor else net, policy="seq")


def test_the_python_example_equals_rayslam_demo(program):
    demo = program("rayslam-demo")
    opts = ["--trajectory", "synthetic:loop", "--frames", "20", "--stride", "4", "--width", "64", "--height", "48",
            "--policy", "seq"]
    env = dict(os.environ)
    py = subprocess.run([sys.executable, str(ROOT / "examples/python/slam_synthetic.py"), *opts], env=env,
                        capture_output=True, text=True)
    assert py.returncode in (0, 2), py.stderr
    c = subprocess.run([demo, *opts], capture_output=True, text=True)
    a, b = json.loads(py.stdout.strip().splitlines()[-1]), json.loads(c.stdout.strip().splitlines()[-1])
    assert b["keyframes"] >= 2
    for k in ["frames", "keyframes", "lost_frames"]:
        assert a[k] == b[k], k
    for k in ["ate_all_m", "ate_kf_m"]:
        assert a[k] == pytest.approx(b[k], abs=2e-6), k  # the demo prints 6 decimals


def test_a_run_gives_poses_keyframes_and_a_map():
    gt, net, cfg, slam = make()
    outcomes = [slam.process(f, float(row[0]))["outcome"] for f, row in enumerate(gt)]
    assert outcomes[0] == "initialized" and "lost" not in outcomes
    poses = slam.frame_poses()
    assert poses["T_WC"].shape == (len(gt), 8) and (poses["keyframe"] >= 0).all()
    est = np.column_stack([poses["timestamp"], poses["T_WC"][:, :7]])
    assert rayslam.ate(gt, est)["rmse"] < 0.01
    m = slam.dense_map()
    assert m["points"].shape[1] == 3 and len(m["points"]) == len(m["conf"]) > 1000
    assert slam.state()["frames"] == len(gt)


class Flaky:
    """The synthetic network, raising or returning bad predictions on request."""

    def __init__(self, net):
        self.net, self.mode = net, None

    def mono(self, f):
        return self._bad(self.net.mono(f))

    def pair(self, i, j):
        ii, ji = self.net.pair(i, j)
        return self._bad(ii), ji

    def _bad(self, p):
        if self.mode == "raise":
            raise RuntimeError("boom in the network")
        if self.mode == "shape":
            p["X"] = p["X"][:, :10]
        if self.mode == "nan":
            p["X"][5, 7] = np.nan
        if self.mode == "missing":
            del p["Q"]
        return p


def test_predictor_errors_propagate_and_the_system_stays_usable():
    gt, net, cfg, _ = make()
    flaky = Flaky(net)
    slam = rayslam.System(cfg, flaky, policy="seq")
    slam.process(0, float(gt[0, 0]))
    for mode, err, text in [("raise", RuntimeError, "boom in the network"), ("shape", ValueError, r"'X' has shape"),
                            ("nan", ValueError, "non-finite point"), ("missing", TypeError, "missing 'Q'")]:
        flaky.mode = mode
        with pytest.raises(err, match=text) as e:
            slam.process(1, float(gt[1, 0]))
        if mode == "raise":
            assert any("_bad" in str(tb.name) for tb in e.traceback)  # the Python traceback survives
    flaky.mode = None
    for f in range(1, len(gt)):
        assert slam.process(f, float(gt[f, 0]))["outcome"] != "lost"
    assert len(slam.frame_poses()["frame"]) == len(gt)


def test_asynchronous_backend_calls_the_predictor_from_its_thread():
    import threading

    class Counting:
        def __init__(self, net):
            self.net, self.threads = net, set()

        def mono(self, f):
            self.threads.add(threading.get_ident())
            return self.net.mono(f)

        def pair(self, i, j):
            self.threads.add(threading.get_ident())
            return self.net.pair(i, j)

    gt, net, cfg, _ = make()
    cfg.asynchronous = True
    pred = Counting(net)
    slam = rayslam.System(cfg, pred, policy="par", threads=2)
    for f, row in enumerate(gt):
        slam.process(f, float(row[0]))
    slam.wait_backend()
    assert len(pred.threads) >= 2  # the main thread and the backend's
    del slam  # destroyed with a backend thread: no deadlock on the GIL


def test_calibrated_system_and_bad_arguments():
    gt, net, cfg, _ = make()
    slam = rayslam.System(cfg, net, policy="seq", camera=net.camera)
    for f, row in enumerate(gt):
        assert slam.process(f, float(row[0]))["outcome"] != "lost"
    with pytest.raises(ValueError, match="policy must be 'seq' or 'par'"):
        rayslam.System(cfg, net, policy="gpu")
    with pytest.raises(TypeError, match=r"mono\(frame\) and pair\(i, j\)"):
        rayslam.System(cfg, object())
    with pytest.raises(ValueError, match="camera must be"):
        rayslam.System(cfg, net, camera=(1.0, 2.0))


def test_torch_predictions():
    torch = pytest.importorskip("torch")

    class Torch:
        def __init__(self, net):
            self.net = net

        def mono(self, f):
            return {k: torch.from_numpy(v) for k, v in self.net.mono(f).items()}

        def pair(self, i, j):
            return tuple({k: torch.from_numpy(v).half() if k == "D" else torch.from_numpy(v) for k, v in p.items()}
                         for p in self.net.pair(i, j))

    gt, net, cfg, slam = make(Torch)
    for f, row in enumerate(gt):
        assert slam.process(f, float(row[0]))["outcome"] != "lost"
