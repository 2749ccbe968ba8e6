"""rayslam.mast3r against the C++ engine: the arrays make_mast3r_case wrote (a synthetic 64×48 scene, three
keyframes, six directed edges matched by the engine) go through the drop-in functions and must come back with the
engine's numbers bit for bit — the LM, refinement in both arithmetics and both descriptor types, and the three
backends (Twc updated in place, dx, the final cost)."""
from __future__ import annotations

import numpy as np
import pytest

import rayslam.mast3r as backends
from rayslam import _rayslam

SIGMA = dict(sigma_ray=0.003, sigma_dist=10.0)
STOP = dict(C_thresh=0.0, Q_thresh=1.5, max_iter=10, delta_thresh=1e-8)


def edges(c, shift=0):
    return (c["ii"] + shift, c["jj"] + shift, c["idx_ii2jj"], c["valid_match"], c["Q"])


def test_iter_proj_equals_the_engine(mast3r_case):
    c = mast3r_case
    p, converged = backends.iter_proj(c["rays"], c["pts3d_norm"], c["p_init"], 10, 1e-8, 1e-6)
    assert p.dtype == np.float32 and converged.dtype == np.bool_
    assert np.array_equal(p, c["p"])
    assert np.array_equal(converged, c["converged"])
    assert converged.mean() > 0.5
    p_seq, _ = backends.iter_proj(c["rays"], c["pts3d_norm"], c["p_init"], 10, 1e-8, 1e-6, policy="seq")
    assert np.array_equal(p_seq, p)


@pytest.mark.parametrize("half", [False, True], ids=["f32", "f16"])
@pytest.mark.parametrize("reference", [False, True], ids=["rayslam_sums", "reference_sums"])
def test_refine_matches_equals_the_engine(mast3r_case, half, reference):
    c = mast3r_case
    D11, D21 = (c["D11_f16"], c["D21_f16"]) if half else (c["D11"], c["D21"])
    (out,) = backends.refine_matches(D11, D21, c["p1"], 3, 5, reference_arithmetic=reference)
    want = c["p1_refined" + ("_f16" if half else "") + ("_reference" if reference else "")]
    assert out.dtype == np.int64
    assert np.array_equal(out, want)
    (out32,) = backends.refine_matches(D11, D21, c["p1"].astype(np.int32), 3, 5, reference_arithmetic=reference)
    assert out32.dtype == np.int32 and np.array_equal(out32, want)


def run(name, c, shift=0, policy="seq", **extra):
    Twc = c["Twc0"].copy()
    info = {}
    if name == "rays":
        (dx,) = backends.gauss_newton_rays(Twc, c["Xs"], c["Cs"], *edges(c, shift), **SIGMA, **STOP, policy=policy,
                                           info=info)
    elif name == "calib":
        H, W = 48, 64
        (dx,) = backends.gauss_newton_calib(Twc, c["Xs"], c["Cs"], c["K"], *edges(c, shift), H, W, -10, 1e-6, 1.0,
                                            10.0, **STOP, policy=policy, info=info)
    else:
        (dx,) = backends.gauss_newton_points(Twc, c["Xs"], c["Cs"], *edges(c, shift), 0.05, **STOP, policy=policy,
                                             info=info)
    return Twc, dx, info


@pytest.mark.parametrize("name", ["rays", "calib", "points"])
def test_gauss_newton_equals_the_engine(mast3r_case, name):
    c = mast3r_case
    Twc, dx, info = run(name, c)
    assert np.array_equal(Twc[0], c["Twc0"][0])  # the gauge keyframe is kept
    assert np.array_equal(Twc, c[name + "_Twc"])  # updated in place, the engine's poses
    assert dx.shape == (2, 7) and dx.dtype == np.float32
    # The last step of a converged run is rounding-sized (≈ 1e-9): equal where the case was written on this machine,
    # within rounding where another CPU's BLAS wrote it.
    assert np.abs(dx - c[name + "_dx"]).max() <= 1e-12
    assert info["final_cost"] == pytest.approx(c[name + "_final_cost"][0], rel=1e-12)
    assert info["status"] == "ok" and info["used_edges"] == 6 and info["iterations"] >= 1
    assert not np.array_equal(Twc, c["Twc0"])
    # Keyframe ids are any int64 values: rows follow their sorted order.
    Twc2, dx2, _ = run(name, c, shift=1000)
    assert np.array_equal(Twc2, Twc) and np.array_equal(dx2, dx)
    # The parallel policy sums in another order: the same optimum to float precision.
    Twc3, _, _ = run(name, c, policy="par")
    assert np.abs(Twc3 - Twc).max() < 1e-5


