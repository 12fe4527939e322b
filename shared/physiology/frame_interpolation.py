"""Log-Euclidean interpolation of nodal fibre frames (rotations ``R = [f s n]``, fibres as axes).

The frames are those of :mod:`shared.physiology.fibres` (``node_fields["fibre_frame"]``, shape (N, 3, 3)).

Interpolation [E, after Arsigny et al.'s log-Euclidean mean]: in an element with corner frames
``R_a`` and trilinear corner weights ``w_a(xi)`` (the weights of the element's 8 corners, not the
Hermite basis: frames are nodal values only),

    R(xi) = R_ref exp( sum_a w_a(xi) log(R_ref^T R_a D_a) ),

* fibres are axes (f ~ -f, and likewise s): each nodal frame is first replaced by the one of its
  four right-handed sign variants ``R_a D_a``, ``D_a`` in {I, diag(-1, 1, -1) (f and n flipped),
  diag(1, -1, -1) (s and n), diag(-1, -1, 1) (f and s)}, closest to the reference (largest
  ``tr(R_ref^T R_a D_a)``). The four traces sum to 0, so the chosen relative rotation turns by
  at most 120 deg and the logarithm never meets its branch cut at 180 deg;
* logarithms are taken relative to ``R_ref``, the frame of the element's local node 0 (with an
  axis, see the ties below): with
  ``R_ref = I`` this is the textbook log-Euclidean interpolation; relative to a frame of the
  element it does not depend on the global axes, and flipping the sign of any nodal fibre (the
  reference's included) only right-multiplies the result by a sign variant, i.e. leaves the fibre,
  sheet and normal *axes* unchanged (tested);
* ties (two variants equally near, e.g. a frame exactly 90 deg from the reference) are broken by
  the stored sign, so only there does the result depend on it. With an axis, a corner whose
  fibre sign the axis cannot decide (``|f . (axis x n)| <= TIE``: the helix rule's stand-in frame
  at an apex on the axis) takes the variant nearer to the reference, and the reference is the
  first corner the axis does decide: both choices are independent of the global axes, so a
  rigidly rotated mesh (axis rotated with it) gets its fibres rotated, apex fans included;
* the result is orthonormal to round-off (the exponential of a skew matrix), reproduces the
  nodal axes at the corners, and is exact (a linear rotation angle) when the corner frames turn
  about one common axis, as a helix angle does about the wall normal.

numpy only (runs in Blender's Python).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

# right-handed sign variants of a frame whose columns are axes (diagonal of D)
SIGN_VARIANTS = np.array([[1, 1, 1], [-1, 1, -1], [1, -1, -1], [-1, -1, 1]], dtype=float)
# |cosines| of unit vectors below this are ties in the sign alignment (round-off of a product of
# unit vectors is ~1e-16; 1e-9 is far above it and far below any cosine a rule means)
TIE = 1e-9
CORNERS = np.array([[c & 1, (c >> 1) & 1, (c >> 2) & 1] for c in range(8)], dtype=float)


def so3_log(R: FloatArray) -> FloatArray:
    """Matrix logarithm (skew, same shape) of rotations (..., 3, 3) turning by at most pi."""
    cos = np.clip((np.trace(R, axis1=-2, axis2=-1) - 1.0) / 2.0, -1.0, 1.0)
    theta = np.arccos(cos)
    small = theta < 1e-6
    sin = np.sin(theta)
    # theta / (2 sin theta); its series 1/2 + theta^2 / 12 below 1e-6 (error < 1e-13)
    k = np.where(small, 0.5 + theta**2 / 12.0, theta / (2.0 * np.where(small, 1.0, sin)))
    W = k[..., None, None] * (R - np.swapaxes(R, -1, -2))
    near_pi = theta > np.pi - 0.1
    if np.any(near_pi):
        # theta / (2 sin theta) amplifies round-off near pi: take the axis u from the symmetric
        # part (R + R^T) / 2 - cos(theta) I = (1 - cos(theta)) u u^T, its sign from the skew part
        Rn, th, cn = R[near_pi], theta[near_pi], cos[near_pi]
        M = (Rn + np.swapaxes(Rn, -1, -2)) / 2 - cn[:, None, None] * np.eye(3)
        kk = np.argmax(np.diagonal(M, axis1=1, axis2=2), axis=1)
        col = M[np.arange(kk.size), :, kk]
        u = col / np.linalg.norm(col, axis=1, keepdims=True)
        w = np.stack([Rn[:, 2, 1] - Rn[:, 1, 2], Rn[:, 0, 2] - Rn[:, 2, 0], Rn[:, 1, 0] - Rn[:, 0, 1]], 1)
        u = u * np.where(np.einsum("ki,ki->k", u, w) < 0, -1.0, 1.0)[:, None]
        v = th[:, None] * u
        Wn = np.zeros_like(Rn)
        Wn[:, 0, 1], Wn[:, 0, 2], Wn[:, 1, 2] = -v[:, 2], v[:, 1], -v[:, 0]
        W[near_pi] = Wn - np.swapaxes(Wn, 1, 2)
    return W


def so3_exp(W: FloatArray) -> FloatArray:
    """Rodrigues' exponential of skew matrices (..., 3, 3)."""
    w = np.stack([W[..., 2, 1], W[..., 0, 2], W[..., 1, 0]], axis=-1)
    theta = np.linalg.norm(w, axis=-1)
    small = theta < 1e-6
    t = np.where(small, 1.0, theta)
    a = np.where(small, 1.0 - theta**2 / 6.0, np.sin(t) / t)
    b = np.where(small, 0.5 - theta**2 / 24.0, (1.0 - np.cos(t)) / t**2)
    eye = np.broadcast_to(np.eye(3), W.shape)
    return eye + a[..., None, None] * W + b[..., None, None] * (W @ W)


