"""CUDA tensors (a build with the CUDA path, on a GPU machine; skipped elsewhere): the batched groups, the MASt3R
kernels and the three backends on the device against their CPU results, outputs on the inputs' device (from torch's
allocator), Twc updated in place there, and mixed devices refused."""
from __future__ import annotations

import numpy as np
import pytest

import rayslam
import rayslam.mast3r as backends
from rayslam import SE3, SO3, Sim3, _rayslam

torch = pytest.importorskip("torch")
pytestmark = pytest.mark.skipif(not (torch.cuda.is_available() and _rayslam.cuda_available()),
                                reason="no CUDA device, or a build without the CUDA path")

SIGMA = dict(sigma_ray=0.003, sigma_dist=10.0)
STOP = dict(C_thresh=0.0, Q_thresh=1.5, max_iter=10, delta_thresh=1e-8)


def cuda(x):
    return torch.from_numpy(np.ascontiguousarray(x)).cuda()


@pytest.mark.parametrize("G", [SO3, SE3, Sim3], ids=lambda g: g.__name__)
@pytest.mark.parametrize("dtype", [np.float64, np.float32], ids=["f64", "f32"])
def test_groups_on_cuda_equal_the_cpu(G, dtype, rng):
    tol = 1e-12 if dtype == np.float64 else 2e-5
    xi = (0.5 * rng.normal(size=(1000, G.dof))).astype(dtype)
    T = G.exp(xi)
    Tg = G.exp(cuda(xi))
    assert Tg.is_cuda and Tg.dtype == torch.from_numpy(xi).dtype and Tg.shape == (1000, G.params)
    assert np.abs(Tg.cpu().numpy() - T).max() < tol
    p = rng.normal(size=(1000, 3)).astype(dtype)
    for name, args in [("log", (T,)), ("inverse", (T,)), ("compose", (T, T[::-1])), ("act", (T, p)),
                       ("adjoint", (T,)), ("matrix", (T,))]:
        want = getattr(G, name)(*args)
        got = getattr(G, name)(*[cuda(a) for a in args])
        assert got.is_cuda and np.abs(got.cpu().numpy() - want).max() < tol * max(1.0, np.abs(want).max()), name
    # broadcasting and strided device views
    table = G.compose(cuda(T[:5, None, :]), cuda(T[None, :4, :]))
    assert table.shape == (5, 4, G.params)
    assert np.abs(table.cpu().numpy() - G.compose(T[:5, None, :], T[None, :4, :])).max() < tol
    Tc = cuda(T)
    assert np.abs(G.log(Tc[::3]).cpu().numpy() - G.log(T[::3])).max() < tol * 10


def test_match_kernels_on_cuda(mast3r_case):
    c = mast3r_case
    p, conv = backends.iter_proj(cuda(c["rays"]), cuda(c["pts3d_norm"]), cuda(c["p_init"]), 10, 1e-8, 1e-6)
    assert p.is_cuda and conv.is_cuda and conv.dtype == torch.bool
    same = (np.abs(p.cpu().numpy() - c["p"]) < 1e-3).all(axis=-1)
    assert same.mean() > 0.999 and (conv.cpu().numpy() == c["converged"]).mean() > 0.999
    for half in (False, True):
        D11, D21 = (c["D11_f16"], c["D21_f16"]) if half else (c["D11"], c["D21"])
        for reference in (False, True):
            (out,) = backends.refine_matches(cuda(D11), cuda(D21), cuda(c["p1"]), 3, 5,
                                             reference_arithmetic=reference)
            want = c["p1_refined" + ("_f16" if half else "") + ("_reference" if reference else "")]
            agree = (out.cpu().numpy() == want).all(axis=-1).mean()
            assert out.is_cuda and out.dtype == torch.int64
            assert agree == 1.0 if reference else agree > 0.999, (half, reference, agree)


def test_outputs_come_from_torchs_allocator(mast3r_case):
    # Outputs are torch.empty tensors (torch's caching allocator: no cudaMalloc/cudaFree per call); memory freed by
    # one call's outputs and handed to the next call is written only after the work queued before it.
    c = mast3r_case
    args = [cuda(c[k]) for k in ("rays", "pts3d_norm", "p_init")]
    torch.cuda.synchronize()
    before = torch.cuda.memory_allocated()
    p, conv = backends.iter_proj(*args, 10, 1e-8, 1e-6)
    assert torch.cuda.memory_allocated() - before >= p.numel() * 4 + conv.numel()
    first = p.cpu().numpy()
    del p, conv
    for _ in range(3):
        scratch = torch.full((1 << 22,), 7.0, device="cuda")  # queued work that reuses the freed blocks
        p, conv = backends.iter_proj(*args, 10, 1e-8, 1e-6)
        del scratch
        assert np.array_equal(p.cpu().numpy(), first)
        del p, conv


@pytest.mark.parametrize("name", ["rays", "calib", "points"])
def test_backends_on_cuda(mast3r_case, name):
    c = mast3r_case
    g = {k: cuda(v) for k, v in c.items() if k in ("Xs", "Cs", "ii", "jj", "idx_ii2jj", "valid_match", "Q", "K")}
    Twc = cuda(c["Twc0"])
    ptr = Twc.data_ptr()
    info = {}
    edges = (g["ii"], g["jj"], g["idx_ii2jj"], g["valid_match"], g["Q"])
    if name == "rays":
        (dx,) = backends.gauss_newton_rays(Twc, g["Xs"], g["Cs"], *edges, **SIGMA, **STOP, info=info)
    elif name == "calib":
        (dx,) = backends.gauss_newton_calib(Twc, g["Xs"], g["Cs"], g["K"], *edges, 48, 64, -10, 1e-6, 1.0, 10.0,
                                            **STOP, info=info)
    else:
        (dx,) = backends.gauss_newton_points(Twc, g["Xs"], g["Cs"], *edges, 0.05, **STOP, info=info)
    assert Twc.data_ptr() == ptr and Twc.is_cuda and dx.is_cuda and dx.shape == (2, 7)
    assert info["status"] == "ok" and info["used_edges"] == 6
    # The device linearises in mixed precision (README): the same optimum to well below the problem's noise.
    assert np.abs(Twc.cpu().numpy() - c[name + "_Twc"]).max() < 1e-5
    assert info["final_cost"] == pytest.approx(c[name + "_final_cost"][0], rel=1e-4)


def test_mixed_devices_are_refused(mast3r_case):
    c = mast3r_case
    with pytest.raises(ValueError, match=r"arguments 'Twc' \(cuda:0\) and 'Xs' \(cpu\) are on different devices"):
        backends.gauss_newton_rays(cuda(c["Twc0"]), c["Xs"], c["Cs"], c["ii"], c["jj"], c["idx_ii2jj"],
                                   c["valid_match"], c["Q"], **SIGMA, **STOP)
    with pytest.raises(ValueError, match="different devices"):
        Sim3.compose(cuda(Sim3.identity(2)), Sim3.identity(2))
