"""Every knob of the pipeline, in one place.

One frozen dataclass per stage with its defaults; the CLI and the Python API
both build on these (lesson 3 of ENGINEERING.md). ``Options`` bundles them.
Lengths given as fractions are fractions of the source bounding-box diagonal.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from .errors import InputError

DEFAULT_LODS: tuple[int, ...] = (7, 20, 50)
DESCRIPTOR_VERSION = "3.0.0"
EXTRAS_KEY = "gltf_thumbs"


@dataclass(frozen=True)
class LoadOptions:
    # inputs of more faces are simplified (QEM) to simplify_to faces, once,
    # before decomposition (200k: decompose + describe take 0.9 s there; see
    # docs/decisions/load.md); 0 = never
    simplify_above: int = 200_000
    simplify_to: int = 100_000
    # a model thinner than this share of its diagonal becomes a slab this thick
    # (0.005: the 0.63% tray of the real/ corpus stays as it is)
    flat_thickness: float = 0.005
    max_file_bytes: int = 2 * 1024 * 1024 * 1024
    # a model made of more pieces than this, none of them dominant, is refused
    max_pieces: int = 5000


@dataclass(frozen=True)
class DecomposeOptions:
    """Decomposition knobs (docs/decisions/decompose.md has the method and the
    measurements behind each default). Areas are shares of the total area."""

    method: str = "concave-merge"  # the only method ("auto" means it too)
    # parts smaller than this share of the total area are merged into a neighbour
    # (the fitted values below: bench/fit_decompose.py on psb-train, never on psb)
    min_part_area: float = 0.005
    max_parts: int = 48
    boundary_rings: int = 1  # boundaries moved onto the creases within this many patches
    seed: int = 0  # unused: the method is deterministic; kept for the interface
    # faces are grouped into about this many geodesic patches first (fitted)
    n_patches: int = 1000
    # patches straddling a concave crease (a table leg under its top) are
    # split along it: the pieces left when the patch's dual edges bending
    # more than split_tau (1 - cos, concave) are cut, each of at least
    # split_frac x the mean patch area and facing more than split_bend
    # (1 - cos of the mean normals) away from the patch's largest piece,
    # become patches (docs/decisions/decompose.md step 3; split_tau 0 = off; fitted)
    split_tau: float = 0.08
    split_frac: float = 0.2
    split_bend: float = 0.4
    # low-poly models (faces with an edge longer than refine_edge x the patch
    # spacing sqrt(area / n_patches) hold at least refine_share of the area):
    # such edges are split first, up to refine_max_faces faces (a face
    # spanning a whole limb joins patches across it); refine_edge 0 = off
    refine_edge: float = 1.5
    refine_share: float = 0.3
    refine_max_faces: int = 60000
    # shrinking-ball thickness: start radius (fraction of the diagonal), steps
    max_radius: float = 0.25
    ball_iters: int = 8
    dilate_steps: int = 2  # neighbour maxima of thickness (convex-edge rims)
    smooth_steps: int = 2  # neighbour averages of log thickness over patches
    # first pass: greedy merging of patches across their cheapest boundary
    convex_weight: float = 0.0  # a convex bend counts this much of a concave one
    conc_scale: float = 0.0  # opt-in, not taken: 2nd pass's concavity smoothed over this
    conc_scale_first: bool = False  # ... and the first pass's
    w_thick: float = 0.05  # cost per unit of |log thickness ratio|
    small_region: float = 0.02  # regions below this area share merge cheaper
    small_power: float = 1.0
    merge_cost: float = 0.3  # never merge across a boundary dearer than this
    adaptive: float = 0.0007  # FH-style test, tolerance adaptive / area share
    # second pass over whole regions: merge while
    # b0 + b1 log(neck) + b2 concavity + b3 share (+ b6 log hull depth, opt-in,
    # not taken) > 0 (() turns it off; fitted; opt-ins: decompose.md), the
    # concavity over (the model's roughness / rough_ref) ** rough_alpha (fitted)
    part_logit: tuple = (-0.354, 0.627, -10.803, -0.114)
    rough_alpha: float = 0.75
    rough_ref: float = 0.01
    # third pass: two regions, neither the main body, whose boundary has no
    # concave crease (mean concavity < tube_conc) and where the thickness goes
    # on (ratio under tube_thick) are one limb cut across (0 turns it off)
    tube_conc: float = 0.02
    tube_thick: float = 4.0
    # bent parts: split an elongated part (length >= bend_min_elongation x
    # width) where its skeleton strays more than bend_tol x chord from
    # straight (0 turns it off); pieces span at least bend_min_bins bins
    bend_tol: float = 0.3
    bend_min_elongation: float = 3.0
    bend_min_bins: int = 2
    # ... and only a tube: its distance bins are rings of at most this spread
    # (RMS distance to the ring's centroid) over the local thickness
    bend_max_spread: float = 2.0
    # ... closed around its centroid: the length of the ring's area-weighted
    # mean normal (median over the rings) at most this (1 = no test)
    bend_max_facing: float = 0.5


@dataclass(frozen=True)
class DescribeOptions:
    # surface samples for the whole model, spread over parts by area
    n_samples: int = 6000
    min_samples_per_part: int = 200
    # slices for the whole model, spread over parts by length along axis 0
    n_slices: int = 320
    min_slices: int = 8
    max_slices: int = 96
    # a slice with fewer samples is interpolated from its neighbours
    min_samples_per_slice: int = 6
    # slicing axis: "best" = of the principal axes and the faces' tube axis, the one whose
    # slices fit ellipses best on axis_slices slabs, if under axis_gain x the first axis'
    # score (describe.best_axis); "principal" = no tube axis; "pca" = the first (paper)
    axis: str = "best"
    axis_slices: int = 16
    axis_gain: float = 0.7
    # the score: "all" = every sample's distance to its slice's ellipse;
    # "outline" = each slice's outline only (the farthest sample of 16
    # sectors), so a mug's inner wall is no error and its body is sliced along
    # its axis: +0.03-0.05 IoU on the two mugs, but a round head sliced front
    # to back no longer reaches its top (docs/decisions/describe.md)
    axis_score: str = "all"
    # radii at most the slice's farthest sample from its centre (paper: off)
    clamp_radii: bool = True
    # slice radii: "fit" = the least-squares ellipse (paper); "extent" = the
    # ellipse inscribed in the slice's bounding box (samples + vertices);
    # "auto" = the extent where the fit strays (mean |d/r - 1| > radii_tol),
    # a cup's U-shaped cross-sections (numbers: docs/decisions/describe.md)
    radii: str = "auto"
    radii_tol: float = 0.05
    # robust pass along the axis (describe._robust_along): a slice whose
    # ellipse's box strays from the median of the median_slices slices around
    # it by more than median_tol x the median's radius (per axis) takes that
    # median (a leg's stub left in a table top); median_tol 0 = every slice;
    # median_slices 0 = off (the paper)
    median_slices: int = 17
    median_tol: float = 0.5
    seed: int = 0
    # man-made parts (stages/man_made.py): a part with at least flat_share
    # of its area on faces within flat_deg degrees of the three axes of its
    # minimum-volume oriented box takes those axes as its frame (a cube's
    # tied principal axes spin), extent radii, and per slice the exponent n
    # of the superellipse |y/a|^n + |z/b|^n = 1 that fits its outline best,
    # from man_made.EXPONENTS; flat_share > 1 = off (every part an ellipse stack)
    flat_share: float = 0.5
    flat_deg: float = 5.0


@dataclass(frozen=True)
class ApproximateOptions:
    weights: tuple[float, float, float] = (1 / 3, 1 / 3, 1 / 3)  # surface, location, volume
    min_error: float = 1e-4  # stop splitting when no d-cylinder has a larger error
    min_slices: int = 2  # a d-cylinder spans at least this many slices
    # budgets below the part count keep "volume" = the largest parts (paper),
    # or "silhouette" = the parts adding the most to the model's silhouette in
    # keep_res px masks from 7 views, none adding under keep_min of it (the
    # budget left splits the kept parts); numbers: docs/decisions/approximate.md
    keep: str = "silhouette"
    keep_res: int = 64
    keep_min: float = 0.03
    # which d-cylinder to cut, where: "worst" = the one of largest error, at
    # its slice of largest error (paper); "best" = the same one, where its two
    # halves' error is least; "gain" = the one whose error falls most when
    # cut at its best cut
    split: str = "gain"
    # no part is lost: every significant part (at least min_part_area of the
    # model's area, the decomposition's own rule, and the main body) gets a
    # d-cylinder even when they outnumber the budget, which then holds more
    # d-cylinders than asked; strict_budget: the budget is a hard limit and
    # the parts beyond it are dropped (Thumbnail.parts_dropped)
    strict_budget: bool = False
    min_part_area: float = DecomposeOptions.min_part_area
    # ... except a part of which under hidden_share of the silhouette (the
    # keep masks) shows no other part: it joins only when worth a cut
    hidden_share: float = 0.05


@dataclass(frozen=True)
class GeometryOptions:
    # segments around the rings of the widest part; thinner parts get fewer,
    # as many as keep each facet's sagitta under sagitta_px in a reference_px
    # render of the whole model (see geometry.segments_for)
    nseg: int = 12
    min_nseg: int = 6
    sagitta_px: float = 0.5
    reference_px: int = 256
    # ring values: "fit" = least-squares fit of the tube to every slice
    # (gltf/tube.fit_rings); "ends" = the measurements of the d-cylinders' end
    # slices, as in the paper (rings then shared by every LOD)
    rings: str = "fit"
    # fitted rings: grow the radii so each ring's polygon has its ellipse's area
    area_rings: bool = True
    # KHR_mesh_quantization (int16 positions, int8 normals: 12 bytes a vertex
    # instead of 24); read by three.js, the Khronos validator, our renderer
    quantize: bool = True


@dataclass(frozen=True)
class InstancedOptions:
    """The instanced glb (gltf/instanced.py; docs/decisions/instanced.md)."""

    # also write OUT.instanced.glb: each d-cylinder one EXT_mesh_gpu_instancing
    # instance of a unit frustum (three.js, the gallery; not f3d or Blender)
    enabled: bool = False
    # the family of unit frustums: narrow-end radius over wide-end radius; a
    # LOD draws the few of them that fit its d-cylinders best
    tapers: tuple[float, ...] = (1.0, 0.9, 0.8, 0.7, 0.6, 0.5, 0.4, 0.3, 0.2)
    # a LOD of n d-cylinders uses at most ceil(n / per_class) and at most
    # max_classes of the tapers (each costs ~0.6 KB of JSON a LOD); a class
    # past the first only where it lowers the LOD's total residual by at least
    # class_gain (docs/decisions/instanced.md: two at LOD 7 too, +0.016 IoU)
    per_class: int = 1
    max_classes: int = 2
    class_gain: float = 0.3
    nseg: int = 12  # segments around every unit frustum
    # normalized byte quaternions (16 = short: IoU within 0.001, 4 bytes more each)
    rotation_bits: int = 8
    # grow the radii so each ring's polygon has its ellipse's area, as the
    # baked tube does (off: IoU +0.003/+0.004 at LOD 20/50, -0.004 at LOD 7,
    # and further from the baked file's silhouette)
    area_rings: bool = True
    # what each frustum is fitted to: "rings" = the baked tube's profile over
    # the d-cylinder (linear between its fitted rings), "slices" = the slices'
    # own radii and centres (docs/decisions/instanced.md)
    fit: str = "rings"


@dataclass(frozen=True)
class WriteOptions:
    split: bool = False  # also write one glb per LOD
    # part colours: "source" = each part's colour from the source's materials,
    # textures or vertex colours (averaged by area), where it has any, else the
    # palette; "parts" = the palette (grey body, a colour per part)
    colors: str = "source"


@dataclass(frozen=True)
class BatchOptions:
    """Limits of ``batch`` and ``relod`` (not in ``Options``: they shape no output)."""

    time_limit: float = 300.0  # seconds per model; past it the worker is killed
    memory_limit: int = 4 << 30  # bytes of address space per worker process (0: none)
    workers: int = 0  # local worker processes (0: one per CPU core)


@dataclass(frozen=True)
class RenderOptions:
    """Every knob of the renderer (gltf_thumbs/renderer/draw.py)."""

    frames: int = 12
    size: int = 256  # output width and height, pixels
    elevation: float = 20.0  # camera above the horizon, degrees
    azimuth: float = 30.0  # azimuth of frame 0, degrees (0 = from +Z)
    up: str = "+y"  # the model's vertical axis: +y (glTF) or +z, -z, +x, -x, -y
    background: str = "white"  # or "transparent"
    backend: str = "auto"  # "osmesa", "egl" or "auto" (renderer/backend.py)
    supersample: int = 2  # render at size*supersample, box-filter down
    yfov: float = 30.0  # vertical field of view, degrees
    margin: float = 0.04  # share of the half-image kept free around the box
    outline: float = 0.55  # darkening of part and depth edges, 0 = none
    ambient: float = 0.35
    key_light: float = 2.4
    fill_light: float = 0.9
    metallic: float = 0.0
    roughness: float = 0.75


@dataclass(frozen=True)
class GalleryOptions:
    """The gallery page's knobs (gltf_thumbs/gallery/page.py)."""

    title: str | None = None  # default: the folder's name
    render_missing: bool = True  # render posters that are missing
    poster_size: int = 256
    elevation: float = RenderOptions.elevation  # initial view elevation
    cell: int = 200  # smallest cell width, CSS pixels
    compact: bool = False  # one-line captions, details on hover
    sprite_size: int = 128  # side of one turntable frame in the 2D strip, pixels (0: no strips)


