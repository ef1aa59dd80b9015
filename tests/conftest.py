import os
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
CONF = ROOT / "conf"


def compose_config(overrides: list[str], store_root: str = "/tmp/reachfcn-unused-store") -> dict:
    """The plain config `python -m pipeline <overrides>` would run with."""
    from hydra import compose, initialize_config_dir
    from omegaconf import OmegaConf

    with initialize_config_dir(config_dir=str(CONF), version_base="1.3"):
        cfg = compose(config_name="config", overrides=[*overrides, f"store.root={store_root}"])
    return OmegaConf.to_container(cfg, resolve=True)


@pytest.fixture
def smoke_config(tmp_path):
    return compose_config(["+experiment=smoke"], store_root=str(tmp_path / "store"))
