"""The tube's shared pieces: where a part's rings sit, their values, the strip.

``ring_x(part, cuts)`` gives the x (part frame) of the rings at slices
``cuts``; ``fit_rings(part, cuts)`` the ring values of the piecewise-linear
tube through them fitted to all the part's slices; ``tube_strip(spans,
n_rings, nseg, caps)`` indexes a closed tube of rings of ``nseg`` vertices as
one triangle strip (glTF mode 5), its pieces joined by ``join_strips``
(which the baked layout also uses to join parts). The baked geometry
(stages/geometry.py) and the instanced layout (gltf/instanced.py) both build
on them, so the glTF writers import nothing from the stages. See docs/decisions/geometry.md.
"""

from __future__ import annotations

import numpy as np

from ..types import Part


def ring_x(part: Part, cuts: np.ndarray) -> np.ndarray:
    """x of the rings at slices ``cuts`` (PCA frame): slice centres, the ends at the extent."""
    n = part.n_slices
    x = part.slice_x()[cuts].copy()
    x[cuts == 0] = part.x0
    x[cuts == n - 1] = part.x0 + n * part.dx
    return x


def fit_rings(
    part: Part, cuts: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Ring values of a continuous piecewise-linear tube fitted to all slices.

    The tube through rings at ``ring_x(part, cuts)`` is linear in x between
    rings; its ring values (centre (y, z), radii (RW, RH)) minimise the
    squared difference to every slice's measurements (hat-function least
    squares, one small solve per part and LOD). Returns centres (k, 2), radii
    (k, 2) and their slopes along x (k, 2) each (at an inner ring the mean
    of its two segments' slopes, for smooth normals); for a part with
    exponents also the rings' exponents (k,), fitted the same way.
    """
    xr = ring_x(part, cuts)
    xs = part.slice_x()
    k = len(cuts)
    if k == 1:
        ends = (part.centers[cuts], part.radii[cuts], np.zeros((1, 2)), np.zeros((1, 2)))
        return ends if part.exponents is None else (*ends, part.exponents[cuts])
    j = np.clip(np.searchsorted(xr, xs, side="right") - 1, 0, k - 2)
    t = (xs - xr[j]) / np.maximum(xr[j + 1] - xr[j], 1e-300)
    basis = np.zeros((len(xs), k))
    basis[np.arange(len(xs)), j] = 1 - t
    basis[np.arange(len(xs)), j + 1] += t
    y = np.concatenate([part.centers, part.radii], axis=1)
    if part.exponents is not None:
        y = np.concatenate([y, part.exponents[:, None]], axis=1)
    # a tiny ridge keeps a ring that no slice constrains at its slice's value
    lam = 1e-6
    anchor = y[cuts]
    sol = np.linalg.solve(basis.T @ basis + lam * np.eye(k), basis.T @ y + lam * anchor)
    centers, radii = sol[:, :2], np.maximum(sol[:, 2:4], 1e-4 * part.length)
    slope = np.diff(np.concatenate([centers, radii], 1), axis=0) / np.diff(xr)[:, None]
    d = np.empty((k, 4))
    d[0], d[-1] = slope[0], slope[-1]
    d[1:-1] = 0.5 * (slope[:-1] + slope[1:])
    if part.exponents is not None:
        return centers, radii, d[:, :2], d[:, 2:], np.clip(sol[:, 4], 2.0, None)
    return centers, radii, d[:, :2], d[:, 2:]


def tube_strip(
    spans: list[tuple[int, int]], n_rings: int, nseg: int, caps: tuple[int, int] | None = None
) -> np.ndarray:
    """One triangle strip (glTF mode 5) for a tube over ring spans, with both caps.

    Pieces: the start cap, one band per d-cylinder, the end cap. Each piece
    begins at an even position of the strip so its winding is outward; pieces
    are joined by repeating indices (degenerate triangles, which every
    rasterizer skips). A cap is the end ring itself zig-zagged into a flat
    polygon (v0, v1, v-1, v2, v-2, ...), with no vertex of its own. About 2.5x
    fewer indices than a triangle list of the same tube.
    """
    s = np.arange(nseg)
    zig = [0]
    for k in range(1, nseg // 2 + 1):
        zig.append(k)
        if nseg - k != k:
            zig.append(nseg - k)
    zig = np.array(zig[:nseg])
    neg = (-zig) % nseg  # mirrored zig-zag: the opposite winding
    first, last = (0, (n_rings - 1) * nseg) if caps is None else (caps[0] * nseg, caps[1] * nseg)
    pieces = [first + neg]  # start cap faces -x
    wrap = np.append(s, 0)
    for i, j in spans:
        band = np.empty(2 * (nseg + 1), np.int64)
        band[0::2] = j * nseg + wrap
        band[1::2] = i * nseg + wrap
        pieces.append(band)
    pieces.append(last + zig)  # end cap faces +x
    return join_strips(pieces)[0].astype(np.uint32)


def join_strips(pieces: list[np.ndarray]) -> tuple[np.ndarray, list[tuple[int, int]]]:
    """One strip of ``pieces`` joined by degenerate triangles, and each piece's
    (first, count) in it; every piece starts at an even position (its winding kept)."""
    out: list[int] = []
    ranges = []
    for piece in pieces:
        if out:
            out += [out[-1], int(piece[0])]
            if len(out) % 2:
                out.append(int(piece[0]))
        ranges.append((len(out), len(piece)))
        out += np.asarray(piece).tolist()
    return np.asarray(out, np.int64), ranges