def align(frames: FloatArray, reference: FloatArray) -> FloatArray:
    """Each frame (..., 3, 3) replaced by its sign variant closest to ``reference`` (same shape)."""
    diag = np.einsum("...ji,...ji->...i", reference, frames)  # diagonal of ref^T R
    best = np.argmax(diag @ SIGN_VARIANTS.T, axis=-1)
    return frames * SIGN_VARIANTS[best][..., None, :]


def align_to_axis(
    frames: FloatArray, ref_normal: FloatArray, axis: FloatArray, reference: FloatArray | None = None
) -> FloatArray:
    """Sign variants of frames (..., 3, 3) with ``n . ref_normal >= 0`` and ``f . (axis x n) >= 0``.

    For helical fibres ``f = cos(alpha) e_c + sin(alpha) e_l`` with ``|alpha| < 90 deg`` the second
    condition recovers the rule's orientation whatever the stored signs (``e_c = axis x (-n)`` up to
    the sign fixed by the first). Where a test is a tie (``|cosine| <= TIE``: at an apex on the
    axis ``axis x n`` vanishes) the variant nearer to ``reference`` (frames broadcastable to
    ``frames``) is taken, else the stored sign: deciding a tie by the sign of a ~1e-17 product
    would follow the global axes (a rigidly rotated mesh would get other apex fibres), and the
    nearer variant keeps the relative rotation away from the 180 deg at which the logarithm of
    the interpolation is not unique.
    """
    f, n = frames[..., 0], frames[..., 2]
    dn = np.einsum("...i,...i->...", n, ref_normal)
    n = n * np.where(dn < -TIE, -1.0, 1.0)[..., None]
    c = np.cross(np.broadcast_to(axis, n.shape), n)
    df = np.einsum("...i,...i->...", f, c)
    sf = np.where(df < -TIE, -1.0, 1.0)
    if reference is not None:
        # tie: (f, n x f, n) or (-f, -(n x f), n), whichever has the larger trace with reference
        ref = np.broadcast_to(reference, frames.shape)
        near = np.einsum("...i,...i->...", f, ref[..., 0]) + np.einsum(
            "...i,...i->...", np.cross(n, f), ref[..., 1]
        )
        sf = np.where((np.abs(df) <= TIE) & (near < -TIE), -1.0, sf)
    f = f * sf[..., None]
    return np.stack([f, np.cross(n, f), n], axis=-1)


