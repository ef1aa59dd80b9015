"""Tiny ShapeNet- and 3DNet-layout folders built from meshes that ship with pybullet_data (nobody here wrote them)."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pybullet_data
import trimesh

DATA = Path(pybullet_data.getDataPath())
# z-up source meshes; duck.obj is open (not watertight): it exercises repair / hull fallback.
SOURCES = {
    "mug": ["objects/mug.obj", "random_urdfs/000/000.obj", "random_urdfs/001/001.obj"],
    "bowl": ["random_urdfs/002/002.obj", "random_urdfs/003/003.obj", "random_urdfs/004/004.obj"],
    "bottle": ["duck.obj", "bunny.obj", "teddy2_VHACD_CHs.obj"],
}
SYNSETS = {"mug": "03797390", "bowl": "02880940", "bottle": "02876657"}
Z_UP_TO_Y_UP = np.array([[1.0, 0, 0, 0], [0, 0, 1.0, 0], [0, -1.0, 0, 0], [0, 0, 0, 1.0]])  # (x, y, z) -> (x, z, -y)


def source_mesh(rel: str) -> trimesh.Trimesh:
    return trimesh.load(str(DATA / rel), force="mesh", process=False)


def make_shapenet(root: Path, classes=("mug", "bowl", "bottle"), per_class: int = 3) -> Path:
    """<root>/<synset>/<model_id>/models/model_normalized.obj, y-up like ShapeNetCore.v2."""
    for name in classes:
        for k, rel in enumerate(SOURCES[name][:per_class]):
            mesh = source_mesh(rel)
            mesh.apply_transform(Z_UP_TO_Y_UP)
            folder = root / SYNSETS[name] / f"{name}{k:02d}deadbeef" / "models"
            folder.mkdir(parents=True, exist_ok=True)
            mesh.export(folder / "model_normalized.obj")
    return root


def make_3dnet(root: Path, classes=("mug", "bowl", "bottle"), per_class: int = 3) -> Path:
    """<root>/<class>/*.ply, z-up."""
    for name in classes:
        (root / name).mkdir(parents=True, exist_ok=True)
        for k, rel in enumerate(SOURCES[name][:per_class]):
            source_mesh(rel).export(root / name / f"{Path(rel).stem}_{k}.ply")
    return root
