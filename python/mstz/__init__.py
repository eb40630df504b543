"""mstz from Python: RS-cell libraries, one cell's energy, stress, relaxation and elastic
tangent, AQS curves, and run folders read back as numpy arrays.

Everything is computed by the mstz Rust library (the compiled module ``mstz._mstz``); this
package gives it Python signatures and shapes. Atomistic quantities are in reduced
Lennard-Jones units (sigma_AA, eps_AA, unit mass), stresses tension positive; a run folder's
tables are in the units their column names say (SI, MPa).

    import mstz
    lib = mstz.Library.load("cache/library.mstzlib")
    cell = lib.cell(0)
    r = cell.relax([[1, 0, 0.02], [0, 1, 0], [0, 0, 1]])
    print(r["energy_per_atom"], r["cauchy"][0, 2], r["stop"])
    curve = mstz.aqs(cell, path="shear-xz", max=0.1, step=1e-3)
    run = mstz.read_run("runs/default")
"""

from __future__ import annotations

import json
from os import PathLike, fspath
from typing import Any, Callable, Dict, Optional, Union

import numpy as np

from . import _mstz

__all__ = ["Library", "Cell", "aqs", "run", "read_run", "AQS_COLUMNS", "__version__"]

__version__: str = _mstz.__version__
AQS_COLUMNS: tuple = tuple(_mstz.AQS_COLUMNS)

Path = Union[str, "PathLike[str]"]
Matrix = Any  # anything numpy reads as a 3×3 array


def _f(F: Optional[Matrix], what: str = "F") -> Optional[list]:
    """A deformation gradient as nine row-major floats (None stays None)."""
    if F is None:
        return None
    a = np.asarray(F, dtype=float)
    if a.shape != (3, 3):
        raise ValueError(f"{what}: expected a 3×3 matrix, found shape {a.shape}")
    return a.reshape(9).tolist()


class Library:
    """An RS-cell library file (``mstz library build`` or ``mstz library import``)."""

    def __init__(self, inner: "_mstz.Library"):
        self._inner = inner

    @staticmethod
    def load(path: Path) -> "Library":
        """Load a library file; its version and checksum are checked."""
        return Library(_mstz.Library.load(fspath(path)))

    def __len__(self) -> int:
        return len(self._inner)

    def cell(self, k: int) -> "Cell":
        """Cell ``k`` (negative counts from the end), with the library's potential."""
        n = len(self)
        if k < 0:
            k += n
        if not 0 <= k < n:
            raise IndexError(f"cell {k} of a library of {n} cells")
        return Cell(self._inner.cell(k))

    def __getitem__(self, k: int) -> "Cell":
        return self.cell(k)

    def __iter__(self):
        return (self.cell(k) for k in range(len(self)))

    @property
    def path(self) -> str:
        return str(self._inner.path)

    @property
    def info(self) -> Dict[str, Any]:
        """The library's settings (mixture, cutoff, quench protocol), provenance and cells."""
        return json.loads(self._inner.info_json())

    def __repr__(self) -> str:
        return f"Library({len(self)} cells, {self.path})"


