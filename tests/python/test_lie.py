"""Batched Lie groups: against an independent NumPy construction (matrix exponential by scaling and squaring), over
1000 random elements per property in float64 and float32; batch shapes, broadcasting, strides, zero copies, errors."""
from __future__ import annotations

import numpy as np
import pytest

import rayslam
from rayslam import SE3, SO3, Sim3, _rayslam

GROUPS = [SO3, SE3, Sim3]
TOL = {np.float64: 1e-11, np.float32: 2e-5}


def hat3(w):
    x, y, z = w[..., 0], w[..., 1], w[..., 2]
    o = np.zeros_like(x)
    return np.stack([np.stack([o, -z, y], -1), np.stack([z, o, -x], -1), np.stack([-y, x, o], -1)], -2)


def hat(G, xi):
    """The Lie-algebra matrix of tangent vectors (tangent order [τ, ω, σ])."""
    if G is SO3:
        return hat3(xi)
    M = np.zeros(xi.shape[:-1] + (4, 4))
    M[..., :3, :3] = hat3(xi[..., 3:6])
    if G is Sim3:
        M[..., :3, :3] += xi[..., 6, None, None] * np.eye(3)
    M[..., :3, 3] = xi[..., :3]
    return M


def expm(A):
    """Matrix exponential by scaling and squaring with a 20-term Taylor series (float64)."""
    n = max(0, int(np.ceil(np.log2(max(1e-300, np.abs(A).sum(axis=(-1, -2)).max())))) + 1)
    B = A / 2.0**n
    E = np.broadcast_to(np.eye(A.shape[-1]), A.shape).copy()
    term = E.copy()
    for k in range(1, 21):
        term = term @ B / k
        E = E + term
    for _ in range(n):
        E = E @ E
    return E


def random_tangent(G, rng, n, dtype=np.float64):
    xi = rng.normal(size=(n, G.dof))
    if G is not SO3:
        w = xi[:, 3:6]
        norm = np.linalg.norm(w, axis=1, keepdims=True)
        xi[:, 3:6] = w / np.maximum(norm, 1e-12) * np.minimum(norm, 3.0)
    else:
        norm = np.linalg.norm(xi, axis=1, keepdims=True)
        xi = xi / np.maximum(norm, 1e-12) * np.minimum(norm, 3.0)
    return xi.astype(dtype)


@pytest.mark.parametrize("G", GROUPS, ids=lambda g: g.__name__)
@pytest.mark.parametrize("dtype", [np.float64, np.float32], ids=["f64", "f32"])
def test_exp_equals_the_matrix_exponential_and_log_inverts_it(G, dtype, rng):
    xi = random_tangent(G, rng, 1000, dtype)
    T = G.exp(xi)
    assert T.shape == (1000, G.params) and T.dtype == dtype
    err = np.abs(G.matrix(T).astype(np.float64) - expm(hat(G, xi.astype(np.float64)))).max()
    assert err < TOL[dtype] * 10, err
    back = G.log(T)
    assert back.dtype == dtype
    assert np.abs(back - xi).max() < TOL[dtype] * 10 * (1 if dtype == np.float64 else 20)


@pytest.mark.parametrize("G", GROUPS, ids=lambda g: g.__name__)
@pytest.mark.parametrize("dtype", [np.float64, np.float32], ids=["f64", "f32"])
def test_compose_inverse_act_adjoint_against_matrices(G, dtype, rng):
    a = G.exp(random_tangent(G, rng, 1000, dtype))
    b = G.exp(random_tangent(G, rng, 1000, dtype))
    Ma, Mb = G.matrix(a).astype(np.float64), G.matrix(b).astype(np.float64)
    tol = TOL[dtype] * 100
    assert np.abs(G.matrix(G.compose(a, b)) - Ma @ Mb).max() < tol * np.abs(Ma @ Mb).max()
    assert np.abs(G.matrix(G.inverse(a)) - np.linalg.inv(Ma)).max() < tol * np.abs(np.linalg.inv(Ma)).max()
    p = rng.normal(size=(1000, 3)).astype(dtype)
    if G is SO3:
        want = np.einsum("nij,nj->ni", Ma, p)
    else:
        want = np.einsum("nij,nj->ni", Ma[:, :3, :3], p) + Ma[:, :3, 3]
    assert np.abs(G.act(a, p) - want).max() < tol * max(1.0, np.abs(want).max())
    # T·Exp(ξ)·T⁻¹ = Exp(Adj(T)·ξ)
    xi = random_tangent(G, rng, 1000, np.float64) * 0.1
    a = G.exp(random_tangent(G, rng, 1000, np.float64))  # in double: the identity holds to double rounding
    A = G.adjoint(a)
    assert A.shape == (1000, G.dof, G.dof)
    lhs = G.matrix(G.compose(G.compose(a, G.exp(xi)), G.inverse(a)))
    rhs = G.matrix(G.exp(np.einsum("nij,nj->ni", A, xi)))
    assert np.abs(lhs - rhs).max() < 1e-9 * max(1.0, np.abs(rhs).max())


