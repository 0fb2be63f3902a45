"""Classical MDS (top-k eigenpairs only) and Landmark MDS, in JAX.

Vocabulary and shapes:
- ``D`` ``(n, n)`` distances, ``valid`` ``(n,)`` bool (False for padding: those rows and columns
  are ignored and their coordinates are 0);
- classical MDS [Torgerson 1952]: ``B = -1/2 J (D * D) J`` with ``J`` the centring over valid
  points; coordinates ``Y = U sqrt(lambda)`` from the top-k eigenpairs of ``B``. ``B`` is never
  formed: LOBPCG (``jax.experimental.sparse.linalg.lobpcg_standard``) only needs ``B @ X``,
  ``O(n^2 k)``, where a full eigendecomposition is ``O(n^3)``;
- Landmark MDS [deSilva2004] ("Sparse multidimensional scaling using landmark points", de Silva
  and Tenenbaum): classical MDS on the ``L x L`` landmark distances, then every point placed by
  distance-based triangulation ``y = -1/2 L# (delta - delta_mu)`` from its ``L`` squared
  distances, followed by centring and a PCA rotation so axes come in order of variance;
- *eigenvalues* are reported as the squared norms of the embedding's axes (for classical MDS
  exactly the top eigenvalues of ``B``), so both paths are on the same scale;
- *residual variance* ``1 - r^2``, ``r`` the correlation between geodesic and embedding
  distances over every available pair (all pairs; landmark-to-point pairs for landmarks).

Axis signs are fixed (each axis has non-negative third moment), so results are deterministic.
"""

from __future__ import annotations

from functools import partial

import jax
import jax.numpy as jnp
import numpy as np
from jax import lax
from jax.experimental.sparse.linalg import lobpcg_standard

__all__ = ["classical_mds", "landmark_mds", "residual_variance"]


def _fix_signs(Y: jax.Array) -> jax.Array:
    s = jnp.sign(jnp.sum(Y**3, axis=0))
    return Y * jnp.where(s == 0, 1, s)


def _centre(X: jax.Array, valid: jax.Array) -> jax.Array:
    v = valid.astype(X.dtype)[:, None]
    mean = jnp.sum(X * v, axis=0) / jnp.sum(v)
    return (X - mean) * v


@partial(jax.jit, static_argnames=("n_components", "solver", "max_iters"))
def _classical(D, valid, n_components: int, solver: str, max_iters: int):
    dt = D.dtype
    pair = valid[:, None] & valid[None, :]
    S = jnp.where(pair, D * D, 0).astype(dt)
    n = D.shape[0]
    if solver == "eigh":
        J = jnp.where(valid[:, None], jnp.eye(n, dtype=dt) - valid.astype(dt)[None] / valid.sum(), 0)
        B = -0.5 * J @ S @ J.T
        lam, U = jnp.linalg.eigh(B)
        lam, U = lam[::-1][:n_components], U[:, ::-1][:, :n_components]
        iters = jnp.int32(0)
    else:

        def matvec(X):
            return -0.5 * _centre(S @ _centre(X, valid), valid)

        # deterministic start: centred pseudo-random directions (key 0)
        X0 = jax.random.normal(jax.random.PRNGKey(0), (n, n_components), dtype=dt)
        X0 = _centre(X0, valid)
        # lobpcg's default tolerance (eps of the dtype, scaled by 10 n) allows a relative
        # residual of ~1e-3 in float32 at n ~ 600; ask for ~1e-6 (float32) / 1e-10 (float64)
        rel = 1e-6 if dt == jnp.float32 else 1e-10
        tol = rel / (20.0 * jnp.maximum(jnp.sum(valid), 1))
        lam, U, iters = lobpcg_standard(matvec, X0, m=max_iters, tol=tol)
    lam = jnp.maximum(lam, 0)
    Y = _fix_signs(U * jnp.sqrt(lam)[None, :] * valid.astype(dt)[:, None])
    return Y, lam, iters


def classical_mds(D, n_components: int = 3, *, valid=None, solver: str = "auto", max_iters=200):
    """Top-k classical MDS of distances ``D`` ``(n, n)``.

    Returns ``(Y, eigenvalues, iterations)``: ``Y`` ``(n, k)`` centred coordinates (0 for
    invalid rows), the top-k eigenvalues of ``B`` and the LOBPCG iterations (0 for ``eigh``).
    ``solver``: ``"lobpcg"``, ``"eigh"`` (full decomposition, for small n) or ``"auto"``.
    """
    D = jnp.asarray(D)
    n = D.shape[0]
    valid = jnp.ones(n, bool) if valid is None else jnp.asarray(valid, bool)
    if solver == "auto":
        solver = "eigh" if n <= max(256, 5 * n_components + 1) else "lobpcg"
    return _classical(D, valid, int(n_components), solver, int(max_iters))


