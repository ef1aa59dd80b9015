"""A finished run as the benchmarks read it: its manifest, its store, and each task's stored inputs.

Several benchmarks re-run a stage function on what a run stored (profile_stage, bench_fast_field,
ik_scene_batching, self_pairs_labels, label_repeatability, error_anatomy) or read its stored arrays by
role (precise_bn). A task opens the same way in all of them: its artifact's attrs hold the params the
stage read and its inputs' keys ("stage" or "stage@role/position" -> key), which open from the run's store."""
from __future__ import annotations

import json
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))


@dataclass(frozen=True)
class StoredTask:
    """One task of a finished run, opened from its store."""

    row: dict  # the manifest's task row: stage, key, path, split, role, scene, ...
    params: dict  # the config subtrees the stage read, as it ran
    inputs: dict[str, Any]  # input name, as the stage function takes it -> its artifact group
    artifact: Any  # the task's own artifact group


class StoredRun:
    """The manifest and store of a finished run (`<run dir>/manifest.json`, or the manifest's path)."""

    def __init__(self, run_dir: str | Path):
        from pipeline.engine.store import Store

        path = Path(run_dir)
        manifest_path = path / "manifest.json" if path.is_dir() else path
        if not manifest_path.is_file():
            raise SystemExit(f"{run_dir}: no manifest.json (not the folder of a finished run)")
        self.name = str(run_dir)
        self.manifest = json.loads(manifest_path.read_text())
        self.store = Store(self.manifest["store"])

    def rows(self, stage: str, role: str | None = None, limit: int | None = None) -> list[dict]:
        """The manifest rows of `stage` (of one role: train, val or test, where given), in scene order."""
        rows = [t for t in self.manifest["tasks"]
                if t["stage"] == stage and (role is None or t.get("role", t.get("split")) == role)]
        if not rows:
            of_role = f" of role {role!r}" if role else ""
            raise SystemExit(f"{self.name}: no {stage!r} tasks{of_role} in its manifest")
        if role is not None:
            rows.sort(key=lambda t: t["scene"])
        return rows[:limit]

    def open(self, row: dict) -> StoredTask:
        """A task's artifact, the params it ran with and its inputs, opened from the store."""
        import zarr

        artifact = zarr.open_group(row["path"], mode="r")
        attrs = dict(artifact.attrs)
        inputs = {name: self.store.open(name.split("@")[0], key) for name, key in attrs["inputs"].items()}
        return StoredTask(row=row, params=attrs["params"], inputs=inputs, artifact=artifact)

    def tasks(self, stage: str, role: str | None = None, limit: int | None = None) -> list[StoredTask]:
        return [self.open(row) for row in self.rows(stage, role, limit)]

    def artifact(self, stage: str):
        """The artifact of a stage with one task a run (train, evaluate)."""
        import zarr

        return zarr.open_group(self.rows(stage)[0]["path"], mode="r")
