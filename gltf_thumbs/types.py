"""Plain data passed between the pipeline stages.

Every stage takes and returns these frozen dataclasses of NumPy arrays, so a
stage can be run, tested and saved alone (lesson 2 of ENGINEERING.md).
Shapes and frames are part of each field's documentation.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass(frozen=True)
class Mesh:
    """One triangle mesh, in the source model's own frame and units.

    vertices : (n, 3) float64
    faces    : (m, 3) int64, indices into ``vertices``
    source   : path the mesh was read from ("" when generated)
    notes    : what loading changed to make it usable (a flat model thickened,
               a huge one simplified), one sentence each, for ``inspect``
    face_colors : (m, 3) float32 linear RGB per face from the source's
               materials, textures or vertex colours; None: it has none
    """

    vertices: np.ndarray
    faces: np.ndarray
    source: str = ""
    notes: tuple[str, ...] = ()
    face_colors: np.ndarray | None = None

    @property
    def bounds(self) -> np.ndarray:
        """(2, 3) float64: min and max corner."""
        return np.stack([self.vertices.min(axis=0), self.vertices.max(axis=0)])

    @property
    def diagonal(self) -> float:
        """Length of the bounding-box diagonal, in source units."""
        b = self.bounds
        return float(np.linalg.norm(b[1] - b[0]))


@dataclass(frozen=True)
class Decomposition:
    """Main body and protruding parts.

    face_labels : (m,) int32, part index per face of the input mesh.
                  Part 0 is the main body; parts 1.. are ordered by
                  decreasing surface area. Every label in 0..n_parts-1 occurs.
    info        : free-form method facts for reports (method name, timings)
    """

    face_labels: np.ndarray
    n_parts: int
    info: dict = field(default_factory=dict)


@dataclass(frozen=True)
class Part:
    """Measurements of one part: its PCA frame and slices.

    Frame: a point p_pca in the part's PCA frame maps to the source frame as
    ``p_src = rotation @ p_pca + translation``. Axis 0 of the PCA frame is the
    first principal axis (the slicing axis).

    rotation     : (3, 3) float64, columns are the principal axes (det = +1)
    translation  : (3,) float64, source-frame centre of the part
    x0, dx       : slice k spans x in [x0 + k*dx, x0 + (k+1)*dx] (PCA frame)
    centers      : (k, 2) float64, skeleton point (y, z) per slice, PCA frame
    radii        : (k, 2) float64, body measurements (RW along y, RH along z)
    filled       : (k,) bool, False where a slice held too few samples and its
                   values were interpolated from its neighbours
    area         : surface area of the part's faces, source units squared
    n_samples    : surface samples drawn for this part
    exponents    : (k,) float64 or None, per slice the exponent n of the
                   cross-section |y/RW|^n + |z/RH|^n = 1 (a superellipse:
                   2 = an ellipse, large = a rectangle); None = 2 everywhere
    """

    rotation: np.ndarray
    translation: np.ndarray
    x0: float
    dx: float
    centers: np.ndarray
    radii: np.ndarray
    filled: np.ndarray
    area: float
    n_samples: int
    exponents: np.ndarray | None = None

    @property
    def n_slices(self) -> int:
        return int(self.centers.shape[0])

    @property
    def length(self) -> float:
        return self.dx * self.n_slices

    def slice_x(self) -> np.ndarray:
        """(k,) float64: x of each slice's centre, PCA frame."""
        return self.x0 + (np.arange(self.n_slices) + 0.5) * self.dx


@dataclass(frozen=True)
class PartsDescriptor:
    """The parts descriptor: everything needed to build any LOD.

    parts   : list of Part, part 0 is the main body
    bounds  : (2, 3) float64, source model bounding box
    samples : per part (s, 3) float64 surface samples in the source frame;
              kept in memory for measurement, not written to the glb
    seed    : seed of the surface sampling
    colors  : (n_parts, 3) float32 linear RGB, each part's source colour
              averaged by area (stages/colors.py); None: the source has none
    """

    parts: tuple[Part, ...]
    bounds: np.ndarray
    seed: int
    samples: tuple[np.ndarray, ...] = ()
    colors: np.ndarray | None = None

    @property
    def diagonal(self) -> float:
        return float(np.linalg.norm(self.bounds[1] - self.bounds[0]))


@dataclass(frozen=True)
class DCylinder:
    """One deformable elliptic cylinder: slices first..last of one part."""

    part: int
    first: int
    last: int  # inclusive
    error: float  # E = w1*psi1 + w2*psi2 + w3*psi3 of this d-cylinder


@dataclass(frozen=True)
class Thumbnail:
    """The thumbnail descriptor of one LOD.

    budget        : the d-cylinders asked for; a LOD holds more (one per
                    significant part) when those parts outnumber it, unless
                    built with ``ApproximateOptions.strict_budget``
    cylinders     : d-cylinders, ordered by part, then by first slice
    parts_kept    : indices of the parts this LOD shows
    parts_dropped : indices of parts left out (strict budget smaller than the
                    number of parts, or parts below the significance rule)
    error         : sum of the d-cylinders' errors
    """

    budget: int
    cylinders: tuple[DCylinder, ...]
    parts_kept: tuple[int, ...]
    parts_dropped: tuple[int, ...]
    error: float

    @property
    def name(self) -> str:
        return f"lod{self.budget}"


@dataclass(frozen=True)
class PartGeometry:
    """Baked triangles of one part, shared by every LOD that shows it.

    The rings of all LODs are cut at slice boundaries of the same part, so
    one vertex set holds the rings of every LOD and each LOD only has its own
    index list (coarse LODs skip the rings they do not use).

    positions : (v, 3) float32, source frame and units
    normals   : (v, 3) float32, unit length
    indices   : budget -> (s,) uint32 triangle strip (glTF mode 5) of that LOD;
                ``geometry.strip_to_triangles`` turns it into (t, 3) triangles
    nseg      : segments around this part's rings
    """

    part: int
    positions: np.ndarray
    normals: np.ndarray
    indices: dict[int, np.ndarray]
    nseg: int = 12


@dataclass(frozen=True)
class Geometry:
    """Baked triangles of every LOD of one model."""

    thumbnails: tuple[Thumbnail, ...]
    parts: tuple[PartGeometry, ...]  # parts shown by at least one LOD
    nseg: int  # the most segments around; see PartGeometry.nseg

    def lod(self, budget: int) -> list[tuple[int, np.ndarray, np.ndarray, np.ndarray]]:
        """(part, positions, normals, strip) of each part shown at ``budget``."""
        return [
            (g.part, g.positions, g.normals, g.indices[budget])
            for g in self.parts
            if budget in g.indices
        ]