@partial(jax.jit, static_argnames=("weighted",))
def _landmark_gram(DLn, landmark_nodes, valid, rank, weighted: bool):
    """The weighted landmark Gram matrix ``M^1/2 B M^1/2`` ``(L, L)``, ``sqrt(m)`` and the
    weighted mean squared distance to each landmark."""
    dt = DLn.dtype
    L = DLn.shape[1]
    Delta = jnp.where(valid[landmark_nodes][:, None], DLn[landmark_nodes] ** 2, 0)  # (L, L)
    Delta = 0.5 * (Delta + Delta.T)
    if weighted:
        # m_l: points in landmark l's geodesic Voronoi cell (each landmark counts itself); a
        # point equidistant from several landmarks (common on a voxel grid) goes to the one of
        # lowest ``rank`` (the MaxMin order), whatever the order of the columns
        tie = DLn == jnp.min(DLn, axis=1, keepdims=True)
        nearest = jnp.argmin(jnp.where(tie, rank[None, :], L), axis=1)
        m = jnp.zeros(L, dt).at[nearest].add(valid.astype(dt))
        m = jnp.maximum(m, 1)
    else:
        m = jnp.ones(L, dt)
    p = m / jnp.sum(m)
    sq = jnp.sqrt(m)
    H = jnp.eye(L, dtype=dt) - p[None, :]  # centring at the weighted landmark mean
    B = -0.5 * H @ Delta @ H.T
    return sq[:, None] * B * sq[None, :], sq, Delta @ p


@partial(jax.jit, static_argnames=("k", "max_iters"))
def _top_eigh(G, k: int, max_iters: int = 500):
    """Top-``k`` eigenpairs (descending) of a small symmetric ``G`` by subspace iteration with
    Rayleigh-Ritz on ``p = 4k + 4`` vectors, and whether it converged: every product is XLA's
    own, and LAPACK only sees ``p x p`` problems (see ``landmark_mds``). The k-th pair
    converges as ``(|lambda_(p+1)| / lambda_k)^t``; MDS spectra fall fast (4-10 steps on
    bodies). Residual ``|G v - lambda v| <= tol |lambda_1|``."""
    dt = G.dtype
    L = G.shape[0]
    p = min(L, 4 * k + 4)
    tol = 1e-5 if dt == jnp.float32 else 1e-11

    def ritz(Q):
        GQ = G @ Q
        lam, V = jnp.linalg.eigh(Q.T @ GQ)  # ascending
        X, GX = Q @ V[:, ::-1], GQ @ V[:, ::-1]
        lam = lam[::-1]
        r = jnp.linalg.norm(GX[:, :k] - X[:, :k] * lam[None, :k], axis=0)
        return X, GX, lam, jnp.max(r) / jnp.maximum(jnp.abs(lam[0]), jnp.finfo(dt).tiny)

    def body(state):
        _, GX, _, _, i = state
        Q, _ = jnp.linalg.qr(GX)
        return (*ritz(Q), i + 1)

    Q0, _ = jnp.linalg.qr(jax.random.normal(jax.random.PRNGKey(0), (L, p), dtype=dt))
    X, _, lam, res, i = lax.while_loop(
        lambda s: (s[3] > tol) & (s[4] < max_iters), body, (*ritz(Q0), jnp.int32(0))
    )
    return lam[:k], X[:, :k], res <= tol


@jax.jit
def _triangulate(DLn, valid, pinv, mu):
    """``y_x = -1/2 L# (delta_x - mu)`` for every node, centred over the valid ones; by row
    blocks, so the squared distances are never held as a second ``(n, L)`` array."""
    n, L = DLn.shape
    b = _block_rows(n)

    def rows(args):
        D, v = args
        return -0.5 * (jnp.where(v[:, None], D * D, 0) - mu[None, :]) @ pinv

    Y = lax.map(rows, (DLn.reshape(-1, b, L), valid.reshape(-1, b))).reshape(n, -1)
    return _centre(Y, valid)


