"""Type stubs of the pbvr package (the public API; see docs/python.md)."""

import os
from typing import Any, Literal, Mapping, Optional, Sequence, Tuple, Union

import numpy as np
import numpy.typing as npt

__version__: str

PathLike = Union[str, "os.PathLike[str]"]

class Error(Exception):
    """Base of every exception pbvr raises."""

class IoError(Error):
    """A file could not be read or written."""

class ParseError(Error):
    """A mesh file (or arrays) is malformed: names the file, section and fault."""

class InvalidMeshError(Error):
    """Mesh content is invalid."""

class ArrayError(Error):
    """A numpy array has the wrong type, shape or layout."""

class FieldError(Error):
    """No field of that name in the mesh."""

class SceneError(Error):
    """A scene key is missing or has a bad value."""

class RefusedError(Error):
    """A request the renderer refuses (bad knob, absurd budget)."""

class BackendError(Error):
    """A backend failed or is not available."""

class InternalError(Error):
    """A bug in pbvr: please report it."""

class Mesh:
    """A validated tetrahedral mesh (from a file, numpy arrays, PyVista or meshio)."""

    def __init__(
        self,
        points: npt.NDArray[np.floating[Any]],
        tetrahedra: npt.NDArray[np.integer[Any]],
        point_data: Optional[Mapping[str, npt.NDArray[Any]]] = None,
        cell_data: Optional[Mapping[str, npt.NDArray[Any]]] = None,
    ) -> None:
        """points (n, 3) float32/float64, tetrahedra (m, 4) int32/int64, fields (n,) or (n, k)."""
    @staticmethod
    def from_image(
        array: npt.ArrayLike,
        spacing: Tuple[float, float, float] = (1.0, 1.0, 1.0),
        origin: Tuple[float, float, float] = (0.0, 0.0, 0.0),
        name: str = "values",
    ) -> "Mesh":
        """A regular grid's mesh from its 3-D point values array[i, j, k] (the cells of a .vti)."""
    @staticmethod
    def from_cells(
        points: npt.NDArray[np.floating[Any]],
        connectivity: npt.NDArray[np.integer[Any]],
        offsets: npt.NDArray[np.integer[Any]],
        types: npt.NDArray[np.uint8],
        point_data: Optional[Mapping[str, npt.NDArray[Any]]] = None,
        cell_data: Optional[Mapping[str, npt.NDArray[Any]]] = None,
    ) -> "Mesh":
        """VTK-style cells of any type (connectivity, offsets = cell ends, VTK type codes)."""
    @property
    def report(self) -> dict[str, Any]:
        """What the load did (format, cells_in, skipped_cells, inverted_fixed, degenerate_dropped, notes, ...)."""
    @property
    def n_points(self) -> int:
        """Number of points."""
    @property
    def n_tetrahedra(self) -> int:
        """Number of tetrahedra after splitting."""
    @property
    def n_cells_in(self) -> int:
        """Cells given, before splitting."""
    @property
    def volume(self) -> float:
        """Sum of the tetrahedra's volumes."""
    @property
    def bounds(self) -> Tuple[float, float, float, float, float, float]:
        """(xmin, xmax, ymin, ymax, zmin, zmax)."""
    @property
    def fields(self) -> list[dict[str, Any]]:
        """name, location ("point"/"cell"), components, min, max of each field."""
    @property
    def points(self) -> npt.NDArray[np.float32]:
        """(n, 3) float32 copy of the points."""
    @property
    def tetrahedra(self) -> npt.NDArray[np.int64]:
        """(m, 4) int64 copy of the tetrahedra (positively oriented)."""
    def field(self, name: str) -> npt.NDArray[np.float32]:
        """Values of a field (or a derived NAME_magnitude / NAME_k) as float32."""
    def to_pyvista(self) -> Any:
        """A pyvista.UnstructuredGrid of the tetrahedra with the fields."""

class Image:
    """A rendered picture."""

    def __init__(self, array: npt.NDArray[np.uint8]) -> None:
        """A picture of a (height, width, 3) uint8 array, row 0 at the top; stats empty."""

    @property
    def array(self) -> npt.NDArray[np.uint8]:
        """(height, width, 3) uint8, row 0 at the top."""
    @property
    def pixels(self) -> npt.NDArray[np.float32]:
        """(height, width, 3) float32 linear RGB before rounding."""
    @property
    def width(self) -> int:
        """Width in pixels."""
    @property
    def height(self) -> int:
        """Height in pixels."""
    @property
    def stats(self) -> dict[str, Any]:
        """The render statistics (the keys of `pbvr render --json`, plus method)."""
    def save(self, path: PathLike) -> None:
        """Writes an 8-bit RGB PNG."""
    def _repr_png_(self) -> bytes:
        """PNG bytes for Jupyter."""

class Scene:
    """A scene file in memory; blocks as attributes (dicts), each set checked by the parser."""

    field: str
    mesh: Optional[str]
    camera: dict[str, Any]
    image: dict[str, Any]
    transfer_function: dict[str, Any]
    pbvr: dict[str, Any]
    derived_fields: dict[str, str]
    color_field: Optional[str]
    opacity_field: Optional[str]
    shading: dict[str, Any]
    @staticmethod
    def load(path: PathLike) -> "Scene":
        """Reads a scene file."""
    @staticmethod
    def parse(text: str, base: PathLike = ".") -> "Scene":
        """A scene from JSON text; a relative mesh path is joined to base."""
    @staticmethod
    def for_mesh(mesh: Mesh, partial: str = "{}") -> "Scene":
        """Completes a partial scene (JSON text) with the mesh's defaults."""
    def to_json(self) -> str:
        """The whole scene as JSON text."""
    def save(self, path: PathLike) -> None:
        """Writes the scene file."""

