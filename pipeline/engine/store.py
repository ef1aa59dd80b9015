"""The artifact store: one Zarr v3 group per (stage, key), visible under its final name only when complete.

`store.root` is a local path or an fsspec URL (`s3://bucket/prefix`, `gs://...`, `file:///...`,
`memory://...`). A local path writes the group into a dot-named temp folder beside its final name and
renames it into place (atomic on one POSIX filesystem). A URL writes the same bytes (the group is
built in a local temp folder first) under a dot-named temp prefix and then moves them file by file to
the final prefix, the group's own `zarr.json` last: an artifact "exists" once that file is there, so a
reader never sees a partial artifact, but on an object store the move is a copy then a delete per
object, not one atomic rename (see docs/data_format.md, "Atomicity")."""
from __future__ import annotations

import contextlib
import hashlib
import json
import os
import shutil
import stat
import tempfile
import threading
import time
import uuid
import warnings
from collections import OrderedDict
from pathlib import Path
from typing import Any

import numpy as np
import zarr

from pipeline.engine.stage import ArtifactView, StageOutput

STORE_FORMAT = 1  # bump when the on-disk layout of artifacts changes incompatibly
MARKER = ".reachfcn-store.json"  # {"store_format": N} at the store root (dot-named: not an artifact)
TMP_PREFIX = ".tmp-"  # work in progress, beside the final artifact
LOCK_DIR = ".locks"  # one empty file per (stage, key) whose work dir a run holds (Store.work_lock)
WORK_DIR = ".work"  # resumable work of tasks whose artifact is not written yet (pipeline.engine.store.Store.work_dir)
# zarr warns on every consolidation (from its event-loop thread, so a local catch_warnings misses it)
warnings.filterwarnings("ignore", message="Consolidated metadata is currently not part", module="zarr")
CORRUPT_PREFIX = ".corrupt-"  # an artifact that failed verification, moved aside (kept for inspection)


class _ArrayCache:
    """Verified arrays of this process, by (run, store, stage, key, array, checksum): an item's artifact may be read by
    several stages, and each read of a small array through zarr costs milliseconds. Artifacts never change
    under their key (a corrupt one is moved aside, and its recomputation has the same bytes), so a verified
    array stays valid. Cached arrays are read-only: a stage that wants to change one copies it. Bounded
    by bytes, least recently used first out."""

    def __init__(self, max_bytes: int):
        self.max_bytes, self.bytes = int(max_bytes), 0
        self.items: OrderedDict[tuple, np.ndarray] = OrderedDict()
        self.lock = threading.Lock()

    def get(self, key: tuple) -> np.ndarray | None:
        with self.lock:
            array = self.items.get(key)
            if array is not None:
                self.items.move_to_end(key)
            return array

    def put(self, key: tuple, array: np.ndarray) -> None:
        if array.nbytes > self.max_bytes // 8:
            return  # large arrays (training images, checkpoints) are read once
        array.flags.writeable = False
        with self.lock:
            if self.items and next(iter(self.items))[0] != key[0]:
                self.items.clear()  # a new run: what the last one verified is not this one's proof
                self.bytes = 0
            if key in self.items:
                return
            self.items[key] = array
            self.bytes += array.nbytes
            while self.bytes > self.max_bytes and self.items:
                _, old = self.items.popitem(last=False)
                self.bytes -= old.nbytes

    def clear(self) -> None:
        with self.lock:
            self.items.clear()
            self.bytes = 0


_ARRAYS = _ArrayCache(int(os.environ.get("REACHFCN_ARRAY_CACHE_MB", "256")) * 2**20)


class StoreError(RuntimeError):
    pass


class CorruptArtifact(StoreError):
    """An artifact's bytes do not match its recorded checksums, or its metadata is unreadable."""


def array_checksum(array: np.ndarray) -> str:
    """sha256 over dtype, shape and the C-order bytes: detects truncated or altered arrays."""
    h = hashlib.sha256()
    h.update(f"{array.dtype.str}|{array.shape}|".encode())
    h.update(np.ascontiguousarray(array).tobytes())
    return h.hexdigest()


def is_url(root: str | os.PathLike) -> bool:
    return isinstance(root, str) and "://" in root