def test_inputs_are_read_in_place(mast3r_case):
    c = mast3r_case
    for key in ["Xs", "idx_ii2jj", "valid_match", "Q"]:
        assert _rayslam._data_pointer(c[key]) == c[key].__array_interface__["data"][0]
    Twc = c["Twc0"].copy()
    before = Twc.__array_interface__["data"][0]
    backends.gauss_newton_rays(Twc, c["Xs"], c["Cs"], *edges(c), **SIGMA, **STOP)
    assert Twc.__array_interface__["data"][0] == before and not np.array_equal(Twc, c["Twc0"])


def test_bad_input_names_the_argument(mast3r_case):
    c = mast3r_case
    ii, jj, idx, valid, Q = edges(c)
    Twc = c["Twc0"].copy()
    with pytest.raises(TypeError, match=r"gauss_newton_rays: argument 'ii' has dtype int32, expected int64"):
        backends.gauss_newton_rays(Twc, c["Xs"], c["Cs"], ii.astype(np.int32), jj, idx, valid, Q, **SIGMA, **STOP)
    with pytest.raises(ValueError, match=r"argument 'Q' has shape \(6, 3072\), expected \(E, HW, 1\)"):
        backends.gauss_newton_rays(Twc, c["Xs"], c["Cs"], ii, jj, idx, valid, Q[..., 0], **SIGMA, **STOP)
    with pytest.raises(ValueError, match=r"argument 'Xs' .* must be contiguous"):
        Xs2 = np.repeat(c["Xs"], 2, axis=1)[:, ::2]
        backends.gauss_newton_rays(Twc, Xs2, c["Cs"], ii, jj, idx, valid, Q, **SIGMA, **STOP)
    with pytest.raises(ValueError, match=r"name 2 keyframes, but Twc and Xs have N = 3 rows"):
        backends.gauss_newton_rays(Twc, c["Xs"], c["Cs"], ii[:2], jj[:2], idx[:2], valid[:2], Q[:2], **SIGMA, **STOP)
    with pytest.raises(TypeError, match=r"argument 'valid_match' has dtype float32, expected bool"):
        backends.gauss_newton_rays(Twc, c["Xs"], c["Cs"], ii, jj, idx, valid.astype(np.float32), Q, **SIGMA, **STOP)
    with pytest.raises(ValueError, match=r"policy must be 'seq' or 'par'"):
        backends.gauss_newton_rays(Twc, c["Xs"], c["Cs"], ii, jj, idx, valid, Q, **SIGMA, **STOP, policy="gpu")
    with pytest.raises(ValueError, match=r"refine_matches: argument 'D11' has F = 23"):
        backends.refine_matches(c["D11"][..., :23], c["D21"][..., :23], c["p1"], 3, 5)
    with pytest.raises(TypeError, match=r"argument 'D21' has dtype float16, expected D11's float32"):
        backends.refine_matches(c["D11"], c["D21_f16"], c["p1"], 3, 5)
    with pytest.raises(ValueError, match=r"iter_proj: argument 'p_init' has shape"):
        backends.iter_proj(c["rays"], c["pts3d_norm"], c["p_init"][:, :10], 10, 1e-8, 1e-6)
    with pytest.raises(ValueError, match=r"lambda_init must be positive"):
        backends.iter_proj(c["rays"], c["pts3d_norm"], c["p_init"], 10, -1.0, 1e-6)
    assert np.array_equal(Twc, c["Twc0"])  # nothing was written by the calls that failed
    # NaN points are unusable pixels, not a crash.
    Xs = c["Xs"].copy()
    Xs[1, :100] = np.nan
    info = {}
    backends.gauss_newton_rays(Twc, Xs, c["Cs"], ii, jj, idx, valid, Q, **SIGMA, **STOP, info=info)
    assert info["status"] == "ok" and np.isfinite(Twc).all()


def test_torch_tensors(mast3r_case):
    torch = pytest.importorskip("torch")
    c = {k: torch.from_numpy(np.ascontiguousarray(v)) for k, v in mast3r_case.items()}
    Twc = c["Twc0"].clone()
    (dx,) = backends.gauss_newton_rays(Twc, c["Xs"], c["Cs"], c["ii"], c["jj"], c["idx_ii2jj"], c["valid_match"],
                                       c["Q"], **SIGMA, **STOP, policy="seq")
    assert isinstance(dx, torch.Tensor)
    assert torch.equal(Twc, c["rays_Twc"]) and torch.equal(dx, c["rays_dx"])
    p, conv = backends.iter_proj(c["rays"], c["pts3d_norm"], c["p_init"], 10, 1e-8, 1e-6)
    assert torch.equal(p, c["p"]) and conv.dtype == torch.bool
