"""Stage 5, d-cylinder geometry: baked triangles for every LOD.

Public entry point: ``build_geometry(descriptor, thumbnails, options) -> Geometry``.

Each part is one closed tube: its d-cylinders are elliptic frustums between
rings of ``segments_for`` vertices (at most ``nseg``), consecutive
d-cylinders share their ring, and each end is capped by the end ring's own
polygon (no vertex of its own). A ring sits at its slice's centre, the
part's end rings at its extent, so limbs reach their tips. Ring values
(``rings="fit"``) make the continuous piecewise-linear tube through the
LOD's rings that fits every slice of the part in least squares
(``fit_rings``); ``rings="ends"`` (the paper) takes the end slices' own
measurements, and then one vertex set per part serves every LOD. Fitted
rings differ per LOD; a ring identical in two LODs is stored once. A part
with superellipse exponents gets superellipse rings with a vertex at each
corner, and caps of their own with flat normals (``_superellipse_rings``,
``_with_caps``). Strips
(glTF mode 5) index the tube; positions and normals are baked in the source
frame and units, so the glb needs no node transforms.

Measurements and rejected variants: docs/decisions/geometry.md.
"""

from __future__ import annotations

import numpy as np
from scipy.special import gamma

from ..gltf.container import strip_to_triangles  # noqa: F401 (re-exported: the strips' reader)
from ..gltf.tube import fit_rings, ring_x
from ..gltf.tube import tube_strip as _strip
from ..options import GeometryOptions
from ..types import Geometry, Part, PartGeometry, PartsDescriptor, Thumbnail


def build_geometry(
    descriptor: PartsDescriptor,
    thumbnails: list[Thumbnail] | tuple[Thumbnail, ...],
    options: GeometryOptions = GeometryOptions(),
) -> Geometry:
    """Triangles of every part for every LOD in ``thumbnails``."""
    nseg = int(options.nseg)
    if nseg < 3:
        raise ValueError("nseg must be at least 3")
    used = sorted({p for t in thumbnails for p in t.parts_kept})
    diag = max(descriptor.diagonal, 1e-300)
    parts = []
    for p in used:
        part = descriptor.parts[p]
        n_around = segments_for(part, diag, options)
        if options.rings == "ends":
            positions, normals, indices = _shared_rings(part, thumbnails, p, n_around)
        else:
            positions, normals, indices = _fitted_rings(
                part, thumbnails, p, n_around, options.area_rings
            )
        parts.append(
            PartGeometry(
                part=p,
                positions=positions.astype(np.float32),
                normals=normals.astype(np.float32),
                indices=indices,
                nseg=n_around,
            )
        )
    return Geometry(thumbnails=tuple(thumbnails), parts=tuple(parts), nseg=nseg)


def _shared_rings(part: Part, thumbnails, p: int, n_around: int):
    """Rings at the measured slices: one vertex set shared by every LOD."""
    cuts = sorted(
        {s for t in thumbnails for c in t.cylinders if c.part == p for s in (c.first, c.last)}
    )
    positions, normals, caps = _with_caps(part, *_rings(part, np.array(cuts), n_around), n_around)
    ring_of = {s: i for i, s in enumerate(cuts)}
    indices = {}
    for t in thumbnails:
        cyl = [c for c in t.cylinders if c.part == p]
        if cyl:
            spans = [(ring_of[c.first], ring_of[c.last]) for c in cyl]
            indices[t.budget] = _strip(spans, len(cuts), n_around, caps)
    return positions, normals, indices