# Zarr v3 data types of the arrays the direct writer handles (little-endian; anything else goes through zarr)
_ZARR_TYPES = {np.dtype(t): t for t in ("bool", "int8", "int16", "int32", "int64", "uint8", "uint16", "uint32",
                                        "uint64", "float16", "float32", "float64")}
_NUMPY_TYPES = {name: dtype for dtype, name in _ZARR_TYPES.items()}


def _direct_dtype(array: np.ndarray) -> bool:
    # 0-d arrays too go to zarr (whose create_array refuses them, as before)
    return array.ndim > 0 and array.dtype in _ZARR_TYPES


def _array_metadata(shape: tuple[int, ...], dtype: np.dtype, dims) -> dict[str, Any]:
    """zarr.json of an array stored as one chunk (bytes + zstd level 0), as zarr 3 writes it."""
    kind = dtype.kind
    serializer = {"name": "bytes"} if dtype.itemsize == 1 else {"name": "bytes", "configuration": {"endian": "little"}}
    return {"shape": list(shape), "data_type": _ZARR_TYPES[dtype],
            "chunk_grid": {"name": "regular", "configuration": {"chunk_shape": [max(1, s) for s in shape]}},
            "chunk_key_encoding": {"name": "default", "configuration": {"separator": "/"}},
            "fill_value": False if kind == "b" else (0.0 if kind == "f" else 0),
            "codecs": [serializer, {"name": "zstd", "configuration": {"level": 0, "checksum": False}}],
            "attributes": {}, "dimension_names": list(dims), "zarr_format": 3, "node_type": "array",
            "storage_transformers": []}


def _chunk_name(ndim: int) -> str:
    return "/".join(["c"] + ["0"] * ndim)


def _is_fill(contiguous: np.ndarray) -> bool:
    """zarr's test for a chunk it does not write (write_empty_chunks=False): every element equals the fill value,
    bit for bit for floats (so -0.0 is written). `contiguous`: a C-contiguous array."""
    return not contiguous.view(np.uint8).any()


def _consolidated_group(attributes: dict[str, Any], members: dict[str, Any]) -> dict[str, Any]:
    """A group's metadata with its members inline, as zarr's consolidate_metadata writes it."""
    return {"attributes": attributes, "zarr_format": 3,
            "consolidated_metadata": {"kind": "inline", "must_understand": False, "metadata": members},
            "node_type": "group"}


def _dumps(value: Any) -> bytes:
    return json.dumps(value, indent=2, allow_nan=True).encode()


def _write_group(path: str, output: StageOutput, attrs: dict[str, Any]) -> None:
    """The artifact's bytes, written into a local folder (the same for local and remote stores).

    The files are those zarr 3 writes for the same calls (tests/pipeline/test_store.py compares them
    byte for byte), written directly: through zarr's API each array costs several milliseconds of event-loop
    hand-offs and metadata objects (~80 ms for a scene artifact of 11 arrays, ~0.18 s of a scene's label
    tasks), here well under one. An artifact with an array of another dtype or byte order is written by zarr."""
    arrays, checksums = {}, {}
    for name in sorted(output.arrays):
        array = np.asarray(output.arrays[name])
        if array.dtype == object:
            raise TypeError(f"array {name!r} has dtype object: only plain numeric arrays are stored (no pickle)")
        if array.dtype != array.dtype.newbyteorder("<"):  # stored little-endian: the checksum is of what a reader gets back
            array = array.astype(array.dtype.newbyteorder("<"))
        dims = tuple(output.dims.get(name) or (f"{name.split('/')[-1]}_dim{i}" for i in range(array.ndim)))
        if len(dims) != array.ndim:
            raise ValueError(f"array {name!r} has {array.ndim} dimensions but {len(dims)} names {dims}")
        arrays[name] = (array, dims)
        checksums[name] = array_checksum(array)
    nested = [name for name in arrays if any("/".join(name.split("/")[:d]) in arrays for d in range(1, name.count("/") + 1))]
    if nested:  # zarr refuses a node under an array; a reader of the files would too
        raise ValueError(f"array {nested[0]!r} lies under another array of the same artifact")
    all_attrs = dict(attrs)
    all_attrs.update(output.attrs)
    all_attrs["store_format"] = STORE_FORMAT
    all_attrs["checksums"] = checksums
    # Attributes are plain JSON: round-trip now so a non-serialisable value fails before anything is written
    all_attrs = json.loads(json.dumps(all_attrs, allow_nan=False))
    if all(_direct_dtype(array) for array, _ in arrays.values()):
        _write_group_direct(path, arrays, all_attrs)
    else:
        _write_group_zarr(path, arrays, all_attrs)


