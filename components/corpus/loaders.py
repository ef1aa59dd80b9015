"""Real-mesh corpora from folders on disk: ShapeNetCore.v2 and 3DNet.

Layouts
- shapenet: `<root>/<synset>/<model_id>/models/model_normalized.obj`; a class is a synset id or one of
  the names in SHAPENET_SYNSETS (mug 03797390, bowl 02880940, bottle 02876657, ...). Models are y-up.
- 3dnet: `<root>/<class>/*.ply` (class = folder name). Models are taken as z-up (`up_axis` overrides).

Every mesh is loaded with trimesh and brought into the corpus object frame:
1. made upright: the model's `up_axis` ("y" for ShapeNet, "z" for 3DNet) is turned onto +z
   (y-up -> z-up is a +90 deg turn about x: (x, y, z) -> (x, -z, y));
2. scaled to the gripper: the uniform scale s makes the mesh's `scale_mode` size equal a target drawn
   uniformly from `target_size` = [lo, hi] metres by a hash of the file path relative to root, so
   the same file always gets the same size. scale_mode "min_width" (default): the smallest width of the
   footprint (xy convex hull, any direction: rotating calipers), the width a top-down grasp must
   straddle; "diameter": the bounding-box diagonal; "height": the z extent;
3. centred: the bounding box's xy centre on the z axis and the bottom at z = 0 exactly.

Watertightness (`non_watertight`): vertices are merged (trimesh process) and, when the mesh is not
watertight, trimesh.repair.fill_holes then fix_normals are tried. A mesh that is still open is replaced
by its convex hull ("hull", the default) or kept as is ("keep"). Why hull by default: the grasp sampler
decides "the finger starts outside the object" from face orientation (front faces) and the collision
checker can only test containment in closed meshes, so an open mesh gives wrong proposals and misses
a gripper link sunk inside the object; the hull is closed, outward-wound, slightly fuller than the
object (conservative for collision). With "keep" those two degrade as described.

Bad files: unreadable, empty, no faces, non-finite vertices, or degenerate (zero area, or a zero extent
in some axis: no volume). With skip_bad=false (default) the first bad file raises ValueError naming
its path; with skip_bad=true it is skipped with a warning and recorded in `skipped` [(path, reason)].

Instances: the files are listed in sorted order; with `instances_per_class=n` the class keeps the first
n good files in the order of a hash of (seed, class, relative path) (so a subset is a fixed random one
and bad files are only read when reached); with null every good file. Instance ids are
`<class>_<k>` in sorted-path order of the kept files; the split hashes the relative path (see Corpus).
"""
from __future__ import annotations

import hashlib
import os
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import trimesh

from components.corpus.registry import ObjectClass
from components.resources import RESOURCES

SHAPENET_SYNSETS = {"mug": "03797390", "bowl": "02880940", "bottle": "02876657", "can": "02946921",
                    "jar": "03593526", "camera": "02942699", "cap": "02954340", "laptop": "03642806",
                    "remote": "04074963", "pot": "03991062"}
SYNSET_NAMES = {v: k for k, v in SHAPENET_SYNSETS.items()}
SHAPENET_FILE = Path("models") / "model_normalized.obj"
LOADERS = ("shapenet", "3dnet")
LOADER_OPTIONS = ("root", "skip_bad", "target_size", "scale_mode", "up_axis", "non_watertight")
SCALE_MODES = ("min_width", "diameter", "height")
NON_WATERTIGHT = ("hull", "keep")


@dataclass(frozen=True)
class LoaderOptions:
    root: Path
    skip_bad: bool
    target_size: tuple[float, float]
    scale_mode: str
    up_axis: str
    non_watertight: str

    @classmethod
    def from_dict(cls, loader: str, d: dict) -> "LoaderOptions":
        root = d.get("root")
        if root in (None, "", "???"):
            raise ValueError(f"corpus.root is not set: corpus={loader} needs corpus.root=<folder> "
                             f"({'<synset>/<model>/models/model_normalized.obj' if loader == 'shapenet' else '<class>/*.ply'})")
        root = Path(os.path.expanduser(str(root)))
        if not root.is_dir():
            raise ValueError(f"corpus.root={str(root)!r} is not a folder")
        skip_bad = d.get("skip_bad", False)
        if not isinstance(skip_bad, bool):
            raise ValueError(f"corpus.skip_bad must be true or false, got {skip_bad!r}")
        target = d.get("target_size", [0.05, 0.075])
        try:
            lo, hi = (float(v) for v in target)
        except (TypeError, ValueError):
            raise ValueError(f"corpus.target_size must be [lo, hi] metres, got {target!r}") from None
        if not (0 < lo <= hi and np.isfinite(hi)):
            raise ValueError(f"corpus.target_size must satisfy 0 < lo <= hi, got {target!r}")
        scale_mode = d.get("scale_mode", "min_width")
        if scale_mode not in SCALE_MODES:
            raise ValueError(f"corpus.scale_mode must be one of {SCALE_MODES}, got {scale_mode!r}")
        up_axis = d.get("up_axis", "y" if loader == "shapenet" else "z")
        if up_axis not in ("x", "y", "z"):
            raise ValueError(f"corpus.up_axis must be x, y or z, got {up_axis!r}")
        non_watertight = d.get("non_watertight", "hull")
        if non_watertight not in NON_WATERTIGHT:
            raise ValueError(f"corpus.non_watertight must be one of {NON_WATERTIGHT}, got {non_watertight!r}")
        return cls(root, skip_bad, (lo, hi), scale_mode, up_axis, non_watertight)


