"""Fluctuation-energy closure of non-spherical grains: a dissipation factor (docs/physics.md
section 4, "Energy closure of non-spherical grains").

The collisional dissipation of the sphere closure (:func:`granular_fv.physics.closures.
collisional_dissipation`, Gamma_s = 12 (1 - e^2) nu G rho_p T^(3/2) / (sqrt(pi) d)) is
multiplied by

    F = 1 + c |r_g|^k (1 - b_S S) / (1 + b_G G + (b_C |r_g|^m_C G)^4)
          + c_R |r_g|^k_R (1 + e)^2 s^p_R (1 - q_R s) / (1 - e^2 + a_R (1 + e)^2 s),
    s = 1 / (1 + (b_C |r_g|^m_C G)^4),      G = nu g0(nu),

with S the alignment of A (:func:`granular_fv.physics.orientation.alignment`).  The first
excess scales with the sphere dissipation (1 - e^2): the stronger normal dissipation of the
rods' multi-contact collisions.  c >= 0 (``excess``) is its size in dilute flow, k > 0
(``shape_exponent``) how it grows with |r_g|, b_G >= 0 (``density_damping``) how it fades
with the contact density G, b_C >= 0 (``cage_damping``) where it is switched off in dense
flow and b_S in [0, 1] (``alignment_damping``) how it fades with alignment.  The switch s is
a dense-limit saturation: the extra loss needs a rod to turn between collisions, which it
can while the free path d / (6 sqrt(2) G) is long against the length |r_g| d by which its
ends reach past the volume-equivalent sphere; (b_C |r_g| G)^4 turns the excess off where
that ratio falls below about 1/b_C (the power 4 makes it a switch; the data cannot tell
4 from 3 or 6).  m_C > 0 (``cage_exponent``, default 1: that group) sets the group
b_C |r_g|^m_C G; m_C = 2 compares the contact density with the rotational compliance
kappa ~ r_g^2 of a rod, the share of a contact's impulse that acts on its rotation: the
rotations of a rod are quenched by its enduring contacts where kappa G is large.

The second excess is the translational energy that eccentric collisions hand to the
rotations, reduced from a two-temperature balance (translational T, rotational T_r; rough
spheres: Lun 1991, Huthmann & Zippelius 1997, Luding et al. 1998): per collision the
translation loses X (T - T_r) to the rotations, X ~ (1 + e)^2 (a normal impulse
P = (1 + e) m_eff g_n at a lever arm ~ r_g d), and the rotations lose D_r T_r of their own,
D_r ~ (1 - e^2) when the restitution dissipates them.  The steady rotational balance
X (T - T_r) = D_r T_r gives T_r/T = X/(X + D_r) and the translational excess
X D_r/(X + D_r), i.e. the term above with a_R (1 + e)^2 = (1 - e^2) X/D_r: a_R >= 0
(``rotation_heating``) is the ratio of the exchange to the rotations' own loss, a_R = 0 the
cold-rotation limit c_R |r_g|^k_R (1 + e)/(1 - e) (nothing given back).  The dense switch s
either hinders the exchange itself (X ~ s) or damps the rotations (D_r ~ 1/s, by enduring
and multiple contacts); p_R in [0, 1] (``exchange_switch``) is the share of the first.
q_R in [0, 1] (``caged_exchange``) is the share of the exchange that only caged grains
lose: a share s of the collisions is between free grains, whose rotations equilibrate with
the translation and give that share back, a share 1 - s between caged grains, whose
rotations the enduring contacts damp, so that they lose all of it.  With a_R = p_R = 0
and q_R = 1 the term is c_R |r_g|^k_R (1 + e)/(1 - e) (1 - s): cold rotations in dense flow,
none in dilute flow.
c_R |r_g|^k_R >= 0 (``exchange`` c_R, ``exchange_exponent`` k_R > 0, default 2; kappa ~ r_g^2
near spheres gives k_R = 2) is the exchange per collision.  As e -> 1 with a_R > 0 the term
tends to c_R |r_g|^k_R s^(p_R - 1)/a_R (equipartition, T_r -> T); the closure still needs
the grains' restitution e < 1 (``restitution``, the material's e_n) for c_R > 0.  The
derivation and the limits are in docs/physics.md section 4.  F >= 1 for every state.
Equivalently the dissipation uses an effective restitution e_eff with
1 - e_eff^2 = F (1 - e^2) (:func:`effective_restitution`).

F = 1 exactly for ``model = "sphere"`` (the default), for c = c_R = 0 and for r_g = 0: the
sphere closure is then used unchanged (:meth:`EnergyClosure.is_sphere`; no arithmetic is
done).  With a_R = p_R = q_R = 0 (their defaults) the exchange is evaluated as
c_R |r_g|^k_R (1 + e)/(1 - e), and with m_C = 1 (its default) the group as b_C |r_g| G.
F does not depend on T, so Gamma keeps its T^(3/2) scaling; its nu- and A-derivatives
(:meth:`EnergyClosure.dissipation`) are analytic, dS/dA from the eigenvector of A'
(:func:`alignment_gradient`).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from granular_fv.physics.closures import radial_distribution, radial_distribution_derivative
from granular_fv.physics.orientation import alignment
from granular_fv.physics.tensors import unpack_orientation

#: The closure's names in case files (``temperature.dissipation``).
MODELS = ("sphere", "shape")
#: The parameters in the order of the case key
#: ``temperature.dissipation = [c, k, b_G, b_S, c_R, b_C, k_R, a_R, p_R, q_R, m_C]`` (their
#: names in ``granular-fv fit``), with their defaults and ranges.
PARAMETERS = {"c": (None, 0.0, None), "k": (2.0, 0.0, None), "b_G": (0.0, 0.0, None),
              "b_S": (0.0, 0.0, 1.0), "c_R": (0.0, 0.0, None), "b_C": (0.0, 0.0, None),
              "k_R": (2.0, 0.0, None), "a_R": (0.0, 0.0, None), "p_R": (0.0, 0.0, 1.0),
              "q_R": (0.0, 0.0, 1.0), "m_C": (1.0, 0.0, None)}
#: The range that ``granular-fv fit`` explores for each parameter, and the largest values
#: a case accepts (a larger c overflows the factor long before a run could use it).
PARAMETER_BOUNDS = {"c": (0.0, 200.0), "k": (0.2, 8.0), "b_G": (0.0, 20.0), "b_S": (0.0, 1.0),
                    "c_R": (0.0, 10.0), "b_C": (0.0, 20.0), "k_R": (0.2, 8.0),
                    "a_R": (0.0, 10.0), "p_R": (0.0, 1.0), "q_R": (0.0, 1.0),
                    "m_C": (0.2, 8.0)}
#: The power of the dense-limit switch (b_C |r_g| G)^CAGE_POWER.
CAGE_POWER = 4.0
#: Change of the full A per unit change of each of its five stored components.
_A_DIRECTIONS = unpack_orientation(np.eye(5)) - unpack_orientation(np.zeros(5))


@dataclass(frozen=True)
class EnergyClosure:
    """The dissipation factor F of the module docstring (defaults: the sphere closure)."""

    model: str = "sphere"  # "sphere" (F = 1) or "shape"
    excess: float = 0.0  # c >= 0
    shape_exponent: float = 2.0  # k > 0
    density_damping: float = 0.0  # b_G >= 0
    alignment_damping: float = 0.0  # b_S in [0, 1]
    exchange: float = 0.0  # c_R >= 0, rotational exchange
    cage_damping: float = 0.0  # b_C >= 0, dense-limit switch
    exchange_exponent: float = 2.0  # k_R > 0, growth of the exchange with |r_g|
    rotation_heating: float = 0.0  # a_R >= 0, exchange over the rotations' own loss
    exchange_switch: float = 0.0  # p_R in [0, 1], share of the dense switch hindering exchange
    caged_exchange: float = 0.0  # q_R in [0, 1], share of the exchange lost by caged grains only
    cage_exponent: float = 1.0  # m_C > 0, the switch's group b_C |r_g|^m_C G
    restitution: float | None = None  # e_n of the grains, < 1 (needed when c_R > 0)

    def __post_init__(self):
        if self.model not in MODELS:
            raise ValueError(f"model must be one of {MODELS}, not {self.model!r}")

    def for_restitution(self, restitution: float) -> EnergyClosure:
        """This closure for grains of restitution e (the exchange term's e)."""
        if self.model == "sphere" or self.exchange == 0.0:
            return self
        return replace(self, restitution=float(restitution))

    def is_sphere(self, aspect_ratio: float) -> bool:
        """True when F = 1 identically (the sphere closure is used as it is)."""
        return (self.model == "sphere" or (self.excess == 0.0 and self.exchange == 0.0)
                or aspect_ratio == 0.0)

    def _exchange_restitution(self) -> float:
        e = self.restitution
        if e is None or not 0.0 <= e < 1.0:
            raise ValueError(f"the rotational exchange c_R = {self.exchange!r} needs the "
                             f"grains' restitution e in [0, 1), not {e!r}")
        return e

    def exchange_excess(self, aspect_ratio: float, g=None):
        """The rotational-exchange part of F - 1 at contact density(ies) G = nu g0 ``g``
        (needed only when a_R, p_R or q_R > 0 with b_C > 0):
        c_R |r_g|^k_R (1 + e)^2 s^p_R (1 - q_R s) / (1 - e^2 + a_R (1 + e)^2 s)."""
        return self._exchange_slope(aspect_ratio, g)[0]

    def _exchange_slope(self, aspect_ratio: float, g):
        """(the exchange part of F - 1, its derivative in G)."""
        if self.exchange == 0.0:
            return 0.0, 0.0
        e = self._exchange_restitution()
        size = self.exchange * abs(aspect_ratio) ** self.exchange_exponent
        if not self._switched_exchange():  # cold rotations
            return size * (1.0 + e) / (1.0 - e), 0.0
        cage = self._cage(aspect_ratio)
        if cage == 0.0:  # s = 1
            s, d_log_s = 1.0, 0.0
        else:
            s = 1.0 / (1.0 + (cage * g) ** CAGE_POWER)
            d_log_s = -CAGE_POWER * cage * (cage * g) ** (CAGE_POWER - 1.0) * s
        heated = self.rotation_heating * (1.0 + e) ** 2
        denominator = 1.0 - e * e + heated * s
        value = size * (1.0 + e) ** 2 * s ** self.exchange_switch / denominator
        slope = value * (self.exchange_switch - heated * s / denominator) * d_log_s
        if self.caged_exchange == 0.0:
            return value, slope
        caged = 1.0 - self.caged_exchange * s  # the share lost by caged grains only
        return value * caged, slope * caged - value * self.caged_exchange * s * d_log_s

    def _cage(self, aspect_ratio: float) -> float:
        """b_C |r_g|^m_C, the switch's group per unit contact density G (x^1 is x exactly, so
        m_C = 1 is the group b_C |r_g| G bit for bit)."""
        return self.cage_damping * abs(aspect_ratio) ** self.cage_exponent

    def _switched_exchange(self) -> bool:
        """True when the exchange depends on the dense switch s (a_R, p_R or q_R > 0)."""
        return (self.rotation_heating != 0.0 or self.exchange_switch != 0.0
                or self.caged_exchange != 0.0)

    def uses_alignment(self, aspect_ratio: float) -> bool:
        """True when F depends on the orientation tensor (through S)."""
        return not self.is_sphere(aspect_ratio) and self.alignment_damping != 0.0

    def factor(self, nu, aspect_ratio: float, alignment_s=0.0, nu_c: float = 0.67):
        """F at volume fraction(s) ``nu`` and alignment(s) S. Dimensionless, >= 1."""
        return self.factor_slopes(nu, aspect_ratio, alignment_s, nu_c)[0]

    def factor_slopes(self, nu, aspect_ratio: float, alignment_s=0.0, nu_c: float = 0.67):
        """(F, dF/dnu at fixed A, dF/dS), broadcast over ``nu`` and ``alignment_s``."""
        nu = np.asarray(nu, dtype=float)
        s = np.asarray(alignment_s, dtype=float)
        if self.is_sphere(aspect_ratio):
            one = np.ones(np.broadcast(nu, s).shape)
            return one, 0.0 * one, 0.0 * one
        g = nu * radial_distribution(nu, nu_c)
        dg = radial_distribution(nu, nu_c) + nu * radial_distribution_derivative(nu, nu_c)
        shape = self.excess * abs(aspect_ratio) ** self.shape_exponent
        cage = self._cage(aspect_ratio)
        damping = 1.0 / (1.0 + self.density_damping * g + (cage * g) ** CAGE_POWER)
        orient = 1.0 - self.alignment_damping * s
        excess = shape * orient * damping
        d_denominator = (self.density_damping + CAGE_POWER * cage * (cage * g) ** (
            CAGE_POWER - 1.0)) * dg
        exchange, d_exchange = self._exchange_slope(aspect_ratio, g)
        d_factor = -excess * d_denominator * damping
        if self._switched_exchange():
            d_factor = d_factor + d_exchange * dg
        return (1.0 + excess + exchange, d_factor,
                -shape * self.alignment_damping * damping + 0.0 * nu)

    def dissipation(self, coefficients: dict, nu, a_components, aspect_ratio: float,
                    nu_c: float = 0.67, slopes: bool = False):
        """Gamma of this closure from the sphere closure's ``coefficients``
        (:func:`~granular_fv.physics.closures.kinetic_coefficients` at nu, T).

        ``a_components`` (5, ...) are the stored components of A at the same points.
        Returns Gamma [W/m^3]; with ``slopes`` (Gamma, dGamma/dnu at fixed T and A,
        dGamma/dA (5, ...) or None when F does not depend on A).  For the sphere
        closure these are the coefficients' own arrays.  dGamma/dnu is None when the
        coefficients carry no ``d_dissipation`` (a caller at fixed nu).
        """
        gamma = coefficients["dissipation"]
        d_sphere = coefficients.get("d_dissipation")
        if self.is_sphere(aspect_ratio):
            return (gamma, d_sphere, None) if slopes else gamma
        a5 = np.moveaxis(np.asarray(a_components, dtype=float), 0, -1)
        s = alignment(unpack_orientation(a5))[0] if self.uses_alignment(aspect_ratio) else 0.0
        f, df_dnu, df_ds = self.factor_slopes(nu, aspect_ratio, s, nu_c)
        if not slopes:
            return gamma * f
        d_gamma = None if d_sphere is None else d_sphere * f + gamma * df_dnu
        a_slope = None
        if self.uses_alignment(aspect_ratio):
            a_slope = gamma * df_ds * np.moveaxis(alignment_gradient(a5), -1, 0)
        return gamma * f, d_gamma, a_slope

    def __repr__(self) -> str:
        if self.model == "sphere":
            return "EnergyClosure(sphere)"
        return (f"EnergyClosure(shape: c={self.excess:g}, k={self.shape_exponent:g}, "
                f"b_G={self.density_damping:g}, b_S={self.alignment_damping:g}, "
                f"c_R={self.exchange:g}, b_C={self.cage_damping:g}, "
                f"k_R={self.exchange_exponent:g}, a_R={self.rotation_heating:g}, "
                f"p_R={self.exchange_switch:g}, q_R={self.caged_exchange:g}, "
                f"m_C={self.cage_exponent:g}, "
                f"e={self.restitution})")


SPHERE = EnergyClosure()


def closure_problem(value) -> str | None:
    """Why a value of the case key ``temperature.dissipation`` ("sphere" or
    [c, k, b_G, b_S, c_R, b_C, k_R, a_R, p_R, q_R, m_C], trailing ones optional) is invalid,
    or None."""
    names = list(PARAMETERS)
    listed = "[" + ", ".join(names) + "]"
    if not isinstance(value, list):
        return None if value == "sphere" else f'must be "sphere" or {listed}'
    if not 1 <= len(value) <= len(names) or not all(
            type(v) in (int, float) and np.isfinite(v) for v in value):
        return f"must be a list of 1 to {len(names)} numbers {listed}"
    for name, v in zip(names, value, strict=False):
        _, low, high = PARAMETERS[name]
        positive = name in ("k", "k_R", "m_C")
        if v < low or (positive and v == 0.0) or (high is not None and v > high):
            span = (f"[{low:g}, {high:g}]" if high is not None else
                    "(0, inf)" if positive else f"[{low:g}, inf)")
            return f"{name} = {v!r} must be in {span}"
    return None


def alignment_gradient(a_components) -> np.ndarray:
    """dS/dA_k (..., 5) for the five stored components of A (..., 5).

    S is the largest eigenvalue of (3/2) A' with unit eigenvector u, so for a simple
    eigenvalue dS = (3/2) u.dA.u: dS/dA_k = (3/2) u.E_k.u with E_k the change of the full
    A per unit change of component k (A_zz = 1 - A_xx - A_yy).  Where the largest
    eigenvalue is multiple (isotropic A) the derivative is that of one eigenvector.
    """
    a = unpack_orientation(a_components)
    u = alignment(a)[1]
    return 1.5 * np.einsum("...i,kij,...j->...k", u, _A_DIRECTIONS, u)


def effective_restitution(factor, restitution: float):
    """e_eff with 1 - e_eff^2 = F (1 - e^2): the restitution a sphere closure would need
    for the same dissipation (nan where F (1 - e^2) > 1)."""
    rest = 1.0 - np.asarray(factor, dtype=float) * (1.0 - restitution**2)
    return np.sqrt(np.where(rest >= 0.0, rest, np.nan))
