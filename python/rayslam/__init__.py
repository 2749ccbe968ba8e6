"""rayslam — the estimation engine of dense SLAM on learned 3D priors, from Python.

NumPy arrays and PyTorch tensors (anything with DLPack) are read in place, float32 or float64; results are new arrays
that own their memory, returned as tensors when the inputs were tensors. CUDA tensors run on their device where the
build has the CUDA path (``cuda_available()``); all arrays of one call must be on one device.

* ``SO3``, ``SE3``, ``Sim3``: batched Lie groups on rows ``[qx, qy, qz, qw]``, ``[t, q]``, ``[t, q, s]`` (the
  lietorch / MASt3R-SLAM layout), tangent order ``[τ, ω, σ]``, over any batch shape (up to 8 batch dimensions).
* ``rayslam.mast3r``: MASt3R-SLAM's extension kernels, function for function.
* ``pgo``: a g2o pose graph, as ``rayslam-pgo``; ``ate``: ATE/RPE of a trajectory, as ``rayslam-ate``;
  ``read_trajectory``: TUM, EuRoC, KITTI and index files as (N, 8) TUM rows.
* ``System``: the whole SLAM system over a predictor written in Python (``mono(frame)``, ``pair(i, j)``), with
  ``SystemConfig``; ``SyntheticNetwork``: the synthetic predictor ``rayslam-demo`` runs.
"""
from __future__ import annotations

from typing import Any

from . import _rayslam
from ._frameworks import like as _like

__all__ = ["SO3", "SE3", "Sim3", "pgo", "ate", "read_trajectory", "cuda_available", "System", "SystemConfig",
           "MatchParams", "TrackParams", "BackendParams", "SyntheticNetwork", "mast3r"]
__version__ = "0.1.0"


class _Group:
    """The operations of one group over arrays of rows; every batch dimension is kept (binary ones broadcast)."""

    _prefix = ""
    params = 0  #: numbers per element
    dof = 0  #: tangent dimension

    @classmethod
    def _call(cls, name: str, *args: Any) -> Any:
        return _like(cls._ops[name](*args), *args)

    @classmethod
    def exp(cls, xi: Any) -> Any:
        """Exp: tangent vectors (..., dof) → elements (..., params)."""
        return cls._call("exp", xi)

    @classmethod
    def log(cls, T: Any) -> Any:
        """Log: elements (..., params) → tangent vectors (..., dof)."""
        return cls._call("log", T)

    @classmethod
    def inverse(cls, T: Any) -> Any:
        """T⁻¹ (..., params)."""
        return cls._call("inverse", T)

    @classmethod
    def compose(cls, a: Any, b: Any) -> Any:
        """a·b (..., params); the batch dimensions of a and b broadcast."""
        return cls._call("compose", a, b)

    @classmethod
    def act(cls, T: Any, points: Any) -> Any:
        """T·p for points (..., 3); the batch dimensions broadcast."""
        return cls._call("act", T, points)

    @classmethod
    def adjoint(cls, T: Any) -> Any:
        """Adj(T) (..., dof, dof): T·Exp(ξ)·T⁻¹ = Exp(Adj(T)·ξ)."""
        return cls._call("adjoint", T)

    @classmethod
    def matrix(cls, T: Any) -> Any:
        """The matrix of each element: 3×3 (SO3) or 4×4 (SE3, Sim3)."""
        return cls._call("matrix", T)

    @classmethod
    def identity(cls, *batch: int, dtype: Any = "float64") -> Any:
        """Identity elements of the given batch shape (NumPy)."""
        import numpy as np

        out = np.zeros(tuple(batch) + (cls.params,), dtype=dtype)
        out[..., cls.params - 2 if cls.params == 8 else cls.params - 1] = 1.0  # qw
        if cls.params == 8:
            out[..., 7] = 1.0  # s
        return out


class SO3(_Group):
    """Rotations, rows [qx, qy, qz, qw] (unit quaternions), tangent ω (3)."""

    _prefix, params, dof = "so3", 4, 3


class SE3(_Group):
    """Rigid motions, rows [tx, ty, tz, qx, qy, qz, qw], tangent [τ, ω] (6)."""

    _prefix, params, dof = "se3", 7, 6


class Sim3(_Group):
    """Similarities, rows [tx, ty, tz, qx, qy, qz, qw, s], tangent [τ, ω, σ] (7), s = e^σ."""

    _prefix, params, dof = "sim3", 8, 7


