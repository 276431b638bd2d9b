"""Type stubs of the extension module (the Rust library through PyO3)."""

from os import PathLike
from pathlib import Path
from typing import Any, Literal, Optional, Sequence, Tuple, Union, overload

import numpy as np
import numpy.typing as npt

_Path = Union[str, "PathLike[str]"]

class MarkerskinError(Exception):
    """Bad input (naming the file and field) or a GPU fault, with the CLI's one-line message."""

    input: Optional[str]
    """The stage or input that refused an invalid input (`bind`, `retarget`, ...); else None."""
    field: Optional[str]
    """The field at fault (`k`, `rest_frame`, `markers[Mouth_Up]`); None where there is none."""

class Take:
    """Labelled marker trajectories in metres, NaN where a marker is missing."""
    @property
    def positions(self) -> npt.NDArray[np.float64]:
        """float64 [frames, markers, 3], metres, NaN missing."""
    @property
    def labels(self) -> list[str]: ...
    @property
    def rate_hz(self) -> float: ...
    @property
    def frames(self) -> int: ...
    def save(self, path: _Path) -> None:
        """Writes .c3d or .trc (by extension), atomically."""

class HeadTrack:
    """The rigid head motion per frame: p_f = R p_ref + t, metres."""
    @property
    def rotations(self) -> npt.NDArray[np.float64]:
        """Quaternions (x, y, z, w), [frames, 4], NaN where no pose was found."""
    @property
    def translations(self) -> npt.NDArray[np.float64]:
        """[frames, 3] metres, NaN where no pose was found."""
    @property
    def reference_frame(self) -> int: ...
    def save(self, path: _Path) -> None: ...
    @staticmethod
    def load(path: _Path) -> "HeadTrack": ...

class Mesh:
    """A triangle mesh in the file's vertex order, world space."""
    @property
    def positions(self) -> npt.NDArray[np.float32]: ...
    @property
    def triangles(self) -> npt.NDArray[np.uint32]: ...
    @property
    def vertex_count(self) -> int: ...
    @property
    def morph_targets(self) -> list[str]: ...

class Retarget:
    """The take's markers placed on a mesh (RETARGET.json)."""
    @property
    def markers(self) -> list[str]: ...
    @property
    def rest_frame(self) -> int: ...
    def save(self, path: _Path) -> None: ...
    @staticmethod
    def load(path: _Path) -> "Retarget": ...

class Binding:
    """The mesh bound to the retargeted markers (BINDING.bin)."""
    @property
    def method(self) -> str: ...
    @property
    def marker_names(self) -> list[str]: ...
    def save(self, path: _Path) -> None: ...
    @staticmethod
    def load(path: _Path) -> "Binding": ...

class Engine:
    """Deforms a mesh by its binding: the GPU (WGSL compute) or the CPU reference path."""
    def __init__(
        self,
        mesh: Mesh,
        binding: Binding,
        retarget: Retarget,
        gpu: bool = True,
        markerset: Optional[str] = None,
    ) -> None:
        """`markerset`: the set the retarget was made with, where it was read from a file (the
        retarget records only its name). One engine may be called from several threads: the
        calls wait their turn."""
        ...
    @property
    def gpu(self) -> bool: ...
    @overload
    def deform(
        self,
        take: Take,
        frames: Optional[Sequence[int]] = None,
        head_track: Optional[HeadTrack] = None,
        amplify: float = 1.0,
        head_motion: bool = True,
        normals: Literal[False] = False,
    ) -> npt.NDArray[np.float32]:
        """Positions, float32 [frames, vertices, 3]."""
    @overload
    def deform(
        self,
        take: Take,
        frames: Optional[Sequence[int]] = None,
        head_track: Optional[HeadTrack] = None,
        amplify: float = 1.0,
        head_motion: bool = True,
        *,
        normals: Literal[True],
    ) -> Tuple[npt.NDArray[np.float32], npt.NDArray[np.float32]]:
        """(positions, normals), both float32 [frames, vertices, 3]."""
    def _rust_seconds(
        self, take: Take, head_track: Optional[HeadTrack] = None, amplify: float = 1.0, head_motion: bool = True
    ) -> float:
        """Seconds the Rust work of `deform` takes alone (for measuring the binding's cost)."""

def read_take(path: _Path) -> Take: ...
def clean(
    take: Take, markerset: str = "animface41", reference: Optional[Take] = None
) -> Tuple[Take, Optional[HeadTrack], dict[str, Any]]: ...
def load_mesh(path: _Path, node: Optional[str] = None) -> Mesh: ...
def retarget(
    take: Take,
    mesh: Mesh,
    correspondence: _Path,
    markerset: Optional[str] = None,
    kernel: Optional[str] = None,
    mode: Optional[str] = None,
    scaling: Optional[str] = None,
) -> Retarget: ...
def bind(
    mesh: Mesh, retarget: Retarget, method: str = "biharmonic", k: int = 8, markerset: Optional[str] = None
) -> Binding: ...
def prepare(
    mesh: Mesh,
    take: Take,
    correspondence: _Path,
    markerset: Optional[str] = None,
    method: str = "biharmonic",
    split_head_motion: bool = True,
) -> Tuple[Take, HeadTrack, Retarget, Binding]:
    """The chain as `markerskin animate` runs it: head motion split off, retarget, bind."""
def render_experiment(
    spec_path: _Path, out_dir: _Path, shard: Optional[str] = None, gpu: bool = True
) -> list[str]: ...
def asset(relative: str) -> Path:
    """A file of the embedded default data, e.g. asset("assets/LeePerrySmith.glb")."""