def _aligned(Ra: FloatArray, ref: FloatArray, axis: FloatArray | None) -> tuple[FloatArray, FloatArray]:
    """(aligned reference (k, 3, 3), aligned corner frames (k, 8, 3, 3)); see the module docstring."""
    if axis is None:
        return ref, align(Ra, ref[:, None])
    a = np.asarray(axis, dtype=float)
    a = a / np.linalg.norm(a)
    # The reference is the first corner whose fibre sign the axis decides (not an apex on the
    # axis): a tied reference keeps its stored sign, which may sit 180 deg from its decided
    # neighbours, where the logarithm is not unique. Which corner is chosen does not depend on
    # the global axes, so the interpolation stays objective.
    decided = np.abs(np.einsum("kai,kai->ka", Ra[..., 0], np.cross(a, Ra[..., 2]))) > TIE
    first = np.where(decided.any(axis=1), np.argmax(decided, axis=1), 0)
    ref = Ra[np.arange(Ra.shape[0]), first]
    ref_n = ref[:, None, :, 2]
    ref_a = align_to_axis(ref[:, None], ref_n, a)
    return ref_a[:, 0], align_to_axis(Ra, ref_n, a, ref_a)


def trilinear_weights(xi: ArrayLike) -> FloatArray:
    """Weights of the 8 corners (local order c = c1 + 2 c2 + 4 c3) at points xi (k, 3) -> (k, 8)."""
    x = np.asarray(xi, dtype=float).reshape(-1, 1, 3)
    return np.prod(np.where(CORNERS[None] > 0, x, 1.0 - x), axis=-1)


def interpolate_frames(
    nodal: FloatArray, elements: IntArray, xi: ArrayLike, axis: ArrayLike | None = None
) -> FloatArray:
    """Log-Euclidean interpolation of nodal frames at the same xi in every element.

    Parameters
    ----------
    nodal : ndarray, shape (N, 3, 3)
        Nodal frames (columns f, s, n), orthonormal and right-handed.
    elements : ndarray of int, shape (E, 8)
    xi : array_like, shape (q, 3)
    axis : array_like, shape (3,), optional
        Sign alignment: ``None`` picks each corner's sign variant nearest to the reference frame;
        an axis (the long axis of a ventricle) orients ``n`` like the reference's and ``f`` along
        ``axis x n`` (:func:`align_to_axis`). Helix fibres need the axis when one element spans
        more than 90 deg of helix angle (+60 -> -60 across a one-element wall): as axes the
        nearest variant would turn them the short way, through the longitudinal direction.

    Returns
    -------
    ndarray, shape (E, q, 3, 3)
    """
    ref, Ra = _aligned(
        nodal[elements], nodal[elements[:, 0]], None if axis is None else np.asarray(axis, float)
    )
    logs = so3_log(np.einsum("eji,eajk->eaik", ref, Ra))
    W = np.einsum("qa,eaij->eqij", trilinear_weights(xi), logs)
    return np.einsum("eij,eqjk->eqik", ref, so3_exp(W))


def interpolate_frames_at(
    nodal: FloatArray, elements: IntArray, element: ArrayLike, xi: ArrayLike, axis: ArrayLike | None = None
) -> FloatArray:
    """As :func:`interpolate_frames` at one point per entry: ``element`` (k,), ``xi`` (k, 3) -> (k, 3, 3)."""
    el = np.asarray(element, dtype=np.int64).reshape(-1)
    ref, Ra = _aligned(
        nodal[elements[el]], nodal[elements[el, 0]], None if axis is None else np.asarray(axis, float)
    )
    logs = so3_log(np.einsum("kji,kajl->kail", ref, Ra))
    W = np.einsum("ka,kaij->kij", trilinear_weights(xi), logs)
    return ref @ so3_exp(W)
