"""HDF5 snapshot files (layout in docs/user_guide.md, "Output files") and their loader.

Layout::

    /                 attrs: format, format_version, granular_fv_version, case (JSON), created
    /grid/x, /grid/y  cell-centre coordinates [m] (absent axes omitted)
    /time (nt,) [s]   /step (nt,)   /dt_next (nt,) [s] (the step size the run would take next)
    /fields/<name>    (nt,) 0D, (nt, ny) 1D, (nt, ny, nx) 2D; attrs units, long_name
    /walls/<name>     (nt, 2) at the (bottom, top) walls of cases with walls; attrs as above

Files are written in HDF5 single-writer/multiple-reader (SWMR) mode and
flushed after every snapshot: another process can read a file while the run
writes it, and a run killed at any moment leaves a file that is readable up
to its last completed snapshot.  The time axis is extended last, so a reader
never sees a time whose fields are not yet written.
"""

from __future__ import annotations

import datetime as _dt
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

import h5py
import numpy as np

from granular_fv.version import __version__

FORMAT = "granular_fv.io.snapshots"
FORMAT_VERSION = 1


@dataclass(frozen=True)
class FieldSpec:
    """Name, units and description of a stored field."""

    name: str
    units: str
    long_name: str


#: Fields every run writes, with units.
STATE_FIELDS = (
    FieldSpec("nu", "1", "solid volume fraction"),
    FieldSpec("vx", "m/s", "velocity along x (flow)"),
    FieldSpec("vy", "m/s", "velocity along y (gradient)"),
    FieldSpec("T", "m^2/s^2", "granular temperature"),
    FieldSpec("Axx", "1", "orientation tensor A_xx"),
    FieldSpec("Ayy", "1", "orientation tensor A_yy"),
    FieldSpec("Axy", "1", "orientation tensor A_xy"),
    FieldSpec("Axz", "1", "orientation tensor A_xz"),
    FieldSpec("Ayz", "1", "orientation tensor A_yz"),
)
DERIVED_FIELDS = (
    FieldSpec("S", "1", "alignment: largest eigenvalue of (3/2) A'"),
    FieldSpec("theta", "degree", "angle of the director from x in the x-y plane"),
    FieldSpec("p", "Pa", "particle pressure"),
    FieldSpec("tau", "Pa", "shear stress -sigma_xy"),
    FieldSpec("sigma_yy", "Pa", "normal stress sigma_yy (compressive positive)"),
    FieldSpec("dpdy", "Pa/m", "pressure gradient dp/dy at cells (engine unknown G)"),
    FieldSpec("production", "W/m^3", "stress working -sigma:D"),
    FieldSpec("dissipation", "W/m^3", "collisional dissipation Gamma"),
    FieldSpec("Tstar", "1", "T/(d gamma_dot)^2 with the imposed or nominal shear rate"),
    FieldSpec("p_star", "1", "p/(rho_p d^2 gamma_dot^2)"),
    FieldSpec("tau_star", "1", "tau/(rho_p d^2 gamma_dot^2)"),
    FieldSpec("tau_over_p", "1", "stress ratio tau/p"),
    FieldSpec("viscosity_star", "1", "tau/(rho_p d T^(1/2) gamma_dot)"),
)


#: Quantities at the two walls (bottom y = 0, top y = H), written by cases with walls.
WALL_FIELDS = (
    FieldSpec("slip_velocity", "m/s", "v_x - U_w on the wall face"),
    FieldSpec("shear_stress", "Pa", "tau = -sigma_xy on the wall face (x-momentum flux)"),
    FieldSpec("normal_stress", "Pa", "sigma_yy on the wall face (y-momentum flux)"),
    FieldSpec("temperature", "m^2/s^2", "granular temperature on the wall face"),
    FieldSpec("energy_flux", "W/m^2", "flux of fluctuation energy from the wall into the flow"),
)
#: The walls, in storage order.
WALLS = ("bottom", "top")


