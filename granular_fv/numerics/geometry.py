"""Mesh geometry: the discrete operators the balance laws are written with.

A geometry is the small protocol every term uses, so that a term never asks
whether the mesh is 1D or 2D:

* ``n`` cells and ``n_faces`` faces; cell centres ``y`` [m];
* ``face_average(cell, bottom, top)`` face values, walls given or taken from
  the wall cell;
* ``divergence(flux)`` cell divergence of face fluxes; ``cell_gradient``
  (Gauss) and ``face_difference`` (compact, zero on walls) for d/dy;
* ``interior`` (1 on interior faces, 0 on walls), ``wall_cells`` and
  ``wall_faces`` in the order of the sides (bottom, top), and ``normals`` the
  outward normal sign of each side.

:class:`Geometry1D` is the uniform 1D layout along y (the gradient direction,
docs/physics.md section 1): faces ``0..n`` (0 and n are the walls), cells
``0..n-1``.  All methods accept leading batch axes.
"""

from __future__ import annotations

import numpy as np


class Geometry1D:
    """Uniform 1D cell layout along y."""

    def __init__(self, ny: int, height: float):
        self.n = ny
        self.n_faces = ny + 1
        self.height = height
        self.dy = height / ny
        self.y = (np.arange(ny) + 0.5) * self.dy
        self.interior = np.ones(ny + 1)
        self.interior[[0, -1]] = 0.0
        #: cells and faces of the two sides (bottom y = 0, top y = H), outward normals
        self.wall_cells = (0, ny - 1)
        self.wall_faces = (0, ny)
        self.normals = (-1.0, 1.0)

    def face_average(self, cell: np.ndarray, bottom=None, top=None) -> np.ndarray:
        """Face values (..., n+1): interior arithmetic means; walls: given or cell value."""
        face = np.empty(cell.shape[:-1] + (self.n + 1,))
        face[..., 1:-1] = 0.5 * (cell[..., 1:] + cell[..., :-1])
        face[..., 0] = cell[..., 0] if bottom is None else bottom
        face[..., -1] = cell[..., -1] if top is None else top
        return face

    def divergence(self, flux: np.ndarray) -> np.ndarray:
        """Cell divergence of face fluxes along +y (..., n+1) -> (..., n)."""
        return (flux[..., 1:] - flux[..., :-1]) / self.dy

    def cell_gradient(self, face_values: np.ndarray) -> np.ndarray:
        """Cell-centred d/dy from face values (Gauss)."""
        return self.divergence(face_values)

    def face_difference(self, cell: np.ndarray) -> np.ndarray:
        """Compact d/dy at faces (..., n+1); zero at the walls."""
        g = np.zeros(cell.shape[:-1] + (self.n + 1,))
        g[..., 1:-1] = (cell[..., 1:] - cell[..., :-1]) / self.dy
        return g