def _write_group_direct(path: str, arrays: dict[str, tuple[np.ndarray, tuple]], attrs: dict[str, Any]) -> None:
    import numcodecs

    zstd = numcodecs.Zstd(level=0, checksum=False)
    root = Path(path)
    root.mkdir(parents=True, exist_ok=True)  # a remote store passes an empty temp folder
    group_meta = {"attributes": {}, "zarr_format": 3, "node_type": "group"}
    consolidated = {}
    for name, (array, dims) in arrays.items():
        parts = name.split("/")
        for depth in range(1, len(parts)):
            folder = "/".join(parts[:depth])
            if folder not in consolidated:
                (root / folder).mkdir(exist_ok=True)
                (root / folder / "zarr.json").write_bytes(_dumps(group_meta))
                consolidated[folder] = _consolidated_group({}, {})
        meta = _array_metadata(array.shape, array.dtype, dims)
        (root / name).mkdir()
        (root / name / "zarr.json").write_bytes(_dumps(meta))
        contiguous = np.ascontiguousarray(array)
        if array.size and not _is_fill(contiguous):
            chunk = root / name / _chunk_name(array.ndim)
            chunk.parent.mkdir(parents=True, exist_ok=True)
            chunk.write_bytes(zstd.encode(contiguous.tobytes()))
        consolidated[name] = meta
    ordered = {name: consolidated[name] for name in sorted(consolidated, key=lambda n: (n.count("/"), n))}
    (root / "zarr.json").write_bytes(_dumps(_consolidated_group(attrs, ordered)))


def _write_group_zarr(path: str, arrays: dict[str, tuple[np.ndarray, tuple]], all_attrs: dict[str, Any]) -> None:
    """The same artifact through zarr's own API (arrays of dtypes the direct writer does not handle)."""
    group = zarr.open_group(store=path, mode="w", zarr_format=3)
    folders_made = {"": group}  # each sub-group opened once (require_group is a metadata round trip)
    for name, (array, dims) in arrays.items():
        *folders, leaf = name.split("/")
        parent = group
        for depth, folder in enumerate(folders, start=1):
            path_so_far = "/".join(folders[:depth])
            if path_so_far not in folders_made:
                folders_made[path_so_far] = parent.require_group(folder)
            parent = folders_made[path_so_far]
        chunks = tuple(max(1, s) for s in array.shape) if array.ndim else ()
        # data= creates and fills the array in one call (the same bytes as create, then assign)
        parent.create_array(leaf, data=array, chunks=chunks or None, fill_value=None, dimension_names=dims)
    # One metadata write: `group.attrs.update` rewrites zarr.json once per key (~1.5 ms each, ~20 ms an
    # artifact); update_attributes writes it once, with the same bytes.
    group.update_attributes(all_attrs)
    # Every array's metadata in the group's zarr.json too: one read opens an artifact on an object store
    # (xarray.open_zarr, zarr.open_group). Zarr 3 warns that consolidation is not in its spec yet.
    zarr.consolidate_metadata(path, zarr_format=3)


def _direct_form(meta: Any) -> np.dtype | None:
    """The dtype of an array whose metadata is the direct writer's form (_array_metadata), else None."""
    if not isinstance(meta, dict) or meta.get("node_type") != "array":
        return None
    dtype, shape, dims = _NUMPY_TYPES.get(meta.get("data_type")), meta.get("shape"), meta.get("dimension_names")
    if dtype is None or not isinstance(shape, list) or not shape or \
            not all(isinstance(n, int) and n >= 0 for n in shape) or not isinstance(dims, list):
        return None
    return dtype if meta == _array_metadata(tuple(shape), dtype, dims) else None


class _ZarrReader:
    """An artifact read through zarr's API (a remote store; the direct reader's other forms)."""

    def __init__(self, group):
        self.group, self.attrs = group, dict(group.attrs)

    def read(self, name: str) -> np.ndarray:
        return np.asarray(self.group[name][...])