class Cell:
    """One periodic cell of atoms with its Lennard-Jones potential.

    ``h`` holds the cell vectors as its columns; a deformation gradient F maps the cell and
    the atoms affinely (``h -> F·h``, ``r -> F·r``) from this cell as the reference.
    """

    def __init__(self, inner: "_mstz.Cell"):
        self._inner = inner

    @staticmethod
    def from_lammps(path: Path, mixture: Optional[str] = None, cutoff: Optional[str] = None) -> "Cell":
        """Read a LAMMPS data file (atomic style, at most two atom types).

        ``mixture``: ``kob-andersen`` (default), ``paper-literal`` or a TOML file of
        parameters; ``cutoff``: ``smooth`` (default), ``shifted`` or ``truncated``.
        """
        return Cell(_mstz.Cell.from_lammps(fspath(path), mixture, cutoff))

    @staticmethod
    def from_arrays(h: Matrix, types, positions, mixture: Optional[str] = None, cutoff: Optional[str] = None) -> "Cell":
        """A cell from its matrix (vectors as columns), 0-based types and positions (N × 3)."""
        types = np.asarray(types)
        if types.ndim != 1 or not np.all((types == 0) | (types == 1)):
            raise ValueError("types: expected a 1-d array of 0 (A) and 1 (B)")
        pos = np.asarray(positions, dtype=float)
        if pos.shape != (len(types), 3):
            raise ValueError(f"positions: expected shape ({len(types)}, 3), found {pos.shape}")
        return Cell(_mstz.Cell.from_arrays(_f(h, "h"), types.astype(int).tolist(), pos.reshape(-1).tolist(), mixture, cutoff))

    @staticmethod
    def from_ase(atoms, mixture: Optional[str] = None, cutoff: Optional[str] = None) -> "Cell":
        """A cell from an ``ase.Atoms`` (positions read as reduced lengths).

        Types come from ``atoms.arrays["mstz_type"]`` when present (as ``to_ase`` writes it),
        otherwise from the atomic numbers: the smaller is A, the larger B.
        """
        if "mstz_type" in atoms.arrays:
            types = np.asarray(atoms.arrays["mstz_type"], dtype=int)
        else:
            numbers = np.asarray(atoms.numbers)
            kinds = np.unique(numbers)
            if len(kinds) > 2:
                raise ValueError(f"a binary mixture has two kinds of atom, these atoms have {len(kinds)}")
            types = np.searchsorted(kinds, numbers)
        if not all(atoms.pbc):
            raise ValueError("the atoms must be periodic in all three directions (pbc)")
        return Cell.from_arrays(np.asarray(atoms.cell).T, types, atoms.positions, mixture, cutoff)

    def to_ase(self):
        """This cell as an ``ase.Atoms`` (periodic; A as H, B as He; types in
        ``arrays["mstz_type"]``). Needs ``ase``."""
        try:
            from ase import Atoms
        except ImportError as e:  # pragma: no cover - depends on the environment
            raise ImportError("Cell.to_ase needs ase: pip install ase") from e
        types = self.types
        atoms = Atoms(numbers=types + 1, positions=self.positions, cell=self.h.T, pbc=True)
        atoms.arrays["mstz_type"] = types.copy()
        return atoms

    def write_lammps(self, path: Path, title: Optional[str] = None) -> np.ndarray:
        """Write a LAMMPS data file (atomic style, types 1 and 2) in LAMMPS's restricted
        triclinic frame; returns that frame's rotation R (x_lammps = R·x)."""
        return self._inner.write_lammps(fspath(path), title)

    def __len__(self) -> int:
        return len(self._inner)

    def __repr__(self) -> str:
        return repr(self._inner)

    @property
    def positions(self) -> np.ndarray:
        """Cartesian positions, N × 3."""
        return self._inner.positions

    @property
    def types(self) -> np.ndarray:
        """0-based atom types (0 = A, 1 = B)."""
        return self._inner.types

    @property
    def h(self) -> np.ndarray:
        """The cell matrix, the cell vectors as its columns."""
        return self._inner.h

    @property
    def volume(self) -> float:
        return self._inner.volume

    @property
    def mixture(self) -> Dict[str, Any]:
        """The Lennard-Jones mixture's parameters (name, eps, sigma, fraction of B, cutoff)."""
        return json.loads(self._inner.mixture_json())

    @property
    def cutoff(self) -> str:
        """The cutoff treatment: smooth, shifted or truncated."""
        return self._inner.cutoff

    @property
    def origin(self) -> str:
        return self._inner.origin

    @property
    def library_id(self) -> Optional[int]:
        return self._inner.library_id

    def energy_stress(self, F: Optional[Matrix] = None) -> Dict[str, Any]:
        """Energy and stress of the cell mapped affinely by F (no relaxation).

        Returns ``energy_per_atom``, ``cauchy`` and ``pk1`` (first Piola–Kirchhoff, 3 × 3),
        ``max_force`` and ``forces`` (N × 3).
        """
        return self._inner.energy_stress(_f(F))

    def relax(self, F: Optional[Matrix] = None, minimiser: str = "newton", ftol: float = 1e-10, max_iterations: int = 20_000) -> Dict[str, Any]:
        """Map the cell by F and relax its atoms at fixed cell (the GIL is released).

        ``minimiser``: ``newton`` (default), ``lbfgs``, ``cg`` or ``fire``; ``ftol``: the
        largest atomic force at convergence. Returns what ``energy_stress`` does at the
        relaxed state, the relaxation's report (``evaluations``, ``iterations``, ``stop``,
        ``converged``, ``seconds``) and the relaxed ``cell``. An unconverged relaxation is a
        result (``converged`` False), not an error.
        """
        r = self._inner.relax(_f(F), minimiser, ftol, max_iterations)
        r["cell"] = Cell(r["cell"])
        return r

    def tangent(self, F: Optional[Matrix] = None, relax: bool = True, born: bool = False, minimiser: str = "newton", ftol: float = 1e-10, max_iterations: int = 20_000) -> np.ndarray:
        """The elastic tangent dP/dF, 3 × 3 × 3 × 3 (``[i, J, k, L] = dP_iJ / dF_kL``), of
        the cell mapped by F and relaxed (unless ``relax`` is False): the relaxed tangent,
        with the non-affine correction, or with ``born=True`` its affine part alone."""
        return self._inner.tangent(_f(F), relax, born, minimiser, ftol, max_iterations)