def _unit(*parts) -> float:
    digest = hashlib.sha256("/".join(str(p) for p in parts).encode()).digest()
    return int.from_bytes(digest[:8], "little") / 2.0 ** 64


# --------------------------------------------------------------------------------------------------
# listing


def shapenet_class_dir(root: Path, name: str) -> Path:
    synset = SHAPENET_SYNSETS.get(name, name)
    folder = root / synset
    if not folder.is_dir():
        raise ValueError(f"corpus.classes: class {name!r} (synset {synset}) has no folder {str(folder)!r} under "
                         f"corpus.root={str(root)!r}")
    return folder


def list_files(loader: str, root: Path, name: str) -> list[Path]:
    """The class's mesh files, sorted by their path relative to root."""
    if loader == "shapenet":
        folder = shapenet_class_dir(root, name)
        files = sorted(p / SHAPENET_FILE for p in folder.iterdir() if p.is_dir() and (p / SHAPENET_FILE).exists())
    else:
        folder = root / name
        if not folder.is_dir():
            raise ValueError(f"corpus.classes: class {name!r} has no folder {str(folder)!r} under "
                             f"corpus.root={str(root)!r}")
        files = sorted(p for p in folder.iterdir() if p.is_file() and p.suffix.lower() == ".ply")
    if not files:
        raise ValueError(f"corpus.root={str(root)!r}: class {name!r} has no mesh files in {str(folder)!r}")
    return files


def default_classes(loader: str, root: Path) -> list[str]:
    """Every class folder under root (3DNet: folders holding .ply files; ShapeNet: synset folders)."""
    if not root.is_dir():
        raise ValueError(f"corpus.root={str(root)!r} is not a folder")
    names = []
    for p in sorted(root.iterdir()):
        if not p.is_dir():
            continue
        if loader == "shapenet":
            if any((m / SHAPENET_FILE).exists() for m in p.iterdir() if m.is_dir()):
                names.append(SYNSET_NAMES.get(p.name, p.name))
        elif any(f.suffix.lower() == ".ply" for f in p.iterdir()):
            names.append(p.name)
    if not names:
        raise ValueError(f"corpus.root={str(root)!r} is empty: no class folders with meshes "
                         f"({'<synset>/<model>/models/model_normalized.obj' if loader == 'shapenet' else '<class>/*.ply'})")
    return names


# --------------------------------------------------------------------------------------------------
# one mesh


class BadMeshError(ValueError):
    pass


_UPRIGHT = {"z": np.eye(3), "y": np.array([[1.0, 0, 0], [0, 0, -1.0], [0, 1.0, 0]]),
            "x": np.array([[0, 0, -1.0], [0, 1.0, 0], [1.0, 0, 0]])}


def _min_width(vertices_xy: np.ndarray) -> float:
    from scipy.spatial import ConvexHull

    pts = vertices_xy[ConvexHull(vertices_xy).vertices]
    edges = np.roll(pts, -1, axis=0) - pts
    normals = np.stack([-edges[:, 1], edges[:, 0]], 1)
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    spans = pts @ normals.T  # [P, E]
    return float(np.min(spans.max(axis=0) - spans.min(axis=0)))