class _DirectReader:
    """A local artifact read without zarr's API: attributes and array metadata from the group's zarr.json
    (consolidated, as zarr reads them), and each array in the direct writer's form (one chunk, bytes + zstd,
    the default fill value) from its chunk file; an array in any other form is read through zarr. ~0.2 ms an
    array against ~2 ms through zarr's event loop."""

    def __init__(self, path: Path):
        self.path = path
        meta = json.loads((path / "zarr.json").read_bytes())
        if meta.get("node_type") != "group" or meta.get("zarr_format") != 3:
            raise ValueError("not a Zarr v3 group")
        self.attrs = meta["attributes"]
        consolidated = meta.get("consolidated_metadata") or {}
        self._members = consolidated.get("metadata") or {}
        self._zarr = None

    def read(self, name: str) -> np.ndarray:
        meta = self._members.get(name)
        dtype = _direct_form(meta)
        if dtype is None:
            if self._zarr is None:
                self._zarr = _ZarrReader(zarr.open_group(store=str(self.path), mode="r", zarr_format=3))
            return self._zarr.read(name)
        shape = tuple(meta["shape"])
        chunk = self.path / name / _chunk_name(len(shape))
        try:
            data = chunk.read_bytes() if all(shape) else None
        except FileNotFoundError:
            data = None
        if data is None:
            return np.zeros(shape, dtype)  # the fill value: zarr writes no chunk that holds only it
        import numcodecs

        raw = numcodecs.Zstd().decode(data)
        if len(raw) != int(np.prod(shape)) * dtype.itemsize:
            raise ValueError(f"chunk {chunk} holds {len(raw)} bytes, not {int(np.prod(shape)) * dtype.itemsize}")
        # bytearray: a writable array, as zarr returns
        return np.frombuffer(bytearray(raw), dtype.newbyteorder("<")).reshape(shape).astype(dtype, copy=False)


def _is_file(path: str) -> bool:
    """Path.is_file on a string: False where nothing (or no folder) is there; other errors (a permission
    problem) are raised, not read as a missing array."""
    try:
        return stat.S_ISREG(os.stat(path).st_mode)
    except (FileNotFoundError, NotADirectoryError):
        return False


class LocalFiles:
    """A store in a local folder. An artifact is written into a dot-named temp folder beside its final name
    and renamed into place: atomic on one POSIX filesystem."""

    url = False

    def __init__(self, root: str | os.PathLike):
        self.root = Path(root).expanduser().absolute()
        self._root_str = str(self.root)

    def location(self, *parts: str) -> Path:
        """What the user sees for parts under the root (a Path here)."""
        return self.root.joinpath(*parts)

    def probe(self, name: str) -> None:
        self.root.mkdir(parents=True, exist_ok=True)
        (self.root / name).write_bytes(b"")
        (self.root / name).unlink()

    def read_bytes(self, rel: str) -> bytes:
        # plain strings, not pathlib: a cached run's plan reads one zarr.json per task (thousands)
        with open(os.path.join(self._root_str, rel), "rb") as f:
            return f.read()

    def write_small(self, rel: str, data: bytes) -> None:
        tmp = self.root / f"{rel}.{uuid.uuid4().hex}"
        tmp.write_bytes(data)
        os.replace(tmp, self.root / rel)

    def folders(self, path: str | None = None) -> list[str]:
        """Sub-folders of `path` (the root when None), as paths this backend takes back."""
        return [e.path for e in os.scandir(str(self.root) if path is None else path) if e.is_dir()]

    def newest_mtime(self, path: str) -> float | None:
        return max([os.stat(path).st_mtime] + [os.stat(os.path.join(d, f)).st_mtime
                                               for d, _, files in os.walk(path) for f in files])

    def rmtree(self, path: str) -> None:
        shutil.rmtree(path, ignore_errors=True)

    def work_dir(self, stage: str, key: str) -> Path | None:
        path = self.root / WORK_DIR / stage / key
        path.mkdir(parents=True, exist_ok=True)
        return path

    def drop_work_dir(self, stage: str, key: str) -> None:
        shutil.rmtree(self.root / WORK_DIR / stage / key, ignore_errors=True)

    @contextlib.contextmanager
    def work_lock(self, stage: str, key: str):
        """Exclusive use of (stage, key)'s work dir across processes: an flock on `<store>/.locks/<stage>/<key>`,
        a file that is kept (removing a lock file races with its next taker) and holds nothing."""
        try:
            import fcntl
        except ImportError:  # no flock (Windows): one run per store there
            yield
            return
        path = self.root / LOCK_DIR / stage / key
        path.parent.mkdir(parents=True, exist_ok=True)
        with open(path, "a") as handle:
            fcntl.flock(handle, fcntl.LOCK_EX)
            try:
                yield
            finally:
                fcntl.flock(handle, fcntl.LOCK_UN)

    def exists(self, stage: str, key: str) -> bool:
        return (self.root / stage / key / "zarr.json").is_file()

    def publish(self, stage: str, key: str, output: StageOutput, attrs: dict[str, Any]) -> Path:
        final = self.root / stage / key
        final.parent.mkdir(parents=True, exist_ok=True)
        tmp = final.parent / f"{TMP_PREFIX}{key}-{uuid.uuid4().hex}"
        try:
            _write_group(str(tmp), output, attrs)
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

    def open_reader(self, stage: str, key: str) -> "_DirectReader":
        return _DirectReader(self.root / stage / key)

    def missing_arrays(self, stage: str, key: str, names: list[str]) -> list[str]:
        """Arrays of a complete-looking artifact whose metadata is not there (one stat each)."""
        path = os.path.join(self._root_str, stage, key)  # plain strings: one stat per array of thousands of tasks
        return [name for name in names if not _is_file(os.path.join(path, name, "zarr.json"))]

    def move_aside(self, stage: str, key: str, target: str) -> Path | None:
        final = self.root / stage / key
        try:
            os.rename(final, final.parent / target)
        except FileNotFoundError:
            return None
        return final.parent / target


