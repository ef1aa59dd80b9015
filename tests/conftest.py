import os
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
CONF = ROOT / "conf"


def in_process(overrides) -> list[str]:
    """A test pipeline's overrides with `executor=sync` added unless they set the executor: the tiny DAG's
    tasks then run in the pipeline process itself. The default executor starts a worker process a core, each
    importing torch and the stages (~10 CPU-seconds a run on top of ~25), which on CI's two cores is most of
    the cost of the tests that only check keys, caching, labels or files. The executors are tested where they
    are the point: tests/pipeline/test_engine.py, test_faults.py (a killed run, a killed worker),
    test_distributed.py and the smoke DAG's own run (tests/test_smoke_dag.py)."""
    overrides = list(overrides)
    if any(o.lstrip("+~").startswith(("executor=", "executor.")) for o in overrides):
        return overrides
    return [*overrides, "executor=sync"]


def compose_config(overrides: list[str], store_root: str = "/tmp/reachfcn-unused-store") -> dict:
    """The plain config `python -m pipeline <overrides>` would run with."""
    from pipeline.schema import compose_config as compose

    return compose([*overrides, f"store.root={store_root}"], CONF)


@pytest.fixture
def smoke_config(tmp_path):
    return compose_config(["+experiment=smoke"], store_root=str(tmp_path / "store"))


def manifest_schema_errors(path: Path) -> list[str]:
    """What is wrong with a manifest.json against docs/manifest.schema.json ([] when it validates)."""
    import json

    import jsonschema

    schema = json.loads((ROOT / "docs" / "manifest.schema.json").read_text())
    validator = jsonschema.Draft202012Validator(schema)
    return [f"{path}: {'/'.join(map(str, e.absolute_path))}: {e.message}"
            for e in validator.iter_errors(json.loads(Path(path).read_text()))]


def pytest_sessionfinish(session, exitstatus):
    """Every manifest.json that the tests' runs wrote validates against the documented schema. Under pytest-xdist
    the controller checks them all (its base temp holds each worker's), the workers none."""
    if hasattr(session.config, "workerinput"):
        return
    factory = getattr(session.config, "_tmp_path_factory", None)
    if factory is None:
        return
    try:
        base = factory.getbasetemp()
    except Exception:
        return
    errors = [e for path in sorted(Path(base).rglob("manifest.json")) for e in manifest_schema_errors(path)]
    if errors:
        print("\nmanifest.json files that do not validate against docs/manifest.schema.json:\n  "
              + "\n  ".join(errors[:20]))
        session.exitstatus = 1


# The files whose pipeline runs make most of the suite's time (seconds on CI's two cores, session 26), heaviest
# first. Under `-n 2 --dist loadfile` each file goes whole to the next free worker in collection order, so a
# heavy file collected last leaves the other worker idle for minutes; starting with them ends both together.
HEAVY_FILES = (
    "tests/pipeline/test_faults.py",  # ~220 s
    "tests/pipeline/test_distributed.py",  # ~100 s
    "tests/pipeline/test_bad_input.py",  # ~95 s
    "tests/pipeline/test_noise_recompute.py",  # ~90 s
    "tests/test_smoke_dag.py",  # ~80 s
    "tests/pipeline/test_sweep.py",  # ~75 s
    "tests/pipeline/test_planners_dag.py",  # ~65 s
    "tests/components/collision/test_fast.py",  # ~65 s
    "tests/pipeline/test_viz.py",  # ~60 s
)


def pytest_collection_modifyitems(session, config, items):
    rank = {name: i for i, name in enumerate(HEAVY_FILES)}

    def file_rank(item) -> int:
        path = Path(str(item.fspath)).resolve()
        try:
            name = path.relative_to(ROOT).as_posix()
        except ValueError:
            return len(rank)
        return rank.get(name, len(rank))

    items.sort(key=file_rank)  # stable: every other file, and the tests within a file, keep their order