@dataclass(frozen=True)
class Options:
    lods: tuple[int, ...] = DEFAULT_LODS
    load: LoadOptions = field(default_factory=LoadOptions)
    decompose: DecomposeOptions = field(default_factory=DecomposeOptions)
    describe: DescribeOptions = field(default_factory=DescribeOptions)
    approximate: ApproximateOptions = field(default_factory=ApproximateOptions)
    geometry: GeometryOptions = field(default_factory=GeometryOptions)
    write: WriteOptions = field(default_factory=WriteOptions)
    instanced: InstancedOptions = field(default_factory=InstancedOptions)
    preset: str = "default"


PRESETS = ("default", "paper")


def with_preset(options: Options, preset: str) -> Options:
    """``options`` with the stage knobs of a preset: "default", or "paper" (the paper's method)."""
    from dataclasses import replace

    if preset == "default":  # the knobs a preset sets, back to their defaults
        d, a, g = DescribeOptions(), ApproximateOptions(), GeometryOptions()
        return replace(options, describe=replace(options.describe, axis=d.axis, clamp_radii=d.clamp_radii, radii=d.radii,
                                                 median_slices=d.median_slices, flat_share=d.flat_share),
                       approximate=replace(options.approximate, keep=a.keep, split=a.split,
                                           strict_budget=a.strict_budget, hidden_share=a.hidden_share),
                       geometry=replace(options.geometry, rings=g.rings), preset="default")  # fmt: skip
    if preset == "paper":
        return replace(options, describe=replace(options.describe, axis="pca", clamp_radii=False, radii="fit",
                                                 median_slices=0, flat_share=2.0),
                       approximate=replace(options.approximate, keep="volume", split="worst",
                                           strict_budget=True, hidden_share=0.0),
                       geometry=replace(options.geometry, rings="ends"), preset="paper")  # fmt: skip
    raise ValueError(f"unknown preset {preset!r} (choose from {', '.join(PRESETS)})")