class SnapshotWriter:
    """Append snapshots to one HDF5 file.  Use as a context manager."""

    def __init__(self, path, case_json: str, grid: Mapping[str, np.ndarray],
                 fields=STATE_FIELDS + DERIVED_FIELDS, append: bool = False,
                 extra_attrs: Mapping | None = None, walls=()):
        self.path = Path(path)
        self.specs = tuple(fields)
        self.wall_specs = tuple(walls)
        if append:
            self.file = _open_for_append(self.path)
        else:
            self.file = h5py.File(self.path, "w", libver="latest")
            self._create(case_json, grid)
            self.file.attrs.update(extra_attrs or {})
        self.file.swmr_mode = True
        self.count = int(self.file["time"].shape[0])

    def _create(self, case_json, grid):
        f = self.file
        f.attrs.update(format=FORMAT, format_version=FORMAT_VERSION,
                       granular_fv_version=__version__, case=case_json,
                       created=_dt.datetime.now(_dt.UTC).isoformat())
        shape = ()
        g = f.create_group("grid")
        for axis in ("y", "x"):
            if axis in grid:
                ds = g.create_dataset(axis, data=np.asarray(grid[axis], float))
                ds.attrs.update(units="m", long_name=f"cell-centre {axis}")
                shape += (len(grid[axis]),)
        for name, units in (("time", "s"), ("step", "1"), ("dt_next", "s")):
            dtype = "i8" if name == "step" else "f8"
            ds = f.create_dataset(name, shape=(0,), maxshape=(None,), dtype=dtype, chunks=(256,))
            ds.attrs["units"] = units
        fg = f.create_group("fields")
        for spec in self.specs:
            ds = fg.create_dataset(spec.name, shape=(0,) + shape, maxshape=(None,) + shape,
                                   dtype="f8", chunks=(max(1, 4096 // max(1, int(np.prod(shape))))
                                                       ,) + shape)
            ds.attrs.update(units=spec.units, long_name=spec.long_name)
        if self.wall_specs:
            wg = f.create_group("walls")
            wg.attrs["walls"] = list(WALLS)
            for spec in self.wall_specs:
                ds = wg.create_dataset(spec.name, shape=(0, len(WALLS)),
                                       maxshape=(None, len(WALLS)), dtype="f8",
                                       chunks=(256, len(WALLS)))
                ds.attrs.update(units=spec.units, long_name=spec.long_name)

    def write(self, time: float, step: int, dt_next: float, fields: Mapping[str, np.ndarray],
              walls: Mapping[str, np.ndarray] | None = None):
        """Append one snapshot (fields, and wall quantities if the file has them) and
        flush it to disk."""
        n = self.count
        groups = [(self.file["fields"], self.specs, fields)]
        if "walls" in self.file:
            groups.append((self.file["walls"], self.wall_specs, walls))
        for group, specs, values in groups:
            for spec in specs:
                ds = group[spec.name]
                ds.resize(n + 1, axis=0)
                ds[n] = np.asarray(values[spec.name], float)
                ds.flush()
        for name, value in (("step", step), ("dt_next", dt_next), ("time", time)):
            ds = self.file[name]
            ds.resize(n + 1, axis=0)
            ds[n] = value
            ds.flush()
        self.file.flush()
        self.count = n + 1

    def close(self):
        if self.file.id.valid:
            self.file.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def _open_for_append(path: Path) -> h5py.File:
    """Open a snapshot file to append to it.

    A file whose writer was killed still carries the SWMR-writer flag and
    cannot be opened for writing; its completed snapshots are then copied
    into a fresh file that atomically takes its place (nothing is lost).
    """
    try:
        return h5py.File(path, "r+", libver="latest")
    except OSError:
        pass
    tmp = path.with_name(path.name + ".restart-tmp")
    with _open(path) as old, h5py.File(tmp, "w", libver="latest") as new:
        n = old["time"].shape[0]
        new.attrs.update(dict(old.attrs))
        if "grid" in old:
            old.copy("grid", new)
        for name in ("time", "step", "dt_next"):
            ds = new.create_dataset(name, data=old[name][:n], maxshape=(None,), chunks=(256,))
            ds.attrs.update(dict(old[name].attrs))
        for group in ("fields", "walls"):
            if group not in old:
                continue
            fg = new.create_group(group)
            fg.attrs.update(dict(old[group].attrs))
            for name, src in old[group].items():
                ds = fg.create_dataset(name, data=src[:n], maxshape=(None,) + src.shape[1:],
                                       chunks=src.chunks)
                ds.attrs.update(dict(src.attrs))
    tmp.replace(path)
    return h5py.File(path, "r+", libver="latest")


def _open(path) -> h5py.File:
    f = h5py.File(path, "r", libver="latest", swmr=True)
    if f.attrs.get("format") != FORMAT:
        f.close()
        raise ValueError(f"{path}: not a granular_fv snapshot file")
    return f


def read_last(path) -> dict:
    """The last completed snapshot: time, step, dt_next, case JSON and every field."""
    with _open(path) as f:
        n = f["time"].shape[0]
        if n == 0:
            raise ValueError(f"{path}: holds no snapshot")
        out = {"time": float(f["time"][n - 1]), "step": int(f["step"][n - 1]),
               "dt_next": float(f["dt_next"][n - 1]), "case": f.attrs["case"],
               "count": n, "fields": {}}
        for name, ds in f["fields"].items():
            if ds.shape[0] >= n:
                out["fields"][name] = ds[n - 1]
        return out


def open_snapshots(path):
    """Load a snapshot file as an :class:`xarray.Dataset` (dims time, y, x).

    Wall quantities, when present, are variables ``wall_<name>`` on (time, wall)
    with ``wall`` = ("bottom", "top").

    Only completed snapshots are returned (a file still being written, or
    left by a killed run, is cut at its last full snapshot).
    """
    import xarray as xr

    with _open(path) as f:
        n = f["time"].shape[0]
        coords = {"time": ("time", f["time"][:n], {"units": "s"})}
        dims = ("time",)
        for axis in ("y", "x"):
            if axis in f.get("grid", {}):
                coords[axis] = (axis, f["grid"][axis][:], {"units": "m"})
                dims += (axis,)
        coords["step"] = ("time", f["step"][:n])
        data = {}
        for name, ds in f["fields"].items():
            data[name] = (dims, ds[:n], dict(ds.attrs))
        if "walls" in f:
            coords["wall"] = ("wall", list(WALLS))
            for name, ds in f["walls"].items():
                data[f"wall_{name}"] = (("time", "wall"), ds[:n], dict(ds.attrs))
        attrs = {k: (v.decode() if isinstance(v, bytes) else v) for k, v in f.attrs.items()}
    return xr.Dataset(data, coords=coords, attrs=attrs)
