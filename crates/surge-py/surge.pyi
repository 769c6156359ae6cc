"""Surge, a PIC/FLIP liquid simulator, from Python (README.md, "Python").

A `Simulation` runs a `Scene` on the CPU or GPU backend; `Simulation.bake` writes exactly what
`surge run` writes (PLY frames, stats.jsonl, meshes, checkpoints), byte for byte on the same
backend. The GIL is released while simulating, and Ctrl-C stops a bake between substeps (CPU
backend) or frames (GPU backend).
"""

from os import PathLike
from typing import Any, Literal, Optional, Union

import numpy as np
import numpy.typing as npt

__version__: str

_Path = Union[str, PathLike[str]]
_Vectors = npt.NDArray[np.float32]

class SceneError(ValueError):
    """A scene that cannot be used: every problem, one a line, as `surge check` prints them
    (`FILE:LINE:COL: key: message`)."""

class Scene:
    """A validated scene (README.md, "Scene file")."""

    @staticmethod
    def load(path: _Path) -> Scene:
        """Reads and validates a scene file; raises `SceneError` with every problem found."""
    @staticmethod
    def from_toml(text: str) -> Scene:
        """Parses and validates scene text (TOML); messages name it `<scene>`. Raises
        `SceneError`."""
    @staticmethod
    def dam_break() -> Scene:
        """The built-in dam break (what `surge run` runs without a scene file)."""
    @property
    def frames(self) -> int:
        """Frames after frame 0 (`time.frames`)."""
    @property
    def fps(self) -> float:
        """Frames per simulated second (`time.fps`)."""
    @property
    def cells(self) -> tuple[int, int, int]:
        """Grid cells along x, y and z."""
    @property
    def density(self) -> float:
        """Fluid density, kg/m³ (`physics.density`)."""
    @property
    def size(self) -> tuple[float, float, float]:
        """Extent of the domain from the origin, metres (`domain.size`)."""
    @property
    def cell_size(self) -> float:
        """Edge of the cubic cells, metres (`domain.cell_size`)."""
    @property
    def particles_per_cell(self) -> int:
        """Particles seeded in every liquid cell (`solver.particles_per_cell`)."""
    @property
    def particle_mass(self) -> float:
        """The mass each particle carries, kg: density × cell volume / particles per cell."""

class Simulation:
    """A running simulation on the CPU or GPU backend."""

    def __init__(
        self,
        scene: Scene,
        backend: Literal["auto", "cpu", "gpu"] = "auto",
        threads: Optional[int] = None,
    ) -> None:
        """Starts `scene` on `backend` (as `surge run --backend`; any other name raises
        `ValueError`); `threads` sizes the CPU backend's worker pool (default: one per core)."""
    @property
    def scene(self) -> Scene:
        """The scene this simulation runs."""
    @property
    def backend(self) -> Literal["cpu", "gpu"]:
        """The backend that runs (what `"auto"` chose)."""
    @property
    def frame(self) -> int:
        """The last frame simulated (0 before the first `advance_frame`)."""
    @property
    def time(self) -> float:
        """Simulated time, seconds."""
    @property
    def particle_count(self) -> int:
        """Particles now."""
    @property
    def positions(self) -> _Vectors:
        """Particle positions, metres: a new float32 array of shape (N, 3)."""
    @property
    def velocities(self) -> _Vectors:
        """Particle velocities, m/s: a new float32 array of shape (N, 3)."""
    def advance_frame(self) -> dict[str, Any]:
        """Simulates one frame; returns its statistics as the dict of its stats.jsonl row (same
        keys, same order)."""
    def set_obstacle_pose(
        self,
        index: int,
        position: tuple[float, float, float],
        rotation: tuple[float, float, float] = (0.0, 0.0, 0.0),
    ) -> None:
        """Moves obstacle `index` (scene order) from where it is now to `position` (metres, its
        local origin) and `rotation` (Euler angles about x, y, z, degrees) over the next frame,
        and keeps it there. The solid pushes the liquid with the velocity of that motion, as
        keyframes do. Raises `IndexError` for an obstacle the scene does not have and
        `ValueError` for a non-finite pose."""
    def add_particles(
        self,
        positions: npt.ArrayLike,
        velocities: Optional[npt.ArrayLike] = None,
    ) -> None:
        """Adds particles between frames: `positions` (metres) and `velocities` (m/s, default
        zero), arrays of shape (N, 3) converted to `float32`, clamped into the domain and appended
        after the others; the next frame moves and counts them. Raises `ValueError` for a wrong
        shape, a non-finite value, or a total beyond the scene's declared
        `solver.max_particles`."""
    def step(self, dt: float) -> dict[str, Any]:
        """One substep of `dt` seconds outside the frame clock, on either backend: the time
        advances by `dt`, the frame index does not, and the next `advance_frame` runs to the end
        of the frame. Returns the substep's figures (`dt`, `pressure_iterations`,
        `pressure_residual`, `max_divergence`, …; `divergence_before` is `None` on the GPU).
        Raises `ValueError` for a `dt` that is not a positive number."""
    def bake(
        self,
        out: _Path,
        frames: Optional[int] = None,
        mesh: bool = False,
        checkpoint_every: Optional[int] = None,
        progress: bool = True,
    ) -> dict[str, Any]:
        """Bakes into `out` what `surge run` writes: frame 0 (when nothing was simulated yet),
        then every frame up to `frames` (default: the scene's `time.frames`, as `--frames`),
        stats.jsonl, a surface mesh per frame with `mesh=True` (`--mesh`) and a checkpoint every
        `checkpoint_every` frames (the newest 2 kept). Ctrl-C raises `KeyboardInterrupt` between
        substeps on the CPU backend (the frame in progress is not written; the simulation stays
        at the substep reached, and `advance_frame` finishes that frame) and between frames on
        the GPU backend, the frames written so far intact. Returns `{"substeps": int, "simulating_s":
        float}`."""

def read_frame(path: _Path) -> tuple[_Vectors, _Vectors]:
    """Reads a PLY frame: `(positions, velocities)`, float32 arrays of shape (N, 3)
    (velocities are zeros for a file without them)."""

def read_stats(dir: _Path) -> list[dict[str, Any]]:
    """Reads stats.jsonl of an output directory: one dict per frame, in file order."""