def settings_of(options: Options) -> dict:
    """The knobs that shape the LODs built from a parts descriptor.

    Stored in the glb (parts descriptor ``settings``), so ``regenerate``
    rebuilds LODs exactly as ``convert`` did unless told otherwise.
    """
    from dataclasses import asdict

    out = {
        "preset": options.preset,
        "approximate": {
            k: list(v) if isinstance(v, tuple) else v
            for k, v in asdict(options.approximate).items()
        },
        "geometry": asdict(options.geometry),
    }
    if options.instanced.enabled:  # stored only when on: other files keep their bytes
        out["instanced"] = {k: list(v) if isinstance(v, tuple) else v
                            for k, v in asdict(options.instanced).items()}  # fmt: skip
    return out


def apply_settings(options: Options, settings: dict | None) -> Options:
    """``options`` with the approximate and geometry knobs of stored ``settings``.

    Knobs this version does not know are ignored; missing ones keep their value,
    except the approximate knobs added after the first release (``BEFORE``):
    a file whose settings lack them was built the way they were before.
    """
    from dataclasses import fields, replace

    if not settings:
        return options

    def merge(obj, stored):
        known = {f.name for f in fields(obj)}
        values = {
            k: tuple(v) if isinstance(v, list) else v
            for k, v in (stored or {}).items()
            if k in known
        }
        return replace(obj, **values)

    return replace(
        options,
        preset=str(settings.get("preset", options.preset)),
        approximate=merge(
            options.approximate,
            {**BEFORE, **settings["approximate"]} if "approximate" in settings else None,
        ),
        geometry=merge(options.geometry, settings.get("geometry")),
        instanced=merge(InstancedOptions(), settings.get("instanced")),
    )


# approximate knobs that files written before them were built without (no
# describe knobs: a glb stores its parts descriptor, slices included, and
# regenerate never slices again, so median_slices needs no entry here)
BEFORE = {"keep": "volume", "split": "worst", "strict_budget": True, "hidden_share": 0.0}


def parse_lods(lods) -> tuple[int, ...]:
    """Budgets from '7,20,50' or a sequence; InputError for anything not a positive int."""
    items = lods.split(",") if isinstance(lods, str) else list(lods)
    out = []
    for item in items:
        text = str(item).strip()
        try:
            value = int(text)
        except ValueError:
            raise InputError("lods", f"budget '{text}' is not a whole number") from None
        if value < 1:
            raise InputError("lods", f"budget must be at least 1, got {value}")
        if value > 65535:
            raise InputError("lods", f"budget {value} is larger than the limit of 65535")
        out.append(value)
    if not out:
        raise InputError("lods", "no budget given")
    return tuple(sorted(set(out)))