def landmark_mds(
    DLn, landmark_nodes, n_components: int = 3, *, valid=None, weighted: bool = True, rank=None
):
    """Landmark MDS from node-major landmark distances ``(n, L)`` -> ``(Y, eigenvalues)``.

    ``weighted=True`` weights each landmark by the number of points in its geodesic Voronoi
    cell, so that the landmark MDS centres and scales like classical MDS of all points does
    (MaxMin landmarks crowd the extremities; unweighted, the embedding of non-Euclidean
    geodesics drifts from the exact one: 3-4% Procrustes residual on a 639-point body even
    with 256 landmarks, against under 1% weighted). ``weighted=False`` is de Silva and
    Tenenbaum's original formula. ``rank`` ``(L,)`` orders the landmarks for ties (default:
    the column order); Isomap passes each column's MaxMin index, so its kernel may return the
    columns in any order. (Sharing a tied point among its landmarks instead moved NSS's head
    tip by a shell on the waving body, 42.6 -> 60.7 mm from the true top: the embedding is that
    sensitive to the weights, so the rule stays the one the pipeline was measured with.)

    The top-k eigenpairs of the ``L x L`` landmark matrix come from a small subspace
    iteration in XLA (``_top_eigh``), not from LAPACK on the whole matrix: right after an XLA
    computation, LAPACK's ``eigh`` at L = 256 (NumPy's or XLA's, both on OpenBLAS threads)
    took 0.1-1.6 s against XLA's spinning thread pool on 2 cores, the subspace iteration 1-2
    ms. LOBPCG, used here before, was as fast but compiled for 1.4 s and held ~60 MB of the
    process's peak (a third of the 15 mm landmark Isomap's). If the iteration does not
    converge (a flat spectrum), LAPACK decomposes the matrix on the host.
    """
    DLn = jnp.asarray(DLn)
    dt = DLn.dtype
    k = int(n_components)
    valid = jnp.ones(DLn.shape[0], bool) if valid is None else jnp.asarray(valid, bool)
    rank = jnp.arange(DLn.shape[1]) if rank is None else jnp.asarray(rank, jnp.int32)
    G, sq, mu = _landmark_gram(DLn, jnp.asarray(landmark_nodes, jnp.int32), valid, rank, bool(weighted))
    lam, V, ok = _top_eigh(G, k) if 2 * (4 * k + 4) <= G.shape[0] else (None, None, False)
    if ok:
        lam, V = np.asarray(lam, np.float64), np.asarray(V, np.float64)
    else:  # few landmarks, or no convergence: the whole small matrix on the host
        lam, V = np.linalg.eigh(np.asarray(G, dtype=np.float64))
        lam, V = lam[::-1][:k], V[:, ::-1][:, :k]
    pos = lam > max(lam[0], 0) * np.finfo(np.dtype(dt)).eps * len(lam)
    # y_x = -1/2 Lambda^(-1/2) V^T M^(1/2) (delta_x - Delta p): triangulation [deSilva2004]
    pinv = np.where(pos[None, :], np.asarray(sq, np.float64)[:, None] * V / np.sqrt(np.where(pos, lam, 1))[None, :], 0)
    Y = np.asarray(_triangulate(DLn, valid, jnp.asarray(pinv, dt), mu), dtype=np.float64)
    # PCA rotation: axes in order of decreasing variance; signs fixed
    _, R = np.linalg.eigh(Y.T @ Y)
    Y = Y @ R[:, ::-1]
    s = np.sign(np.sum(Y**3, axis=0))
    Y = Y * np.where(s == 0, 1, s)
    return jnp.asarray(Y, dt), jnp.asarray(np.sum(Y * Y, axis=0), dt)


def _block_rows(n: int) -> int:
    for b in (256, 128, 64):
        if n % b == 0 and n > b:
            return b
    return n


@jax.jit
def _resvar(D, A, B, row_valid, col_valid):
    """1 - corr(D, |A_i - B_j|)^2 over valid pairs with D > 0 (a point with itself is left
    out); D ``(n, m)``, A ``(n, k)``, B ``(m, k)``. Two passes over row blocks, so the
    ``(n, m)`` embedding distances are never held at once."""
    dt = D.dtype
    n = D.shape[0]
    b = _block_rows(n)
    bb = jnp.sum(B * B, 1)

    def block(args):
        Dblk, Ablk, rv = args
        sq = jnp.sum(Ablk * Ablk, 1)[:, None] + bb[None, :] - 2 * Ablk @ B.T
        E = jnp.sqrt(jnp.maximum(sq, 0))
        pair = rv[:, None] & col_valid[None, :] & (Dblk > 0)
        return E, pair, jnp.where(pair, Dblk, 0)

    blocks = (D.reshape(-1, b, D.shape[1]), A.reshape(-1, b, A.shape[1]), row_valid.reshape(-1, b))

    def sums(args):
        E, pair, Dm = block(args)
        w = pair.astype(dt)
        return jnp.stack([jnp.sum(w), jnp.sum(Dm), jnp.sum(E * w)])

    cnt, sd, se = jnp.sum(lax.map(sums, blocks), axis=0)
    md, me = sd / cnt, se / cnt

    def moments(args):
        E, pair, Dm = block(args)
        d = jnp.where(pair, Dm - md, 0)
        e = jnp.where(pair, E - me, 0)
        return jnp.stack([jnp.sum(d * e), jnp.sum(d * d), jnp.sum(e * e)])

    de, dd, ee = jnp.sum(lax.map(moments, blocks), axis=0)
    r = de / jnp.sqrt(dd * ee)
    return 1 - r * r


def residual_variance(D, Y_rows, Y_cols, row_valid=None, col_valid=None):
    """Isomap's residual variance ``1 - r^2`` between ``D`` ``(n, m)`` and the embedding
    distances ``|Y_rows[i] - Y_cols[j]|``, over valid rows and columns."""
    D = jnp.asarray(D)
    n, m = D.shape
    rv = jnp.ones(n, bool) if row_valid is None else jnp.asarray(row_valid, bool)
    cv = jnp.ones(m, bool) if col_valid is None else jnp.asarray(col_valid, bool)
    return _resvar(D, jnp.asarray(Y_rows, D.dtype), jnp.asarray(Y_cols, D.dtype), rv, cv)
