"""The typed config schema (pipeline/schema.py): every option composes under it, each option of the groups
typed per option names its schema, and the plain config holds exactly what the YAML files set."""
from __future__ import annotations

import pytest
import yaml
from hydra.core.config_store import ConfigStore

from pipeline.schema import PER_OPTION_GROUPS, compose_config
from tests.conftest import CONF

OPTIONS = [(group, path.stem) for group in ("corpus", "environment", "camera", "render", "noise", "planner",
                                            "collision", "model", "baseline", "scale", "executor")
           for path in sorted((CONF / group).glob("*.yaml"))]
EXPERIMENTS = sorted(path.stem for path in (CONF / "experiment").glob("*.yaml"))


@pytest.mark.parametrize("group, option", OPTIONS)
def test_every_group_option_composes_under_the_schema(group, option):
    config = compose_config([f"{group}={option}", "store.root=/tmp/unused"])
    assert "???" not in repr(config)  # MISSING never reaches the plain config


@pytest.mark.parametrize("experiment", EXPERIMENTS)
def test_every_experiment_composes_under_the_schema(experiment):
    config = compose_config([f"+experiment={experiment}", "store.root=/tmp/unused"])
    assert config["name"] == experiment


@pytest.mark.parametrize("group", PER_OPTION_GROUPS)
def test_each_option_of_a_per_option_group_names_its_registered_schema(group):
    registered = set(ConfigStore.instance().list(f"schema/{group}"))
    for path in sorted((CONF / group).glob("*.yaml")):
        defaults = yaml.safe_load(path.read_text()).get("defaults", [])
        assert {f"/schema/{group}@_here_": path.stem} in defaults, f"{path} does not name its schema"
        assert f"{path.stem}.yaml" in registered, f"no schema/{group}/{path.stem} in the ConfigStore"


def test_the_plain_config_holds_what_the_files_set_as_they_wrote_it():
    config = compose_config(["executor=distributed", "store.root=/tmp/unused"])
    # the schema knows every GraspParams / SnapParams field, the config holds the four / five the files set
    assert sorted(config["grasps"]) == ["friction_coefficient", "max_proposals", "n_theta", "opening"]
    assert "chunk_waypoints" not in config["planner"] and config["planner"]["name"] == "snap"
    assert "obstacles" not in config["environment"]  # a field of another environment's schema
    # numbers keep the type they were written with: a key hashes 30, not 30.0
    assert config["executor"]["connect_timeout_s"] == 30 and type(config["executor"]["connect_timeout_s"]) is int
    assert config["store"]["storage_options"] == {}  # an empty mapping the file sets stays


def test_keys_added_on_the_command_line_are_typed_too():
    config = compose_config(["+train.patience=3", "+train.keep_best=val_loss", "store.root=/tmp/unused"])
    assert config["train"]["patience"] == 3 and config["train"]["keep_best"] == "val_loss"
    from hydra.errors import ConfigCompositionException

    with pytest.raises(ConfigCompositionException):
        compose_config(["+train.patience=soon", "store.root=/tmp/unused"])


def test_composing_the_config_imports_no_torch():
    """The config schema reads the params dataclasses from torch-free modules (components/lazy.py, *_params.py): a
    fully cached run or a refused config does not pay torch's ~2 s import."""
    import subprocess
    import sys

    code = ("import sys; from pipeline.schema import compose_config; "
            "config = compose_config(['+experiment=tabletop_mugs', 'planner=snap', 'collision=fast', 'store.root=/tmp/s']); "
            "from pipeline.stages import path_channel_params; path_channel_params(config['model']); "
            "print(sorted(m for m in ('torch', 'trimesh', 'fcl') if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip().splitlines()[-1] == "[]"