MeshLike = Union[Mesh, Any]

def read(path: PathLike) -> Mesh:
    """Loads any mesh file the CLI reads (.vtu, .pvtu, .pvd, .vtk, .msh)."""

def render(
    mesh: MeshLike,
    field: Optional[str] = None,
    camera: Optional[Mapping[str, Any]] = None,
    transfer_function: Optional[Mapping[str, Any]] = None,
    size: Optional[Tuple[int, int]] = None,
    mode: Optional[Literal["paper", "physical"]] = None,
    subpixel_level: Optional[int] = None,
    ensembles: Optional[int] = None,
    seed: Optional[int] = None,
    method: Literal["particles", "raycast"] = "particles",
    backend: Literal["auto", "cpu", "gpu"] = "auto",
    *,
    particles: Optional[int] = None,
    layers: Optional[int] = None,
    depth_enhancement: Optional[bool] = None,
    threads: Optional[int] = None,
    color_field: Optional[str] = None,
    opacity_field: Optional[str] = None,
    derived_fields: Optional[Mapping[str, str]] = None,
    shading: Union[bool, Mapping[str, Any], None] = None,
) -> Image:
    """Renders a mesh; defaults for everything not given."""

def render_scene(
    scene: Union[PathLike, Scene],
    *,
    mesh: Optional[MeshLike] = None,
    method: Literal["particles", "raycast"] = "particles",
    backend: Literal["auto", "cpu", "gpu"] = "auto",
    threads: Optional[int] = None,
    mode: Optional[Literal["paper", "physical"]] = None,
    particles: Optional[int] = None,
    subpixel_level: Optional[int] = None,
    ensembles: Optional[int] = None,
    seed: Optional[int] = None,
    layers: Optional[int] = None,
    size: Optional[Tuple[int, int]] = None,
    depth_enhancement: Optional[bool] = None,
    shade: Optional[bool] = None,
) -> Image:
    """Renders a scene with pbvr render's overrides: the CLI's pixels."""

def render_series(
    scene: Union[PathLike, Scene],
    output: PathLike,
    *,
    time: Union[str, int] = "all",
    range: Literal["first", "all"] = "first",
    threads: Optional[int] = None,
    mode: Optional[Literal["paper", "physical"]] = None,
    particles: Optional[int] = None,
    subpixel_level: Optional[int] = None,
    ensembles: Optional[int] = None,
    seed: Optional[int] = None,
    layers: Optional[int] = None,
    size: Optional[Tuple[int, int]] = None,
    depth_enhancement: Optional[bool] = None,
) -> list[str]:
    """Renders a .pvd series' steps (pbvr render SERIES --time --range -o PATTERN); the paths written."""

def movie(
    scene: Union[PathLike, Scene],
    output: PathLike,
    *,
    orbit: Optional[float] = None,
    frames: Optional[int] = None,
    fps: float = 12.0,
    range: Literal["first", "all"] = "first",
    threads: Optional[int] = None,
    mode: Optional[Literal["paper", "physical"]] = None,
    particles: Optional[int] = None,
    subpixel_level: Optional[int] = None,
    ensembles: Optional[int] = None,
    seed: Optional[int] = None,
    layers: Optional[int] = None,
    size: Optional[Tuple[int, int]] = None,
    depth_enhancement: Optional[bool] = None,
) -> dict[str, Any]:
    """Writes a movie (GIF, MP4 through ffmpeg, or a folder of PNGs), as pbvr movie; its report."""

def compare(
    a: Union[PathLike, Image, npt.NDArray[np.uint8]], b: Union[PathLike, Image, npt.NDArray[np.uint8]]
) -> dict[str, Any]:
    """The metrics of `pbvr compare --json` (psnr inf for identical images)."""

def from_pyvista(grid: Any) -> Mesh:
    """A Mesh from any PyVista dataset (mixed cells split as the readers do)."""

def to_pyvista(mesh: Mesh) -> Any:
    """A pyvista.UnstructuredGrid of the mesh's tetrahedra with its fields."""

def from_meshio(m: Any) -> Mesh:
    """A Mesh from a meshio.Mesh (all cell blocks, point and cell data)."""

def default_threads() -> int:
    """Worker threads used when threads is not given."""

class Viewer:
    """The notebook widget `show` returns (an anywidget.AnyWidget)."""

    status: dict[str, Any]
    height: int
    bytes_sent: int
    @property
    def mesh(self) -> Mesh:
        """The mesh shown."""
    @property
    def scene(self) -> Scene:
        """The scene shown (camera and transfer function as the user left them)."""
    @scene.setter
    def scene(self, value: Union[Scene, PathLike]) -> None: ...
    def picture(self) -> Image:
        """The latest picture the view showed at rest."""

def show(
    obj: Any,
    scene: Optional[Union[Scene, PathLike]] = None,
    backend: str = "auto",
    *,
    height: int = 600,
    budget_ms: Optional[float] = None,
    **overrides: Any,
) -> Viewer:
    """The interactive viewer in a notebook's output cell, drawn by the browser."""
