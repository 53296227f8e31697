"""Names and storage order of the nine fields of the state.

The state of a point is ``nu, vx, vy, T`` and the five stored components of A
(:data:`A_COMPONENTS`, conventions in :mod:`granular_fv.physics.tensors`).
Arrays of states carry the fields on their first axis; code addresses them by
these names, never by bare numbers.
"""

#: The five stored components of A, in storage order (A_zz = 1 - A_xx - A_yy).
A_COMPONENTS: tuple[str, ...] = ("Axx", "Ayy", "Axy", "Axz", "Ayz")
FIELDS: tuple[str, ...] = ("nu", "vx", "vy", "T") + A_COMPONENTS
IDX: dict[str, int] = {name: k for k, name in enumerate(FIELDS)}
NU, VX, VY, TEMP = IDX["nu"], IDX["vx"], IDX["vy"], IDX["T"]
A_ROWS = slice(IDX["Axx"], IDX["Ayz"] + 1)
VELOCITY_ROWS = (VX, VY)
#: Physical velocity component of each velocity row (x = 0, y = 1).
VELOCITY_AXIS = {VX: 0, VY: 1}