class FsspecFiles:
    """A store under an fsspec URL. The artifact's bytes are built in a local temp folder, uploaded under a
    dot-named temp prefix and then moved file by file to the final prefix, the group's own `zarr.json` last:
    an artifact "exists" once that file is there (on an object store the move is a copy then a delete per
    object, not one atomic rename)."""

    url = True

    def __init__(self, root: str, storage_options: dict):
        import fsspec

        self.storage_options = storage_options
        self.fs, path = fsspec.core.url_to_fs(str(root), **storage_options)
        self.base = path.rstrip("/")
        self.root = self.fs.unstrip_protocol(self.base)
        protocols = self.fs.protocol if isinstance(self.fs.protocol, tuple) else (self.fs.protocol,)
        self.local_fs = "file" in protocols  # folders must exist before files go in

    def path(self, *parts: str) -> str:
        """The backend's own path (no protocol) of parts under the root."""
        return "/".join([self.base, *parts])

    def location(self, *parts: str) -> str:
        return self.fs.unstrip_protocol(self.path(*parts))

    def probe(self, name: str) -> None:
        self.fs.makedirs(self.base, exist_ok=True)
        self.fs.pipe_file(self.path(name), b"")
        self.fs.rm_file(self.path(name))

    def read_bytes(self, rel: str) -> bytes:
        return self.fs.cat_file(self.path(rel))

    def write_small(self, rel: str, data: bytes) -> None:
        self.fs.pipe_file(self.path(rel), data)

    def folders(self, path: str | None = None) -> list[str]:
        return [e["name"] for e in self.fs.ls(self.base if path is None else path, detail=True)
                if e.get("type") == "directory"]

    def newest_mtime(self, path: str) -> float | None:
        stamps = []
        for info in self.fs.find(path, detail=True).values():
            for field in ("mtime", "LastModified", "updated", "created"):
                value = info.get(field)
                if value is not None:
                    stamps.append(value.timestamp() if hasattr(value, "timestamp") else float(value))
                    break
        return max(stamps) if stamps else None

    def rmtree(self, path: str) -> None:
        try:
            self.fs.rm(path, recursive=True)
        except FileNotFoundError:
            pass

    def work_dir(self, stage: str, key: str) -> None:
        return None  # a task on an object store starts over

    def drop_work_dir(self, stage: str, key: str) -> None:
        pass

    def work_lock(self, stage: str, key: str):
        return contextlib.nullcontext()  # no work dir to share

    def exists(self, stage: str, key: str) -> bool:
        return self.fs.isfile(self.path(stage, key, "zarr.json"))

    def publish(self, stage: str, key: str, output: StageOutput, attrs: dict[str, Any]) -> str:
        tmp = self.path(stage, f"{TMP_PREFIX}{key}-{uuid.uuid4().hex}")
        final = self.path(stage, key)
        try:
            with tempfile.TemporaryDirectory(prefix="reachfcn-artifact-") as local:
                _write_group(local, output, attrs)
                files = sorted(os.path.relpath(os.path.join(d, f), local)
                               for d, _, names in os.walk(local) for f in names)
                for rel in files:
                    self._put(os.path.join(local, rel), f"{tmp}/{rel.replace(os.sep, '/')}")
            if self.exists(stage, key):
                self.rmtree(tmp)  # another run finished it first: same bytes by construction
                return self.location(stage, key)
            # The group's own zarr.json last: until it is there the artifact does not exist.
            ordered = [rel for rel in files if rel != "zarr.json"] + ["zarr.json"]
            for rel in ordered:
                rel = rel.replace(os.sep, "/")
                if self.local_fs:
                    self.fs.makedirs(os.path.dirname(f"{final}/{rel}"), exist_ok=True)
                self.fs.mv(f"{tmp}/{rel}", f"{final}/{rel}")
            self.rmtree(tmp)
        except BaseException:
            self.rmtree(tmp)
            raise
        return self.location(stage, key)

    def _put(self, local: str, remote: str) -> None:
        if self.local_fs:
            self.fs.makedirs(os.path.dirname(remote), exist_ok=True)
        self.fs.put_file(local, remote)

    def open_reader(self, stage: str, key: str) -> _ZarrReader:
        from zarr.storage import FsspecStore

        store = FsspecStore.from_url(self.location(stage, key), storage_options=self.storage_options or None,
                                     read_only=True)
        return _ZarrReader(zarr.open_group(store=store, mode="r", zarr_format=3))

    def missing_arrays(self, stage: str, key: str, names: list[str]) -> list[str]:
        # one request per array on an object store; and zarr.json is moved into place last here, so its
        # presence already says the arrays are
        return []

    def move_aside(self, stage: str, key: str, target: str) -> str | None:
        final = self.path(stage, key)
        try:
            self.fs.rm_file(f"{final}/zarr.json")  # first: the artifact stops existing at once
        except FileNotFoundError:
            return None
        try:
            self.fs.mv(final, self.path(stage, target), recursive=True)
        except FileNotFoundError:
            pass
        return self.location(stage, target)


