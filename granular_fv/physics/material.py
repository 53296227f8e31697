"""Material parameters of the grains (see docs/physics.md)."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Material:
    """Grain properties; all SI units."""

    density: float  # particle density rho_p [kg/m^3]
    diameter: float  # volume-equivalent diameter d_v [m]
    restitution: float = 0.95  # normal restitution e_n, dimensionless, (0, 1]; cases: [0.5, 1]
    aspect_ratio: float = 0.0  # r_g = (l - d)/(l + d), dimensionless, (-1, 1)
    alpha: float = 1.0  # stress-orientation parameter of Eq. 4, <= 1 (Eq. 7)
    nu_c: float = 0.67  # critical volume fraction where g0 diverges

    def __repr__(self) -> str:
        return (
            f"Material(rho_p={self.density:g} kg/m3, d={self.diameter:g} m, "
            f"e_n={self.restitution:g}, r_g={self.aspect_ratio:g}, "
            f"alpha={self.alpha:g}, nu_c={self.nu_c:g})"
        )
