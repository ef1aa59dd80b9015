"""The artifact store: one Zarr v3 group per (stage, key), visible under its final name only when complete."""
from __future__ import annotations

import hashlib
import json
import os
import shutil
import uuid
from pathlib import Path
from typing import Any

import numpy as np
import zarr

from pipeline.stage import ArtifactView, StageOutput

STORE_FORMAT = 1  # bump when the on-disk layout of artifacts changes incompatibly


class StoreError(RuntimeError):
    pass


def array_checksum(array: np.ndarray) -> str:
    """sha256 over dtype, shape and the C-order bytes: detects truncated or altered arrays."""
    h = hashlib.sha256()
    h.update(f"{array.dtype.str}|{array.shape}|".encode())
    h.update(np.ascontiguousarray(array).tobytes())
    return h.hexdigest()


class Store:
    def __init__(self, root: str | os.PathLike):
        self.root = Path(root).expanduser().absolute()

    def prepare(self) -> None:
        """Create the root, or fail now (before any task runs) with the culprit named."""
        try:
            self.root.mkdir(parents=True, exist_ok=True)
            probe = self.root / f".probe-{uuid.uuid4().hex}"
            probe.write_bytes(b"")
            probe.unlink()
        except OSError as err:
            raise StoreError(f"store.root={str(self.root)!r} is not writable: {err}") from err

    def path(self, stage: str, key: str) -> Path:
        return self.root / stage / key

    def exists(self, stage: str, key: str) -> bool:
        return (self.path(stage, key) / "zarr.json").is_file()

    def write(self, stage: str, key: str, output: StageOutput, attrs: dict[str, Any]) -> Path:
        """Write to a dot-named temp group beside the final one, then rename it into place."""
        final = self.path(stage, key)
        final.parent.mkdir(parents=True, exist_ok=True)
        tmp = final.parent / f".tmp-{key}-{uuid.uuid4().hex}"
        try:
            group = zarr.open_group(store=str(tmp), mode="w", zarr_format=3)
            checksums = {}
            for name in sorted(output.arrays):
                array = np.asarray(output.arrays[name])
                parent = group
                *folders, leaf = name.split("/")
                for folder in folders:
                    parent = parent.require_group(folder)
                chunks = tuple(max(1, s) for s in array.shape) if array.ndim else ()
                parent.create_array(leaf, shape=array.shape, dtype=array.dtype, chunks=chunks or None,
                                    fill_value=None)[...] = array
                checksums[name] = array_checksum(array)
            all_attrs = dict(attrs)
            all_attrs.update(output.attrs)
            all_attrs["store_format"] = STORE_FORMAT
            all_attrs["checksums"] = checksums
            # Attributes are plain JSON: round-trip now so a non-serialisable value fails before the rename.
            group.attrs.update(json.loads(json.dumps(all_attrs, allow_nan=False)))
            try:
                os.rename(tmp, final)
            except OSError:
                if not self.exists(stage, key):
                    raise
                # Another run finished the same artifact first; its bytes are the same by construction.
                shutil.rmtree(tmp, ignore_errors=True)
        except BaseException:
            shutil.rmtree(tmp, ignore_errors=True)
            raise
        return final

    def open(self, stage: str, key: str) -> ArtifactView:
        path = self.path(stage, key)
        if not self.exists(stage, key):
            raise StoreError(f"artifact {stage}/{key} is not in the store {self.root}")
        group = zarr.open_group(store=str(path), mode="r", zarr_format=3)
        attrs = dict(group.attrs)
        if attrs.get("store_format") != STORE_FORMAT:
            raise StoreError(f"artifact {path} was written with store format {attrs.get('store_format')!r}; "
                             f"this version reads format {STORE_FORMAT}: use a new store.root or delete it")
        names = sorted(attrs.get("checksums", {}))

        def load(name: str) -> np.ndarray:
            return np.asarray(group[name][...])

        return ArtifactView(stage, key, attrs, load, names)

    def verify(self, stage: str, key: str) -> list[str]:
        """Names of the arrays whose bytes no longer match their recorded checksum."""
        view = self.open(stage, key)
        bad = []
        for name, expected in view.attrs["checksums"].items():
            try:
                if array_checksum(view[name]) != expected:
                    bad.append(name)
            except Exception:  # unreadable chunk: as bad as an altered one
                bad.append(name)
        return bad
