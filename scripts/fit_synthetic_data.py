"""Write synthetic measurement CSVs for ``granular-fv fit`` from the model itself.

Rows (nu, r_g, e_n, Tstar, S, theta, viscosity_star, tau_star) of steady
homogeneous shear: T* from the energy balance, S, theta from Eq. 10 and the
stress from Eq. 11, with known phi, psi and alpha, plus seeded Gaussian noise
of standard deviation ``noise_s`` on S, ``noise_theta`` [deg] on theta and the
relative ``noise_stress`` on the stresses.  Used by tests/test_fit.py and for
the example in docs/studies.md:

    python scripts/fit_synthetic_data.py synthetic.csv
    granular-fv fit synthetic.csv --form letter --fix a1_prolate=0.75 ...
"""

from __future__ import annotations

import argparse

import numpy as np
import pandas as pd

from granular_fv.physics.material import Material
from granular_fv.physics.orientation import OrientationParameters
from granular_fv.problems.homogeneous_shear import HomogeneousShear


def synthetic_rows(nu_values, r_values, phi, psi, alpha=1.0, restitution=0.95, seed=0,
                   noise_s=0.005, noise_theta=0.5, noise_stress=0.01) -> pd.DataFrame:
    """Rows for every (nu, r_g); ``phi(r_g)`` and ``psi(nu, r_g)`` are callables."""
    rng = np.random.default_rng(seed)
    rows = []
    for r in r_values:
        for nu in nu_values:
            material = Material(2500.0, 1e-3, restitution, r, alpha, 0.67)
            params = OrientationParameters(float(phi(r)), float(psi(nu, r)))
            balance = HomogeneousShear(material, params, nu, 100.0)
            # the balance solve may probe T < 0 on its way and recovers (NaN rates are
            # rejected by its checks), so let NumPy warn quietly there
            with np.errstate(invalid="ignore", over="ignore", divide="ignore"):
                temperature, _ = balance.steady_state()
            tstar = temperature / balance.temperature_scale
            prescribed = HomogeneousShear(material, params, nu, 100.0, "prescribed", tstar)
            temperature, a5 = prescribed.steady_state()
            d = {k: float(v) for k, v in prescribed.diagnostics(temperature, a5).items()}
            rows.append({
                "nu": nu, "r_g": r, "e_n": restitution, "Tstar": tstar,
                # S is in [0, 1] by definition: noisy values are clipped (rarely
                # needed: only where S is within a few noise_s of 0)
                "S": float(np.clip(d["S"] + noise_s * rng.standard_normal(), 0.0, 1.0)),
                "theta": d["theta"] + noise_theta * rng.standard_normal(),
                "viscosity_star": d["viscosity_star"] * (1 + noise_stress
                                                          * rng.standard_normal()),
                "tau_star": d["tau_star"] * (1 + noise_stress * rng.standard_normal()),
            })
    return pd.DataFrame(rows)


def main() -> None:
    from granular_fv.physics.orientation import alignment_parameter_fit, relaxation_parameter_fit

    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("output", help="CSV file to write")
    p.add_argument("--seed", type=int, default=0)
    args = p.parse_args()
    table = synthetic_rows(np.linspace(0.2, 0.6, 9), [-0.8, -0.6, -0.4, -0.2, 0.2, 0.4, 0.6,
                                                      0.8],
                           alignment_parameter_fit, relaxation_parameter_fit, seed=args.seed)
    table.to_csv(args.output, index=False)
    print(f"wrote {len(table)} rows to {args.output}")


if __name__ == "__main__":
    main()
