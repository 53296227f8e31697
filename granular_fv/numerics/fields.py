"""Names and storage order of the nine unknowns of the finite-volume engine."""

FIELDS: tuple[str, ...] = ("nu", "vx", "vy", "T", "Axx", "Ayy", "Axy", "Axz", "Ayz")
IDX: dict[str, int] = {name: k for k, name in enumerate(FIELDS)}
NU, VX, VY, TEMP = IDX["nu"], IDX["vx"], IDX["vy"], IDX["T"]
A_ROWS = slice(IDX["Axx"], IDX["Ayz"] + 1)
VELOCITY_ROWS = (VX, VY)
#: Physical velocity component of each velocity row (x = 0, y = 1).
VELOCITY_AXIS = {VX: 0, VY: 1}
#: The engine also carries G = dp/dy at cells [Pa/m], the auxiliary unknown of
#: the pressure smoothing (stored in snapshots as ``dpdy`` for exact restarts).
ENGINE_FIELDS: tuple[str, ...] = FIELDS + ("dpdy",)
DPDY = len(FIELDS)
NF = len(ENGINE_FIELDS)