def pgo(path: str, **options: Any) -> dict:
    """Optimises the SE(3) pose graph of the g2o file `path` as ``rayslam-pgo`` does.

    Options (keywords): residual ("geodesic" | "log" | "chordal"), init ("auto" | "file" | "chordal"; auto, the
    default, as rayslam-pgo's), solver ("default" | "cholmod" | "cholmod-simplicial" | "eigen" | "dense"), method
    ("auto" | "gn" | "lm" | "dogleg"), max_iters, robust ("none" | "huber:K" | "cauchy:K"), out (a g2o file to write). Returns
    the program's JSON fields (start: the start the result came from) and T_WC (N, 7).
    """
    return _rayslam.pgo(path, **options)


def ate(gt: Any, est: Any, **options: Any) -> dict:
    """ATE and RPE of `est` against `gt` as ``rayslam-ate`` computes them.

    gt, est: trajectory files (TUM, EuRoC, KITTI, index) or (N, 8) arrays of TUM rows [t, tx, ty, tz, qx, qy, qz, qw].
    Options: align ("sim3" | "se3" | "none"), max_dt, rpe_delta, format, est_format, strict.
    """
    return _rayslam.ate(gt, est, **options)


read_trajectory = _rayslam.read_trajectory
cuda_available = _rayslam.cuda_available
SystemConfig = _rayslam.SystemConfig
MatchParams = _rayslam.MatchParams
TrackParams = _rayslam.TrackParams
BackendParams = _rayslam.BackendParams
SyntheticNetwork = _rayslam.SyntheticNetwork


def _host_prediction(p: Any) -> Any:
    """A prediction as the C++ side reads it: a mapping X, C, D, Q of host arrays (torch tensors detached and, when
    on a GPU, copied to the host — the CPU System needs them there); a tuple (X, C, D, Q) is accepted too."""
    if isinstance(p, (tuple, list)) and len(p) == 4:
        p = dict(zip("XCDQ", p))
    elif not isinstance(p, dict):
        p = {k: getattr(p, k) for k in "XCDQ" if hasattr(p, k)} or p
    out = {}
    for k, v in p.items():
        if hasattr(v, "detach"):  # torch
            v = v.detach()
            if v.device.type != "cpu":
                v = v.cpu()
        out[k] = v
    return out


class _Predictor:
    """The caller's predictor with its outputs made host arrays."""

    def __init__(self, predictor: Any) -> None:
        self.predictor = predictor

    def mono(self, frame: int) -> Any:
        return _host_prediction(self.predictor.mono(frame))

    def pair(self, i: int, j: int) -> Any:
        r = self.predictor.pair(i, j)
        if not isinstance(r, (tuple, list)) or len(r) != 2:
            raise TypeError(f"predictor.pair({i}, {j}) must return a pair (ii, ji) of predictions, not {type(r)}")
        return _host_prediction(r[0]), _host_prediction(r[1])


class System(_rayslam.System):
    """The SLAM system (keyframes, loop closure, relocalisation, the dense backend) over your network.

    predictor: any object with ``mono(frame)`` → prediction and ``pair(i, j)`` → (ii, ji), a prediction being a dict
    (or an object with attributes, or a tuple) X (H, W, 3), C (H, W), D (H, W, 24), Q (H, W) — NumPy arrays or torch
    tensors, float32/float64/float16; ``pair``'s ii is image i and ji image j, both in frame i (MASt3R's pair output).
    config: a SystemConfig (width, height and the reference's defaults). camera=(fx, fy, cx, cy) selects the
    calibrated residual. policy "seq" (one thread) or "par" (``threads``, default all cores). ``process`` releases
    the GIL; the predictor is called with it held (also from the asynchronous backend's thread).
    """

    def __init__(self, config: Any, predictor: Any, *, policy: str = "par", threads: int = 0,
                 camera: Any = None) -> None:
        if not (callable(getattr(predictor, "mono", None)) and callable(getattr(predictor, "pair", None))):
            raise TypeError(f"System: the predictor needs mono(frame) and pair(i, j) methods ({type(predictor)} has not)")
        super().__init__(config, _Predictor(predictor), policy=policy, threads=threads, camera=camera)


for _G in (SO3, SE3, Sim3):  # the extension's functions of each group, looked up once
    _G._ops = {op: getattr(_rayslam, f"{_G._prefix}_{op}")
               for op in ("exp", "log", "inverse", "compose", "act", "adjoint", "matrix")}

from . import mast3r  # noqa: E402  (after the names it uses)