def load_mesh(path: Path, *, key: str, options: LoaderOptions) -> tuple[np.ndarray, np.ndarray]:
    """(vertices float32, faces int32) in the object frame; raises BadMeshError naming the file."""
    try:
        if path.stat().st_size == 0:
            raise BadMeshError(f"{path}: empty file")
        loaded = trimesh.load(str(path), force="mesh", process=True)
    except BadMeshError:
        raise
    except Exception as err:  # trimesh raises many kinds on broken files
        raise BadMeshError(f"{path}: unreadable mesh ({type(err).__name__}: {err})") from err
    if not isinstance(loaded, trimesh.Trimesh) or len(loaded.faces) == 0 or len(loaded.vertices) < 4:
        raise BadMeshError(f"{path}: no triangles")
    vertices = np.asarray(loaded.vertices, dtype=np.float64)
    if not np.isfinite(vertices).all():
        raise BadMeshError(f"{path}: non-finite vertex coordinates")
    mesh = trimesh.Trimesh(vertices @ _UPRIGHT[options.up_axis].T, loaded.faces, process=True)
    mesh.remove_unreferenced_vertices()
    if len(mesh.faces) == 0 or not mesh.area > 1e-12 or not np.all(mesh.extents > 1e-6 * mesh.extents.max()):
        raise BadMeshError(f"{path}: degenerate mesh (area {mesh.area:.3g}, extents {np.round(mesh.extents, 6)})")
    if not mesh.is_watertight:
        trimesh.repair.fill_holes(mesh)
        trimesh.repair.fix_normals(mesh)
    elif not mesh.is_volume:
        trimesh.repair.fix_normals(mesh)
    if not (mesh.is_watertight and mesh.is_volume) and options.non_watertight == "hull":
        mesh = mesh.convex_hull
        if not mesh.volume > 0:
            raise BadMeshError(f"{path}: degenerate mesh (zero-volume hull)")
    if options.scale_mode == "min_width":
        size = _min_width(np.asarray(mesh.vertices)[:, :2])
    elif options.scale_mode == "diameter":
        size = float(np.linalg.norm(mesh.extents))
    else:
        size = float(mesh.extents[2])
    if not size > 0:
        raise BadMeshError(f"{path}: degenerate mesh ({options.scale_mode} is 0)")
    lo, hi = options.target_size
    target = lo + (hi - lo) * _unit("reachfcn/corpus/scale", key)
    vertices = np.asarray(mesh.vertices) * (target / size)
    bounds = np.array([vertices.min(axis=0), vertices.max(axis=0)])
    vertices = vertices - np.array([(bounds[0, 0] + bounds[1, 0]) / 2, (bounds[0, 1] + bounds[1, 1]) / 2, bounds[0, 2]])
    vertices = vertices.astype(np.float32)
    vertices[:, 2] -= vertices[:, 2].min()
    faces = np.asarray(mesh.faces, dtype=np.int32)
    vertices.flags.writeable = False
    faces.flags.writeable = False
    return vertices, faces


# --------------------------------------------------------------------------------------------------
# a class of files


CACHE_MAX = 2048
_CACHE = RESOURCES.memo("corpus-meshes", CACHE_MAX)


def cached_load(path: Path, key: str, options: LoaderOptions) -> tuple[np.ndarray, np.ndarray]:
    """load_mesh memoised per process on (path, size, mtime, options): every scene task builds a Corpus."""
    stat = path.stat()
    cache_key = (str(path), stat.st_size, stat.st_mtime_ns, key, options)
    return _CACHE.get_or_build(cache_key, lambda: load_mesh(path, key=key, options=options))


@dataclass
class FileClass:
    """The kept files of one class, their stable keys, and the skipped ones."""
    name: str
    files: list[Path]  # kept, sorted by relative path
    keys: list[str]  # relative paths (posix), the split and scale hash input
    skipped: list[tuple[str, str]]  # (path, reason)


def scan_class(loader: str, name: str, options: LoaderOptions, instances: int | None, seed: int) -> FileClass:
    files = list_files(loader, options.root, name)
    rel = [p.relative_to(options.root).as_posix() for p in files]
    order = sorted(range(len(files)), key=lambda i: (_unit("reachfcn/corpus/pick", seed, name, rel[i]), rel[i]))
    kept, skipped = [], []
    for i in order:
        if instances is not None and len(kept) == instances:
            break
        try:
            cached_load(files[i], rel[i], options)
        except BadMeshError as err:
            if not options.skip_bad:
                raise
            warnings.warn(f"corpus: skipping bad mesh {err}", RuntimeWarning, stacklevel=2)
            skipped.append((str(files[i]), str(err)))
            continue
        kept.append(i)
    if instances is not None and len(kept) < instances:
        raise ValueError(f"corpus.instances_per_class={instances} exceeds the {len(kept)} usable files of class "
                         f"{name!r} under corpus.root={str(options.root)!r}")
    if len(kept) < 2:
        raise ValueError(f"class {name!r} under corpus.root={str(options.root)!r} has {len(kept)} usable mesh "
                         f"file(s); every class needs 2 (one per split)")
    kept.sort()
    return FileClass(name, [files[i] for i in kept], [rel[i] for i in kept], skipped)


def make_file_class(loader: str, name: str, options: dict, instances: int | None, seed: int,
                    instance_ids: list[str] | None = None) -> tuple[ObjectClass, FileClass]:
    opts = LoaderOptions.from_dict(loader, options)
    scanned = scan_class(loader, name, opts, instances, seed)
    by_index = {i: (path, key) for i, (path, key) in enumerate(zip(scanned.files, scanned.keys))}

    def arrays(instance_id: str) -> tuple[np.ndarray, np.ndarray]:
        index = int(instance_id.rsplit("_", 1)[1])
        path, key = by_index[index]
        return cached_load(path, key, opts)

    def dimensions(instance_id: str) -> dict:
        index = int(instance_id.rsplit("_", 1)[1])
        vertices = arrays(instance_id)[0]
        return {"file": str(by_index[index][0]), "extents": (vertices.max(0) - vertices.min(0)).tolist()}

    return ObjectClass(name=name, arrays=arrays, dimensions=dimensions, max_instances=len(scanned.files),
                       instance_keys=tuple(scanned.keys)), scanned
