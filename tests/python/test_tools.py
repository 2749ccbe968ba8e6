"""rayslam.pgo and rayslam.ate return what the programs print (their JSON line), on files and on arrays."""
from __future__ import annotations

import json
import subprocess

import numpy as np
import pytest

import rayslam


def last_json(cmd):
    out = subprocess.run(cmd, capture_output=True, text=True).stdout.strip().splitlines()[-1]
    return json.loads(out)


def test_pgo_equals_rayslam_pgo(shared_data, program, tmp_path):
    g2o = str(shared_data / "posegraph" / "smallGrid3D.g2o")
    out = tmp_path / "out.g2o"
    r = rayslam.pgo(g2o, init="chordal", out=str(out))
    cli = last_json([program("rayslam-pgo"), g2o, "--init", "chordal"])
    default, cli_default = rayslam.pgo(g2o), last_json([program("rayslam-pgo"), g2o])
    assert default["init"] == "auto" and default["start"] in ("chordal", "file")
    for ours, theirs in ((r, cli), (default, cli_default)):
        for key, value in theirs.items():
            if key == "time_s":
                continue
            assert ours[key] == pytest.approx(value, rel=1e-6) if isinstance(value, float) else ours[key] == value, key
    assert r["T_WC"].shape == (r["poses"], 7)
    assert out.exists() and out.stat().st_size > 0
    with pytest.raises(ValueError, match="method must be auto, gn, lm or dogleg"):
        rayslam.pgo(g2o, method="newton")
    with pytest.raises(ValueError, match="init must be auto, file or chordal"):
        rayslam.pgo(g2o, init="odometry")
    with pytest.raises(ValueError):
        rayslam.pgo(str(shared_data / "no-such-file.g2o"))


def test_ate_equals_rayslam_ate_on_files_and_arrays(shared_data, program):
    tum = shared_data / "trajectories" / "tum_rgbd"
    gt, est = str(tum / "fr1_xyz_groundtruth.txt"), str(tum / "estimates_evo" / "freiburg1_xyz-rgbdslam.txt")
    r = rayslam.ate(gt, est)
    cli = last_json([program("rayslam-ate"), gt, est])
    for key, value in cli.items():
        assert r[key] == pytest.approx(value, rel=1e-6) if isinstance(value, float) else r[key] == value, key
    rows = lambda p: np.loadtxt(p, comments="#")
    ra = rayslam.ate(rows(gt), rows(est), align="se3")
    rf = rayslam.ate(gt, est, align="se3")
    assert ra["pairs"] == rf["pairs"] and ra["rmse"] == pytest.approx(rf["rmse"], rel=1e-9)
    with pytest.raises(ValueError, match=r"argument 'est' has shape \(3, 7\)"):
        rayslam.ate(rows(gt), np.zeros((3, 7)))
    with pytest.raises(ValueError, match="no unit quaternion"):
        rayslam.ate(rows(gt), np.zeros((5, 8)))