def test_batch_shapes_broadcasting_and_strides(rng):
    xi = random_tangent(Sim3, rng, 24).reshape(2, 3, 4, 7)
    T = Sim3.exp(xi)
    assert T.shape == (2, 3, 4, 8)
    assert Sim3.exp(xi[0, 0, 0]).shape == (8,)  # a single element, no batch dimension
    assert Sim3.exp(np.zeros((0, 7))).shape == (0, 8)
    # (5, 1) against (1, 4) batch dimensions: a 5×4 table of products.
    a, b = Sim3.exp(random_tangent(Sim3, rng, 5)), Sim3.exp(random_tangent(Sim3, rng, 4))
    table = Sim3.compose(a[:, None, :], b[None, :, :])
    assert table.shape == (5, 4, 8)
    for i in range(5):
        for j in range(4):
            assert np.array_equal(table[i, j], Sim3.compose(a[i], b[j]))
    # one element against a batch
    assert np.array_equal(Sim3.act(a[0], np.ones((3, 3))), Sim3.act(np.broadcast_to(a[0], (3, 8)), np.ones((3, 3))))
    # strided views (every other row; a transposed array whose last dimension is not contiguous) read in place
    big = Sim3.exp(random_tangent(Sim3, rng, 10))
    assert np.array_equal(Sim3.log(big[::2]), Sim3.log(np.ascontiguousarray(big[::2])))
    cols = np.ascontiguousarray(big.T).T  # same values, last-dimension stride 10
    assert cols.strides[-1] != cols.itemsize
    assert np.array_equal(Sim3.log(cols), Sim3.log(big))


def test_inputs_are_read_in_place():
    T = Sim3.identity(16)
    view = T[::3]
    assert _rayslam._data_pointer(T) == T.__array_interface__["data"][0]
    assert _rayslam._data_pointer(view) == view.__array_interface__["data"][0]
    ro = np.array(T)
    ro.setflags(write=False)
    assert Sim3.log(ro).shape == (16, 7)  # read-only arrays are accepted (inputs are never written)


def test_identity_and_non_finite_input():
    for G in GROUPS:
        assert np.abs(G.log(G.identity(3))).max() == 0
    out = Sim3.log(np.full((2, 8), np.nan))
    assert out.shape == (2, 7) and np.isnan(out).all()


def test_bad_input_names_the_argument():
    with pytest.raises(TypeError, match=r"exp: argument 'xi' has dtype int64, expected float32 or float64"):
        Sim3.exp(np.zeros((3, 7), dtype=np.int64))
    with pytest.raises(ValueError, match=r"log: argument 'T' has shape \(3, 7\), expected \(\.\.\., 8\)"):
        Sim3.log(np.zeros((3, 7)))
    with pytest.raises(TypeError, match=r"compose: arguments 'a' \(float64\) and 'b' \(float32\)"):
        SE3.compose(SE3.identity(2), SE3.identity(2, dtype=np.float32))
    with pytest.raises(ValueError, match=r"do not broadcast"):
        SO3.compose(SO3.identity(2), SO3.identity(3))
    with pytest.raises(ValueError, match=r"act: argument 'points' has shape \(4,\), expected \(\.\.\., 3\)"):
        SO3.act(SO3.identity(), np.zeros(4))
    with pytest.raises(TypeError):
        Sim3.exp("not an array")
    # up to 8 batch dimensions (CPU and CUDA run the same batch description)
    assert Sim3.log(Sim3.identity(1).reshape((1,) * 8 + (8,))).shape == (1,) * 8 + (7,)
    with pytest.raises(ValueError, match=r"log: at most 8 batch dimensions, got 9"):
        Sim3.log(Sim3.identity(1).reshape((1,) * 9 + (8,)))


def test_torch_tensors_in_and_out(rng):
    torch = pytest.importorskip("torch")
    xi = torch.from_numpy(random_tangent(Sim3, rng, 8))
    T = Sim3.exp(xi)
    assert isinstance(T, torch.Tensor) and T.dtype == torch.float64
    assert np.array_equal(T.numpy(), Sim3.exp(xi.numpy()))
    assert _rayslam._data_pointer(xi) == xi.data_ptr()
    if torch.cuda.is_available() and not _rayslam.cuda_available():  # a build without the CUDA path
        with pytest.raises(ValueError, match="no CUDA path"):
            Sim3.exp(xi.cuda())
