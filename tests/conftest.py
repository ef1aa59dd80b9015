import os
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
CONF = ROOT / "conf"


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
