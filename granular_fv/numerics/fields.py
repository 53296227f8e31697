"""Storage order of the engine's unknowns: the nine fields and the auxiliary G.

The nine fields are :mod:`granular_fv.physics.fields`; the engine also carries
G = dp/dy at cells [Pa/m], the auxiliary unknown of the pressure smoothing
(stored in snapshots as ``dpdy`` for exact restarts).
"""

from granular_fv.physics.fields import (  # noqa: F401  (re-exported for the engine)
    A_COMPONENTS,
    A_ROWS,
    FIELDS,
    IDX,
    NU,
    TEMP,
    VELOCITY_AXIS,
    VELOCITY_ROWS,
    VX,
    VY,
)

ENGINE_FIELDS: tuple[str, ...] = FIELDS + ("dpdy",)
DPDY = len(FIELDS)
NF = len(ENGINE_FIELDS)