def aqs(cell: Cell, path: str = "shear-xz", max: float = 0.25, step: float = 1e-3, minimiser: str = "newton", ftol: float = 1e-10, max_iterations: int = 20_000, progress: Optional[Callable[[int, int, float], Any]] = None) -> Dict[str, np.ndarray]:
    """Athermal quasi-static deformation of one cell, as ``mstz aqs`` runs it.

    ``path``: ``shear-xz`` (F13 = γ), ``uniaxial-x`` (F11 = 1 + ε) or ``cyclic-xz``
    (0 → +max → −max → 0). Each state is mapped from the last and relaxed. Returns a dict of
    numpy columns: ``step, strain, energy_per_atom, sxx, syy, szz, syz, sxz, sxy`` (Cauchy,
    reduced units), ``force_evals``, ``plastic_event``, ``dissipation_per_atom`` (work along
    the step less the energy gained; NaN at the first state) and the criteria that marked
    the event, ``displacement_event``, ``dissipation_event`` and ``stress_drop_event``.
    ``progress(done, total, strain)`` is called after every step; an exception it raises (or
    Ctrl-C) stops the run.
    """
    return _mstz.aqs(cell._inner, path, max, step, minimiser, ftol, max_iterations, progress)



def _toml(value: Any) -> str:
    """A Python value as the TOML text of a scene value."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (int, float)):
        return repr(value)
    if isinstance(value, str):
        return json.dumps(value)
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_toml(v) for v in value) + "]"
    if isinstance(value, dict):
        return "{" + ", ".join(f"{k} = {_toml(v)}" for k, v in value.items()) + "}"
    raise TypeError(f"{value!r}: not a scene value (bool, number, string, list or dict)")


def run(
    scene: Path,
    set: Union[None, Dict[str, Any], "list[str]"] = None,
    out: Optional[Path] = None,
    threads: Optional[int] = None,
    progress: bool = False,
    overwrite: bool = False,
    resume: bool = False,
    fields: bool = True,
) -> Dict[str, Any]:
    """Run a scene file as ``mstz run`` does and return its folder's data (``read_run``).

    ``set`` overrides scene values, as ``--set``: a dict (``{"mesh.divisions": [2, 2, 2]}``)
    or ``KEY=VALUE`` strings. ``out`` is the run folder (default ``runs/<scene stem>``);
    ``threads`` the worker threads (default all cores); ``progress`` draws the progress bar on
    stderr; ``overwrite`` deletes an earlier run's outputs in ``out`` first; ``resume``
    continues the run in ``out`` from its checkpoint (``scene`` and ``set`` are then the
    checkpoint's). The GIL is released while the run goes on; Ctrl-C stops it at the end of its
    step with a checkpoint (resume it with ``resume=True``) and raises KeyboardInterrupt.
    A run that fails raises ValueError (or OSError for a file it cannot read or write) with
    mstz's message; its summary.json says where it stopped.
    """
    if set is None:
        sets = []
    elif isinstance(set, dict):
        sets = [f"{k}={_toml(v)}" for k, v in set.items()]
    else:
        sets = [str(s) for s in set]
    dir = _mstz.run(
        fspath(scene),
        sets,
        None if out is None else fspath(out),
        threads,
        progress,
        overwrite,
        resume,
    )
    return read_run(dir, fields=fields)

def read_run(dir: Path, fields: bool = True) -> Dict[str, Any]:
    """A run folder's data.

    - ``stress_strain``: ``stress_strain.csv`` as a dict of numpy columns;
    - ``summary``: ``summary.json`` as a dict (checked against the summary's schema);
    - ``final_stress``: ``final_stress.csv`` as columns, or None;
    - ``fields``: with ``fields=True``, the ParaView series read back: ``step``,
      ``time_s`` and ``nominal_strain`` per frame, the mesh (``points``, ``tets``) and
      ``cell_data`` / ``point_data`` arrays with the frame as their first axis (tensors as
      3 × 3); with ``fields=False`` only the frames' ``files``; None for a run without fields;
    - ``clusters``: the followed cells' snapshots of a run with ``[diagnostics]``, or None.
    """
    raw = _mstz.read_run(fspath(dir))
    frames = raw.pop("field_frames")
    out = {
        "dir": str(raw["dir"]),
        "stress_strain": raw["stress_strain"],
        "summary": json.loads(raw["summary_json"]),
        "final_stress": raw["final_stress"],
        "clusters": raw["clusters"],
        "fields": None,
    }
    if frames:
        series = {
            "step": np.array([f["step"] for f in frames], dtype=int),
            "time_s": np.array([f["time_s"] for f in frames]),
            "nominal_strain": np.array([np.nan if f["nominal_strain"] is None else f["nominal_strain"] for f in frames]),
            "files": [str(f["file"]) for f in frames],
        }
        if fields:
            series.update(_mstz.read_fields(series["files"]))
        out["fields"] = series
    return out
