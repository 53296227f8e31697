"""Conventions and small tensor helpers used everywhere in granular_fv.

Conventions (written once; docs/physics.md repeats them):

* x is the flow direction, y the shear (gradient) direction, z the vorticity
  direction.  1D meshes run along y; 2D meshes lie in the x-y plane.  Nothing
  depends on z and v_z = 0.
* Velocity gradient ``L[i, j] = dv_i/dx_j``; rate of deformation
  ``D = (L + L^T)/2``; vorticity ``W = (L - L^T)/2``; ``D' = D - (tr D/3) I``.
* Stress is positive in compression (the letter's sign); the shear stress is
  ``tau = -sigma_xy``.
* The orientation tensor A (Eq. 1 of the letter) is symmetric with tr A = 1.
  Its five independent components, in this order (their names:
  :data:`granular_fv.physics.fields.A_COMPONENTS`), are
  ``A_xx, A_yy, A_xy, A_xz, A_yz``; ``A_zz = 1 - A_xx - A_yy``.
  ``A' = A - I/3``.

All functions accept arrays with arbitrary leading (batch) dimensions; tensor
indices are the trailing two axes.
"""

from __future__ import annotations

import numpy as np

IDENTITY = np.eye(3)
#: The five components of the isotropic orientation A = I/3.
ISOTROPIC = np.array([1.0, 1.0, 0.0, 0.0, 0.0]) / 3.0


def unpack_orientation(components: np.ndarray) -> np.ndarray:
    """Full symmetric 3x3 A from its five components (last axis of length 5).

    ``A_zz = 1 - A_xx - A_yy`` so that tr A = 1 holds by construction.
    """
    c = np.asarray(components, dtype=float)
    if c.shape[-1] != 5:
        raise ValueError(f"expected 5 orientation components on the last axis, got {c.shape}")
    axx, ayy, axy, axz, ayz = (c[..., k] for k in range(5))
    azz = 1.0 - axx - ayy
    a = np.empty(c.shape[:-1] + (3, 3))
    a[..., 0, 0], a[..., 1, 1], a[..., 2, 2] = axx, ayy, azz
    a[..., 0, 1] = a[..., 1, 0] = axy
    a[..., 0, 2] = a[..., 2, 0] = axz
    a[..., 1, 2] = a[..., 2, 1] = ayz
    return a


def pack_orientation(a: np.ndarray) -> np.ndarray:
    """The five components ``(A_xx, A_yy, A_xy, A_xz, A_yz)`` of a 3x3 tensor."""
    a = np.asarray(a, dtype=float)
    return np.stack(
        [a[..., 0, 0], a[..., 1, 1], a[..., 0, 1], a[..., 0, 2], a[..., 1, 2]], axis=-1
    )


def deviator(t: np.ndarray) -> np.ndarray:
    """Deviatoric part ``t - (tr t / 3) I`` of a 3x3 tensor."""
    t = np.asarray(t, dtype=float)
    return t - np.trace(t, axis1=-2, axis2=-1)[..., None, None] / 3.0 * IDENTITY


def kinematics(velocity_gradient: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Rate of deformation D and vorticity W from ``L[i, j] = dv_i/dx_j`` [1/s]."""
    l = np.asarray(velocity_gradient, dtype=float)
    lt = np.swapaxes(l, -1, -2)
    return 0.5 * (l + lt), 0.5 * (l - lt)


def double_dot(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``a : b = a_ij b_ij``."""
    return np.einsum("...ij,...ij->...", a, b)


def simple_shear_gradient(shear_rate: float) -> np.ndarray:
    """L for homogeneous simple shear ``v_x = shear_rate * y`` (only L_xy != 0)."""
    l = np.zeros((3, 3))
    l[0, 1] = shear_rate
    return l
