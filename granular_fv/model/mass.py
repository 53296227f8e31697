"""Mass balance ``d nu/dt + d(nu v_y + F)/dy = 0`` (docs/physics.md section 2).

==========================  ==========================================  ===================
continuous term             FiPy term                                   implicit in
==========================  ==========================================  ===================
d nu/dt                     TransientTerm (nu, nu)                      nu
d(nu v_y)/dy                CentralConvection (nu, nu) and (nu, v_y)    nu, v_y (Newton)
pressure smoothing d F/dy   Diffusion (nu, nu), (nu, T); Convection     nu, T, G
                            (nu, G); G = dp/dy is a tenth unknown;
                            "cells": Convection (nu, nu), (nu, T) too
==========================  ==========================================  ===================

F = -D [dp/dy|compact - mean of the cell gradients G] is the Rhie & Chow (1983)
pressure smoothing, D = xi d / (rho_p c) with the sound-speed-like
c = (T d pf/d nu)^(1/2) (docs/numerics.md, "Pressure smoothing"); with the upwind mass
flux, D carries nu_s/nu_f, nu_s the upwind nu of v_y (``solver.smoothing_upwind =
"velocity"``) or the nu of the cell F comes from ("flux").  The compact difference of p
is linearised with the face means of dp/dnu and dp/dT (``solver.smoothing_slopes =
"face_mean"``) or, Newton, with each cell's own ("cells").  No mass
crosses a wall (v_y = 0 and F = 0 there).  The mass flux ``rho_p (nu v_y + F)``
is what carries momentum and energy, so the mass law stores it on the iterate.
"""

from __future__ import annotations

import numpy as np

from granular_fv.numerics.fields import DPDY, NU, TEMP, VY


def upwind_face_values(geometry, cell: np.ndarray, velocity_f: np.ndarray) -> np.ndarray:
    """Face values (faces,) from the upwind cell of each interior face (walls: 0)."""
    return np.where(velocity_f > 0.0, geometry.lower_values(cell),
                    geometry.upper_values(cell))


def add_mass(ctx, system, it) -> None:
    """Mass balance rows; sets ``it.mass_flux`` and its divergence."""
    g, m = ctx.geometry, ctx.material
    rho, q0 = m.density, it.q0
    nu, temp = q0[NU], q0[TEMP]
    nu_f, vy_f = it.face[NU], it.face[VY]
    interior = g.interior
    upwind = ctx.sweep_settings.upwind_mass
    if upwind:
        # first-order upwind nu in the advective flux nu v_y: keeps nu > 0 where the
        # flow is dilute (the region above a chute's layer); Newton in both factors
        nu_up = upwind_face_values(g, nu, vy_f) * interior
        system.convection[NU, VY] += nu_up
        rising = vy_f > 0.0
        system.pair_flux_coupling(NU, NU, np.where(rising, vy_f, 0.0),
                                  np.where(rising, 0.0, vy_f), q0)
    else:
        system.convection[NU, NU] += vy_f * interior
        system.convection[NU, VY] += nu_f * interior
        system.source[NU] += g.divergence(nu_f * vy_f * interior)
    p = it.cell_closures["pressure"]
    pf, dpf = it.pressure_factor, it.pressure_factor_slope
    p_nu_f = g.face_average(rho * temp * dpf)
    c_temp_f = g.face_average(rho * pf)
    # pressure smoothing (Rhie & Chow 1983): F = -D [dp/dy|compact - mean of the
    # cell gradients G], with G an unknown of its own so that all of F is implicit
    sound_f = np.sqrt(g.face_average(temp * dpf))
    d_smooth = ctx.sweep_settings.smoothing * g.distance / (rho * sound_f) * interior
    drive = g.face_difference(p) - g.face_average(q0[DPDY])
    if upwind and ctx.sweep_settings.smoothing_upwind == "velocity":
        # the smoothing corrects the face velocity: carry it with the upwind nu of v_y
        d_smooth = d_smooth * nu_up / np.where(interior > 0, nu_f, 1.0)
        nu_f = nu_up
    elif upwind:  # "flux"
        # the smoothing corrects the face velocity: carry it with the nu of the cell it
        # comes from, upwind in its own direction (not v_y's), so that F stays continuous
        # where it changes sign; Newton in the ratio nu_s/nu_f = 2 nu_s/(nu_L + nu_U)
        mean_f = np.where(interior > 0, nu_f, 1.0)
        rising = np.where(drive < 0.0, 1.0, 0.0)  # F > 0: from the cell below
        nu_s = np.where(drive < 0.0, g.lower_values(nu), g.upper_values(nu)) * interior
        slope = -d_smooth * drive / (2.0 * mean_f * mean_f)
        system.pair_flux_coupling(NU, NU, slope * (2.0 * rising * mean_f - nu_s),
                                  slope * (2.0 * (1.0 - rising) * mean_f - nu_s), q0)
        d_smooth = d_smooth * nu_s / mean_f
        nu_f = nu_up
    smooth_flux = -d_smooth * drive
    system.convection[NU, DPDY] += d_smooth
    if ctx.sweep_settings.smoothing_slopes == "cells":
        # Newton in the compact difference of p: dp/dnu and dp/dT of each face's two cells
        # (their face means are not the slopes where p changes within a cell, as at a
        # free surface)
        for col, slope in ((NU, rho * temp * dpf), (TEMP, rho * pf)):
            weight = d_smooth / g.distance
            system.pair_flux_coupling(NU, col, weight * g.lower_values(slope),
                                      -weight * g.upper_values(slope), q0)
        system.source[NU] += g.divergence(d_smooth * g.face_difference(p))
    else:
        system.diffusion[NU, NU] += d_smooth * p_nu_f
        system.diffusion[NU, TEMP] += d_smooth * c_temp_f
        system.source[NU] += g.divergence(d_smooth * (g.face_difference(p)
                                                      - p_nu_f * g.face_difference(nu)
                                                      - c_temp_f * g.face_difference(temp)))
    it.mass_flux = rho * (nu_f * vy_f * interior + smooth_flux)
    it.mass_flux_divergence = g.divergence(it.mass_flux)


def apply_floor(nu: np.ndarray, floor: float) -> float:
    """Hold nu >= floor (when floor > 0), in place; returns the volume fraction added."""
    if floor <= 0.0 or not np.any(nu < floor):
        return 0.0
    low = nu < floor
    added = float(np.sum(floor - nu[low]))
    nu[low] = floor
    return added


def restore_total(nu: np.ndarray, target: float, proportional: bool) -> float:
    """Set the sum of nu (uniform cells) to target, in place: by a uniform shift, or, to
    keep nu above a floor, proportionally.  Returns the relative correction applied."""
    shift = (target - nu.sum()) / nu.size
    correction = abs(shift) / max(abs(target) / nu.size, 1e-300)
    if proportional:
        nu *= target / nu.sum()
    else:
        nu += shift
    return correction
