"""Cross-checks of a chute case: its base, its free surface and the room above the layer
(docs/user_guide.md, "Chute")."""

from __future__ import annotations

import numpy as np

from granular_fv.io import schema
from granular_fv.io.case.values import CaseError, show
from granular_fv.io.schema import BOUNDARY_SIDES

#: Widest cell of a chute, in diameters (docs/physics.md, "The free surface of a chute").
MAX_CELL_D = 0.5


def check_free_surface(c, name_of) -> None:
    """A chute has a base below and a free surface on top, with room above the layer.

    ``c`` is the validated case; ``name_of(path, default)`` gives a key's name as the
    user wrote it (``[walls]`` shorthand or ``[boundaries.*]``)."""
    src = c.source
    for side in BOUNDARY_SIDES:
        b, name = c.boundary(side), name_of(("boundaries", side, "type"),
                                              f"boundaries.{side}.type")
        surface, chute_top = b.type == "free_surface", c.kind == "chute" and side == "top"
        if surface and not chute_top:
            raise CaseError(f"{src}: key {name} = {b.type!r}: type \"free_surface\" is the top "
                            f"of a chute and only that; a chute's base is \"no_slip\" or "
                            f"\"johnson_jackson\"")
        if chute_top and not surface:
            raise CaseError(f"{src}: key {name} = {b.type!r}: the top of a chute must be "
                            f"\"free_surface\"")
        if surface and b.temperature != "adiabatic":
            raise CaseError(f"{src}: key boundaries.top.temperature = {b.temperature!r}: no "
                            f"energy crosses a free surface, must be \"adiabatic\"")
    if c.kind != "chute":
        return
    if c.boundary("bottom").type == "free_slip":
        raise CaseError(f"{src}: key boundaries.bottom.type = \"free_slip\": a chute's base "
                        f"must hold the layer, must be \"no_slip\" or \"johnson_jackson\"")
    if c.gravity.magnitude <= 0.0:
        raise CaseError(f"{src}: key gravity.magnitude = {c.gravity.magnitude!r}: a chute "
                        f"flows under gravity, must be in (0, inf)")
    beta = c.gravity.incline_deg
    if abs(beta) >= 90.0:
        raise CaseError(f"{src}: key gravity.incline_deg = {show(beta)}: on a vertical base "
                        f"no weight presses the layer onto it (g cos(beta) = 0) and it falls "
                        f"freely; a chute must be in (-90, 90) deg")
    if c.flow.start != "rest" and c.material.restitution == 1.0:
        raise CaseError(f"{src}: key material.restitution = 1.0: elastic grains dissipate "
                        f"nothing, so the local (Bagnold) balance of flow.start = "
                        f"\"{c.flow.start}\" does not exist; give material.restitution in "
                        f"(0, 1) or flow.start = \"rest\"")
    depth = c.flow.layer_depth * c.material.diameter
    highest = schema.GridSection.__dataclass_fields__["height"].metadata["high"]
    if 1.2 * depth > highest:
        raise CaseError(f"{src}: key flow.layer_depth = {show(c.flow.layer_depth)}: a layer "
                        f"{depth:g} m deep needs grid.height >= {1.2 * depth:g} m, above its "
                        f"largest value {highest:g} m; with material.diameter = "
                        f"{c.material.diameter:g} m, flow.layer_depth must be in (0, "
                        f"{highest / (1.2 * c.material.diameter):.6g}]")
    if c.grid.height < 1.2 * depth:
        raise CaseError(f"{src}: key grid.height = {c.grid.height!r}: the free surface needs "
                        f"room above the layer (flow.layer_depth d = {depth:g} m), must be in "
                        f"[{1.2 * depth:g}, inf)")
    cell = c.grid.height / c.grid.ny
    if cell > MAX_CELL_D * c.material.diameter:
        raise CaseError(f"{src}: key grid.ny = {c.grid.ny}: cells of {cell:g} m are wider than "
                        f"{MAX_CELL_D:g} d; the free surface, whose scale height is a fraction "
                        f"of d, needs grid.height / grid.ny <= {MAX_CELL_D:g} d, must be in "
                        f"[{int(np.ceil(c.grid.height / (MAX_CELL_D * c.material.diameter)))}, "
                        f"100000]")