def _fitted_rings(part: Part, thumbnails, p: int, n_around: int, area_rings: bool = False):
    """Rings fitted to every slice of the part, per LOD; identical rings shared."""
    pos_list, nrm_list, indices = [], [], {}
    ring_index: dict[bytes, int] = {}
    n_rings = 0
    for t in thumbnails:
        cyl = [c for c in t.cylinders if c.part == p]
        if not cyl:
            continue
        cuts = np.array(sorted({s for c in cyl for s in (c.first, c.last)}))
        values = fit_rings(part, cuts)
        pos, nrm, caps = _with_caps(
            part, *_rings(part, cuts, n_around, values, area_rings), n_around
        )
        local = []
        for i in range(len(pos) // n_around):
            key = (
                pos[i * n_around : (i + 1) * n_around].tobytes()
                + nrm[i * n_around : (i + 1) * n_around].tobytes()
            )
            if key not in ring_index:
                ring_index[key] = n_rings
                pos_list.append(pos[i * n_around : (i + 1) * n_around])
                nrm_list.append(nrm[i * n_around : (i + 1) * n_around])
                n_rings += 1
            local.append(ring_index[key])
        ring_of = {int(s): i for i, s in enumerate(cuts)}
        spans = [(ring_of[c.first], ring_of[c.last]) for c in cyl]
        strip = _strip(spans, len(cuts), n_around, caps).astype(np.int64)
        ring, seg = np.divmod(strip, n_around)
        indices[t.budget] = (np.asarray(local)[ring] * n_around + seg).astype(np.uint32)
    return np.concatenate(pos_list), np.concatenate(nrm_list), indices


def segments_for(part: Part, diag: float, options: GeometryOptions = GeometryOptions()) -> int:
    """Segments around a part: the fewest whose facets stay under ``options.sagitta_px``.

    The sagitta of a chord over 2*pi/n of a circle of radius r is
    r * (1 - cos(pi/n)); measured in pixels of a ``reference_px`` render in
    which the model's diagonal spans the image. ``options.nseg`` is the most.
    """
    r = float(np.max(part.radii))  # the widest slice decides
    r_px = r / diag * options.reference_px
    if r_px <= options.sagitta_px:
        return options.min_nseg
    n = int(np.ceil(np.pi / np.arccos(1 - options.sagitta_px / r_px)))
    n = int(np.clip(n, options.min_nseg, options.nseg))
    if part.exponents is not None:  # a multiple of 4: a vertex at each corner (see _rings)
        n = max(4, min(-(-n // 4) * 4, options.nseg // 4 * 4))
    return n


def _rings(
    part: Part, cuts: np.ndarray, nseg: int, values=None, area_rings: bool = False
) -> tuple[np.ndarray, np.ndarray]:
    """Vertices of the rings at slices ``cuts``, source frame.

    ``values`` (centres, radii, their slopes) from ``fit_rings``; None takes
    the slices' own measurements. Layout: ring i, segment s at ``i * nseg + s``.
    """
    n = part.n_slices
    x = ring_x(part, cuts)
    if values is not None:
        c, r, dc, dr = values[:4]
        if area_rings and part.exponents is None:
            # the n-gon through the ring's vertices has the ellipse's area
            # (an inscribed 12-gon is 4.5% smaller, a 6-gon 17%)
            grow = np.sqrt((2 * np.pi / nseg) / np.sin(2 * np.pi / nseg))
            r, dr = r * grow, dr * grow
    else:
        # derivatives along axis 0 of the smooth surface through all slices
        if n > 1:
            dc = np.gradient(part.centers, part.dx, axis=0)[cuts]
            dr = np.gradient(part.radii, part.dx, axis=0)[cuts]
        else:
            dc = dr = np.zeros((len(cuts), 2))
        c = part.centers[cuts]
        r = part.radii[cuts]
    if part.exponents is not None:
        e = values[4] if values is not None and len(values) > 4 else part.exponents[cuts]
        return _superellipse_rings(
            part, x, e, nseg, c, r, dc, dr, values is not None and area_rings
        )
    theta = 2 * np.pi * np.arange(nseg) / nseg
    cos, sin = np.cos(theta)[None, :], np.sin(theta)[None, :]
    k = len(cuts)
    pos = np.empty((k, nseg, 3))
    pos[..., 0] = x[:, None]
    pos[..., 1] = c[:, :1] + r[:, :1] * cos
    pos[..., 2] = c[:, 1:] + r[:, 1:] * sin
    d_theta = np.stack([np.zeros((k, nseg)), -r[:, :1] * sin, r[:, 1:] * cos], -1)
    d_x = np.stack(
        [np.ones((k, nseg)), dc[:, :1] + dr[:, :1] * cos, dc[:, 1:] + dr[:, 1:] * sin], -1
    )
    nrm = np.cross(d_theta, d_x)
    pos = pos.reshape(-1, 3)
    nrm = nrm.reshape(-1, 3)

    nrm /= np.maximum(np.linalg.norm(nrm, axis=1, keepdims=True), 1e-300)
    return pos @ part.rotation.T + part.translation, nrm @ part.rotation.T


def _superellipse_rings(part: Part, x, exponents, nseg: int, c, r, dc, dr, area_rings: bool):
    """``_rings`` for a part with exponents: each ring the superellipse of its ``exponents`` n.

    Vertex s of a ring sits at angle t = 2 pi (s + nseg / 8) / nseg, so with
    nseg a multiple of 4 the four corners (t = 45 degrees + k 90) are vertices:
    (y, z) = c + r * (sgn(cos t)|cos t|^(2/n), sgn(sin t)|sin t|^(2/n)). Normals
    from the implicit form's gradient and the tube's slope along x, as for
    ellipses (n = 2 gives the same vertices, turned by 45 degrees).
    """
    e = np.asarray(exponents, dtype=np.float64)[:, None]  # (k, 1)
    t = 2 * np.pi * (np.arange(nseg) + nseg / 8) / nseg
    cos, sin = np.cos(t)[None, :], np.sin(t)[None, :]
    cp = np.sign(cos) * np.abs(cos) ** (2 / e)  # (k, nseg)
    sp = np.sign(sin) * np.abs(sin) ** (2 / e)
    if area_rings:  # the polygon through the ring's vertices has the superellipse's area
        poly = 0.5 * np.abs((cp * np.roll(sp, -1, 1) - np.roll(cp, -1, 1) * sp).sum(axis=1))
        exact = 4 * gamma(1 + 1 / e[:, 0]) ** 2 / gamma(1 + 2 / e[:, 0])
        grow = np.sqrt(exact / np.maximum(poly, 1e-300))[:, None]
        r, dr = r * grow, dr * grow
    k = len(x)
    pos = np.empty((k, nseg, 3))
    pos[..., 0] = x[:, None]
    pos[..., 1] = c[:, :1] + r[:, :1] * cp
    pos[..., 2] = c[:, 1:] + r[:, 1:] * sp
    ny = r[:, 1:] * np.sign(cos) * np.abs(cos) ** (2 - 2 / e)  # in-plane normal, unnormalised
    nz = r[:, :1] * np.sign(sin) * np.abs(sin) ** (2 - 2 / e)
    d_theta = np.stack([np.zeros((k, nseg)), -nz, ny], -1)
    d_x = np.stack([np.ones((k, nseg)), dc[:, :1] + dr[:, :1] * cp, dc[:, 1:] + dr[:, 1:] * sp], -1)
    nrm = np.cross(d_theta, d_x).reshape(-1, 3)
    nrm /= np.maximum(np.linalg.norm(nrm, axis=1, keepdims=True), 1e-300)
    return pos.reshape(-1, 3) @ part.rotation.T + part.translation, nrm @ part.rotation.T


def _with_caps(part: Part, pos: np.ndarray, nrm: np.ndarray, nseg: int):
    """Rings plus, for a part with exponents, copies of its end rings facing along the axis.

    A box's end face shaded with its ring's side normals shows a false fold;
    a man-made part's caps get vertices of their own with flat normals.
    Returns positions, normals and the caps' ring indices (None: the end rings).
    """
    if part.exponents is None:
        return pos, nrm, None
    k = len(pos) // nseg
    axis = part.rotation[:, 0]
    pos = np.concatenate([pos, pos[:nseg], pos[-nseg:]])
    nrm = np.concatenate([nrm, np.tile(-axis, (nseg, 1)), np.tile(axis, (nseg, 1))])
    return pos, nrm, (k, k + 1)