class Store:
    """The artifacts of one `store.root`: the same protocol (marker, temp leftovers, atomic writes, checked
    reads, quarantine) over a local folder (LocalFiles) or an fsspec URL (FsspecFiles)."""

    def __init__(self, root: str | os.PathLike, storage_options: dict | None = None, cache_scope: str | None = None):
        # cache_scope (a run's id): verified arrays are shared between the reads of that scope (_ArrayCache)
        self.cache_scope = cache_scope
        self.url = is_url(root)
        self.storage_options = dict(storage_options or {})
        self.files = FsspecFiles(str(root), self.storage_options) if self.url else LocalFiles(root)
        self.root: Path | str = self.files.root

    # ---------------------------------------------------------------- paths

    def path(self, stage: str, key: str) -> Path | str:
        """The artifact's location: a local Path, or a full URL for an fsspec store."""
        return self.files.location(stage, key)

    def __repr__(self) -> str:
        return f"Store({str(self.root)!r})"

    # ---------------------------------------------------------------- setup

    def prepare(self, clean_tmp_after_s: float | None = 3600.0) -> None:
        """Create the root, or fail now (before any task runs) with the culprit named; check the store's
        format marker (write it into a new store); remove temp leftovers older than clean_tmp_after_s."""
        try:
            self.files.probe(f".probe-{uuid.uuid4().hex}")
        except Exception as err:  # OSError locally; fsspec backends raise their own types
            raise StoreError(f"store.root={str(self.root)!r} is not writable: {err}") from err
        self._check_marker()
        if clean_tmp_after_s is not None:
            self.clean_tmp(clean_tmp_after_s)

    def _read_bytes(self, rel: str) -> bytes | None:
        try:
            return self.files.read_bytes(rel)
        except (FileNotFoundError, NotADirectoryError):  # the latter: a file where a folder should be
            return None

    def _check_marker(self) -> None:
        raw = self._read_bytes(MARKER)
        if raw is None:
            self.files.write_small(MARKER, json.dumps({"store_format": STORE_FORMAT}).encode())
            return
        try:
            found = json.loads(raw).get("store_format")
        except (ValueError, AttributeError):
            found = "unreadable"
        if found != STORE_FORMAT:
            raise StoreError(f"store.root={str(self.root)!r} holds a store of format {found!r} ({MARKER}); this "
                             f"version reads format {STORE_FORMAT}: use a new store.root or delete the old store")

    def clean_tmp(self, older_than_s: float) -> list[str]:
        """Remove temp leftovers (`.tmp-*` of killed runs) older than older_than_s; returns what went.
        Age keeps a concurrent run's work in progress safe (a temp folder lives for one write)."""
        removed, now = [], time.time()
        for stage_dir in self._folders(None):
            if os.path.basename(stage_dir).startswith("."):
                continue
            for entry in self._folders(stage_dir):
                if not os.path.basename(entry).startswith(TMP_PREFIX):
                    continue
                mtime = self._mtime(entry)
                if mtime is not None and now - mtime > older_than_s:
                    self.files.rmtree(entry)
                    removed.append(entry)
        return removed

    def _folders(self, path: str | None) -> list[str]:
        try:
            return self.files.folders(path)
        except (FileNotFoundError, NotADirectoryError):
            return []

    def _mtime(self, path: str) -> float | None:
        """Newest modification time under path (None when the backend does not say)."""
        try:
            return self.files.newest_mtime(path)
        except (OSError, ValueError, TypeError):
            return None

    # ---------------------------------------------------------------- resumable work

    def work_dir(self, stage: str, key: str) -> Path | None:
        """A local folder kept for (stage, key) until its artifact is written: a task keeps work there that
        a later run with the same key may pick up (training checkpoints). None on an object store (a task
        there starts over). Under `.work/`, which no artifact check reads."""
        return self.files.work_dir(stage, key)

    def drop_work_dir(self, stage: str, key: str) -> None:
        self.files.drop_work_dir(stage, key)

    def work_lock(self, stage: str, key: str):
        """A context in which this process alone uses (stage, key)'s work dir (runs sharing a store wait)."""
        return self.files.work_lock(stage, key)

    # ---------------------------------------------------------------- artifacts

    def exists(self, stage: str, key: str) -> bool:
        return self.files.exists(stage, key)

    def write(self, stage: str, key: str, output: StageOutput, attrs: dict[str, Any]) -> Path | str:
        """Write to a dot-named temp group beside the final one, then rename (or move) it into place."""
        return self.files.publish(stage, key, output, attrs)

    def open(self, stage: str, key: str, check: bool = True) -> ArtifactView:
        """Read access. Every array is checked against its recorded checksum when it is loaded (check=True):
        a task never computes from altered bytes (CorruptArtifact names the artifact and the array)."""
        path = self.path(stage, key)
        if not self.exists(stage, key):
            raise StoreError(f"artifact {stage}/{key} is not in the store {self.root}")
        try:
            reader = self.files.open_reader(stage, key)  # local files: read directly; a remote store: through zarr
            attrs, read = dict(reader.attrs), reader.read
        except Exception as err:
            raise CorruptArtifact(f"artifact {path} is unreadable ({type(err).__name__}: {err})") from err
        if attrs.get("store_format") != STORE_FORMAT:
            raise StoreError(f"artifact {path} was written with store format {attrs.get('store_format')!r}; "
                             f"this version reads format {STORE_FORMAT}: use a new store.root or delete it")
        checksums = attrs.get("checksums")
        if not isinstance(checksums, dict):
            raise CorruptArtifact(f"artifact {path} has no checksums attribute")
        names = sorted(checksums)

        def load(name: str) -> np.ndarray:
            cache_key = (self.cache_scope, str(self.root), stage, key, name, checksums[name])
            use_cache = check and self.cache_scope is not None  # unchecked reads (verify, audit) see the disk
            cached = _ARRAYS.get(cache_key) if use_cache else None
            if cached is not None:  # verified when it was first read; artifacts never change under a key
                return cached
            try:
                array = read(name)
            except Exception as err:  # zarr/codec errors on bad bytes take many types
                raise CorruptArtifact(f"artifact {path}: array {name!r} is unreadable "
                                      f"({type(err).__name__}: {err})") from err
            if check and array_checksum(array) != checksums[name]:
                raise CorruptArtifact(f"artifact {path}: array {name!r} does not match its recorded checksum "
                                      "(altered or truncated)")
            if use_cache:
                _ARRAYS.put(cache_key, array)
            return array

        return ArtifactView(stage, key, attrs, load, names)

    def verify(self, stage: str, key: str) -> list[str]:
        """Names of the arrays whose bytes no longer match their recorded checksum."""
        view = self.open(stage, key, check=False)
        bad = []
        for name, expected in view.attrs["checksums"].items():
            try:
                if array_checksum(view[name]) != expected:
                    bad.append(name)
            except CorruptArtifact:  # unreadable chunk or missing node: as bad as an altered one
                bad.append(name)
        return bad

    def check(self, stage: str, key: str) -> list[str] | None:
        """The cheap completeness check of a cached artifact, reading no array: None when it does not exist,
        else what is wrong with it ([] when it looks complete). Reads the group's zarr.json alone (no zarr
        machinery: ~0.1 ms against ~2 ms for opening the group) and, on a local store, stats each array's
        metadata file. The `checksums` attribute is the completion marker: it is written last, into a group
        that appears under its final name only when complete (see `write`). Altered or truncated chunks
        are not seen here: `problems(full=True)` re-hashes the arrays. An incompatible store format raises
        StoreError, as in `open`."""
        raw = self._read_bytes(f"{stage}/{key}/zarr.json")
        if raw is None:
            return None
        path = self.path(stage, key)
        try:
            meta = json.loads(raw)
            attrs = meta["attributes"] if meta.get("node_type") == "group" and meta.get("zarr_format") == 3 else None
        except (ValueError, KeyError, AttributeError, TypeError) as err:
            return [f"artifact {path} is unreadable ({type(err).__name__}: {err})"]
        if not isinstance(attrs, dict):
            return [f"artifact {path} is not a Zarr v3 group with attributes"]
        if attrs.get("store_format") != STORE_FORMAT:
            raise StoreError(f"artifact {path} was written with store format {attrs.get('store_format')!r}; "
                             f"this version reads format {STORE_FORMAT}: use a new store.root or delete it")
        found = []
        if attrs.get("stage") not in (None, stage) or attrs.get("key") not in (None, key):
            found.append(f"attrs name {attrs.get('stage')}/{attrs.get('key')}, not {stage}/{key}")
        checksums = attrs.get("checksums")
        if not isinstance(checksums, dict):
            return found + [f"artifact {path} has no checksums attribute"]
        found += [f"array {name!r} is missing" for name in self.files.missing_arrays(stage, key, sorted(checksums))]
        return found

    def problems(self, stage: str, key: str, full: bool) -> list[str]:
        """What is wrong with an existing artifact ([] when sound). Always reads its metadata (cheap: one
        small JSON); `full` also re-hashes every array. An incompatible store format raises StoreError:
        that artifact is not corrupt, it belongs to another version."""
        try:
            view = self.open(stage, key, check=False)
        except CorruptArtifact as err:
            return [str(err)]
        found = []
        if view.attrs.get("stage") not in (None, stage) or view.attrs.get("key") not in (None, key):
            found.append(f"attrs name {view.attrs.get('stage')}/{view.attrs.get('key')}, not {stage}/{key}")
        if full:
            found += [f"array {name!r} does not match its checksum" for name in self.verify(stage, key)]
        return found

    def quarantine(self, stage: str, key: str) -> Path | str | None:
        """Move a corrupt artifact aside to a dot-named sibling (no longer an artifact, kept for inspection);
        None when it was already gone (another run moved it)."""
        return self.files.move_aside(stage, key, f"{CORRUPT_PREFIX}{key}-{uuid.uuid4().hex}")
