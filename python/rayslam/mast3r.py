"""MASt3R-SLAM's backend kernels (``mast3r_slam_backends``), function for function.

``import rayslam.mast3r as mast3r_slam_backends`` is all a MASt3R-SLAM user changes: the same argument order, dtypes
and shapes, lists of outputs, and ``Twc`` updated in place by the ``gauss_newton_*`` functions. Arrays are read in
place (int64 indices and bool flags included). NumPy arrays and CPU tensors run on the CPU kernels; CUDA tensors
(in a build made where nvcc was found: ``rayslam._rayslam.cuda_available()``) run on their device, the outputs
allocated there by torch's caching allocator, after waiting for the device's pending work (the caller's streams),
and return when written.
Every array of one call must be on one device.

Where rayslam differs from the reference by design it keeps its own choice and offers the reference's behind a
keyword: ``refine_matches(..., reference_arithmetic=True)`` sums descriptor scores in fp16 one term after another as
the reference does (rayslam sums in fp32). The backend solves in float64 with float64 residuals (the reference
linearises in float32; on CUDA the linearisation is mixed precision, as the C++ CUDA policy's). Every function also
takes ``policy="seq" | "par"`` for host arrays (default: all cores), and the
``gauss_newton_*`` functions ``info=dict`` to receive the solver's status, iterations and costs.
"""
from __future__ import annotations

from typing import Any, List, Optional

from . import _rayslam
from ._frameworks import like as _like

__all__ = ["iter_proj", "refine_matches", "gauss_newton_rays", "gauss_newton_calib", "gauss_newton_points"]


def iter_proj(rays_with_grad: Any, pts3d_norm: Any, p_init: Any, max_iter: int, lambda_init: float,
              cost_thresh: float, *, policy: str = "par") -> List[Any]:
    """Projective matching by Levenberg–Marquardt in ray space.

    rays_with_grad (B, H, W, 9) float32: image 1's unit rays and their u, v gradients; pts3d_norm (B, H·W, 3) float32:
    the target unit rays; p_init (B, H·W, 2) float32: starts [u, v]. Returns [p (B, H·W, 2) float32, converged
    (B, H·W) bool].
    """
    return _like(_rayslam.iter_proj(rays_with_grad, pts3d_norm, p_init, max_iter, lambda_init, cost_thresh,
                                    policy=policy), rays_with_grad, pts3d_norm, p_init)


def refine_matches(D11: Any, D21: Any, p1: Any, radius: int, dilation_max: int, *,
                   reference_arithmetic: bool = False, policy: str = "par") -> List[Any]:
    """Descriptor refinement of integer matches.

    D11 (B, H, W, 24) and D21 (B, H·W, 24), float16 or float32; p1 (B, H·W, 2) int64 [u, v] in image 1. For
    dilations dilation_max … 1, the best of the (2·radius+1)² candidates by dot(D21[n], D11[v, u]). Returns
    [p1_new (B, H·W, 2) int64].
    """
    return _like(_rayslam.refine_matches(D11, D21, p1, radius, dilation_max,
                                         reference_arithmetic=reference_arithmetic, policy=policy), D11, D21, p1)


def gauss_newton_rays(Twc: Any, Xs: Any, Cs: Any, ii: Any, jj: Any, idx_ii2jj: Any, valid_match: Any, Q: Any,
                      sigma_ray: float, sigma_dist: float, C_thresh: float, Q_thresh: float, max_iter: int,
                      delta_thresh: float, *, policy: str = "par", info: Optional[dict] = None) -> List[Any]:
    """The ray-mode backend: Gauss–Newton over the keyframe poses.

    Twc (N, 8) [t, q, s], updated in place (the first row, the gauge, is kept); Xs (N, H·W, 3) and Cs (N, H·W, 1)
    float32, rows following the sorted unique ids of cat(ii, jj); ii, jj (E,) int64 directed edges; idx_ii2jj (E, H·W)
    int64: for each pixel of jj its pixel in ii; valid_match (E, H·W, 1) bool; Q (E, H·W, 1) float32. Residuals
    [ψ(P) − ψ(X_i); ‖P‖ − ‖X_i‖] with σ_ray, σ_dist and Huber 1.345 per row; at most max_iter iterations, stopping
    when ‖dx‖ < delta_thresh. Returns [dx (N−1, 7) float32], the last step.
    """
    return _like(_rayslam.gauss_newton_rays(Twc, Xs, Cs, ii, jj, idx_ii2jj, valid_match, Q, sigma_ray, sigma_dist,
                                            C_thresh, Q_thresh, max_iter, delta_thresh, policy=policy, info=info),
                 Twc, Xs)


def gauss_newton_calib(Twc: Any, Xs: Any, Cs: Any, K: Any, ii: Any, jj: Any, idx_ii2jj: Any, valid_match: Any,
                       Q: Any, height: int, width: int, pixel_border: int, z_eps: float, sigma_pixel: float,
                       sigma_depth: float, C_thresh: float, Q_thresh: float, max_iter: int, delta_thresh: float, *,
                       policy: str = "par", info: Optional[dict] = None) -> List[Any]:
    """The calibrated backend: pixel and log-depth residuals under the pinhole K (3, 3) of a height × width image.

    Otherwise as gauss_newton_rays. Returns [dx (N−1, 7) float32].
    """
    return _like(_rayslam.gauss_newton_calib(Twc, Xs, Cs, K, ii, jj, idx_ii2jj, valid_match, Q, height, width,
                                             pixel_border, z_eps, sigma_pixel, sigma_depth, C_thresh, Q_thresh,
                                             max_iter, delta_thresh, policy=policy, info=info), Twc, Xs)


def gauss_newton_points(Twc: Any, Xs: Any, Cs: Any, ii: Any, jj: Any, idx_ii2jj: Any, valid_match: Any, Q: Any,
                        sigma_point: float, C_thresh: float, Q_thresh: float, max_iter: int, delta_thresh: float, *,
                        policy: str = "par", info: Optional[dict] = None) -> List[Any]:
    """The 3D point-error backend: r = T_ij·X_j − X_i with σ_point; otherwise as gauss_newton_rays.

    Returns [dx (N−1, 7) float32].
    """
    return _like(_rayslam.gauss_newton_points(Twc, Xs, Cs, ii, jj, idx_ii2jj, valid_match, Q, sigma_point, C_thresh,
                                              Q_thresh, max_iter, delta_thresh, policy=policy, info=info), Twc, Xs)
