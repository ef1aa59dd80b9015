"""Keys change with exactly the config that a stage reads (and with its inputs' keys)."""
import pytest

import pipeline.stages  # noqa: F401
from pipeline.layout import build_tasks
from tests.conftest import compose_config

STAGES = ["scene", "grasps", "ik", "prune", "plan_check", "reference", "render", "encode", "path", "train", "evaluate"]


def _keys(overrides):
    tasks = build_tasks(compose_config(["+experiment=smoke", *overrides]))
    return {(t.stage, t.labels["split"], t.labels["scene"]): t.key for t in tasks}


def _changed(a, b):
    """The stages with a task whose key differs, or that has a task in one graph only."""
    return sorted({k[0] for k in a.keys() | b.keys() if a.get(k) != b.get(k)})


@pytest.fixture(scope="module")
def base():
    return _keys([])


def test_graph_has_every_stage_per_scene_plus_aggregates(base):
    tasks = build_tasks(compose_config(["+experiment=smoke"]))
    counts = {s: sum(1 for t in tasks if t.stage == s) for s in STAGES}
    # train, val, test scenes; reference labels for the val and test scenes only
    assert counts == {**{s: 6 + 1 + 3 for s in STAGES[:9] if s != "reference"}, "reference": 1 + 3, "train": 1,
                      "evaluate": 1}
    roles = [t.labels["role"] for t in tasks if t.stage == "scene"]
    assert roles == ["train"] * 6 + ["val"] * 1 + ["test"] * 3
    scenes = [t for t in tasks if t.stage == "scene"]
    assert [t.params["index"] for t in scenes if t.labels["role"] != "test"] == list(range(7))  # val follows train
    assert len({t.key for t in tasks}) == len(tasks)


def test_same_config_same_keys(base):
    assert _keys([]) == base


def test_max_epochs_touches_train_and_evaluate_only(base):
    assert _changed(base, _keys(["train.max_epochs=3"])) == ["evaluate", "train"]


def test_max_proposals_spares_scene_and_render(base):
    assert _changed(base, _keys(["grasps.max_proposals=50"])) == sorted(
        ["grasps", "ik", "prune", "plan_check", "reference", "encode", "path", "train", "evaluate"])


def test_planner_step_touches_labels_and_after(base):
    assert _changed(base, _keys(["planner.max_joint_step=0.1"])) == ["encode", "evaluate", "plan_check", "reference",
                                                                     "train"]


def test_collision_checker_choice_spares_reference_labels_and_prune(base):
    # prune and the reference stage always run the exact checker (the fast one gives the same labels),
    # so collision=exact leaves them cached
    assert _changed(base, _keys(["collision=exact"])) == ["encode", "evaluate", "plan_check", "train"]


def test_a_setting_a_stage_does_not_use_leaves_its_key():
    # prune vs the fast checker's settings
    assert "prune" not in _changed(_keys([]), _keys(["collision.sdf_spacing=0.02"]))
    assert _changed(_keys([]), _keys(["collision.sdf_spacing=0.02"])) == ["encode", "evaluate", "plan_check", "train"]
    # depth_snap vs `collision`: no checker, so no label changes
    depth = _keys(["planner=depth_snap"])
    assert _changed(depth, _keys(["planner=depth_snap", "collision=exact"])) == []
    assert _changed(depth, _keys(["planner=depth_snap", "collision.sdf_spacing=0.02"])) == []
    # ik_any_free vs planner.max_joint_step: no path, the goal configuration alone
    free = _keys(["planner=ik_any_free"])
    assert _changed(free, _keys(["planner=ik_any_free", "planner.max_joint_step=0.1"])) == []
    # snap vs `ik`: it reads the ik artifact (whose key has ik's settings), not the settings themselves
    snap, snap_ik = _keys([]), _keys(["ik.restarts=4"])
    assert "ik" in _changed(snap, snap_ik)


def test_baselines_touch_train_and_evaluate_only(base):
    # the context-free baseline reads no path channels (no path tasks); its twin with them shares the default's
    assert _changed(base, _keys(["baseline=context_free"])) == ["evaluate", "path", "train"]
    assert _changed(base, _keys(["baseline=context_free_path"])) == ["evaluate", "train"]
    # the depth-blanked baseline's path channels see the blanked depth; the seed's model reads none
    assert _changed(base, _keys(["baseline=blind"])) == ["evaluate", "path", "train"]
    assert _changed(base, _keys(["model=vgg16_fcn"])) == ["evaluate", "path", "train"]


def test_path_channels_are_per_scene_and_shared_by_models_that_read_them_alike(base):
    def path_keys(*overrides):
        return {k: v for k, v in _keys(list(overrides)).items() if k[0] == "path"}

    default = path_keys()
    assert len(default) == 6 + 1 + 3
    # the per-pixel twin, another width, a replicate: the same path channels, only training differs
    for overrides in (["baseline=context_free_path"], ["model.width=0.125"], ["+train.replicate=1"]):
        assert path_keys(*overrides) == default, overrides
    # their own settings, and the labels' planner (which they do not read) does not
    assert path_keys("model.path_clearance=false") != default
    assert not set(path_keys("model.path_samples=16").values()) & set(default.values())
    # 32 samples a path is the default model's (conf/model/fcn_pixel.yaml, session 27); 8, the old default, is not
    assert path_keys("model.path_samples=32") == default
    assert not set(path_keys("model.path_samples=8").values()) & set(default.values())
    # hole filling: its own keys when on; off (0) is the key of the runs made before the option
    assert not set(path_keys("+model.path_hole_window=9").values()) & set(default.values())
    assert path_keys("+model.path_hole_window=0") == default
    # the image points (a fourth group): their own keys when on, the old keys off
    assert not set(path_keys("model.path_points=true").values()) & set(default.values())
    assert path_keys("model.path_points=false") == default
    # the gripper's own sphere fit: its own keys when on, the old keys off
    assert not set(path_keys("+model.path_hand_protrusion=0.01").values()) & set(default.values())
    assert path_keys("+model.path_hand_protrusion=0") == default
    assert path_keys("planner.max_joint_step=0.1") == default
    # models without path channels have no path tasks, and train reads no path artifact
    assert path_keys("model=vgg16_fcn") == {} and path_keys("model.path_channels=false") == {}
    tasks = build_tasks(compose_config(["+experiment=smoke"]))
    train = next(t for t in tasks if t.stage == "train")
    assert sum(1 for name in train.inputs if name.startswith("path@")) == 6 + 1
    evaluate = next(t for t in tasks if t.stage == "evaluate")
    assert sum(1 for name in evaluate.inputs if name.startswith("path@")) == 3 + 1


def test_render_backend_touches_render_and_after(base):
    assert _changed(base, _keys(["render=raycast"])) == ["encode", "evaluate", "path", "render", "train"]


def test_evaluate_threshold_touches_evaluate_only(base):
    assert _changed(base, _keys(["evaluate.threshold=0.6"])) == ["evaluate"]
    assert _changed(base, _keys(["evaluate.target_safety=0.9"])) == ["evaluate"]


def test_more_train_scenes_keeps_existing_scene_keys(base):
    more = _keys(["scene.n_train=8"])
    for k, v in base.items():
        # train position 6 was the validation scene (val-pool objects); with 8 training scenes it is one of them
        if k[0] not in ("train", "evaluate") and not (k[1] == "train" and k[2] == 6):
            assert more[k] == v
    assert more[("scene", "train", 6)] != base[("scene", "train", 6)]


def test_store_root_and_executor_never_enter_keys(base):
    assert _keys(["executor=processes", "progress=false"]) == base


def test_seed_changes_scenes(base):
    assert "scene" in _changed(base, _keys(["seed=1"]))


def test_mixed_reuses_single_environment_keys():
    def per_scene_keys(experiment):
        tasks = build_tasks(compose_config([f"+experiment={experiment}", "scene.n_train=3", "scene.n_val=1", "scene.n_test=2"]))
        return {t.key for t in tasks if t.labels["split"] is not None}, tasks

    tabletop, _ = per_scene_keys("tabletop_mugs")
    box, _ = per_scene_keys("box_mugs")
    mixed, tasks = per_scene_keys("mixed_mugs")
    assert mixed == tabletop | box and not tabletop & box
    scenes = [t for t in tasks if t.stage == "scene"]
    assert len(scenes) == 2 * (3 + 1 + 2)
    assert sorted(t.labels["scene"] for t in scenes if t.labels["split"] == "train") == list(range(8))  # positions unique per split (train, then val)
    assert {t.labels["environment"] for t in scenes} == {"tabletop", "box"}


def test_train_replicate_retrains_only(base):
    # +train.replicate=N is absent from the default config: default keys stay, a replicate gets its own
    assert _changed(base, _keys(["+train.replicate=1"])) == ["evaluate", "train"]
    assert _keys(["+train.replicate=1"]) != _keys(["+train.replicate=2"])


def test_bad_train_replicate_is_refused_naming_the_key():
    from pipeline.validate import validate_config

    with pytest.raises(Exception, match="train.replicate"):
        validate_config(compose_config(["+experiment=smoke", "+train.replicate=-1"]))


def test_train_keep_best_retrains_only_and_bad_values_are_named():
    from pipeline.validate import validate_config

    base = _keys([])
    assert _changed(base, _keys(["+train.keep_best=val_loss"])) == ["evaluate", "train"]
    with pytest.raises(Exception, match="train.keep_best must be one of val_loss"):
        validate_config(compose_config(["+experiment=smoke", "+train.keep_best=loss"]))
    with pytest.raises(Exception, match="train.keep_best needs validation scenes"):
        validate_config(compose_config(["+experiment=smoke", "+train.keep_best=val_accuracy", "scene.n_val=0"]))
    assert _changed(base, _keys(["+train.keep_best=val_loss", "+train.patience=3"])) == ["evaluate", "train"]
    with pytest.raises(Exception, match="train.patience needs train.keep_best"):
        validate_config(compose_config(["+experiment=smoke", "+train.patience=3"]))
    with pytest.raises(Exception, match="train.patience must be an integer >= 1"):
        validate_config(compose_config(["+experiment=smoke", "+train.keep_best=val_loss", "+train.patience=0"]))


def test_the_reason_loss_gives_train_the_label_reasons_and_touches_train_and_evaluate_only(base):
    tasks = build_tasks(compose_config(["+experiment=smoke", "+train.reason_weight=0.1"]))
    (train,) = [t for t in tasks if t.stage == "train"]
    read = {name.split("/")[0] for name in train.inputs}
    assert _changed(base, _keys(["+train.reason_weight=0.1"])) == ["evaluate", "train"]
    (default,) = [t for t in build_tasks(compose_config(["+experiment=smoke"])) if t.stage == "train"]
    # the default model reads the IK solutions and the path stage's channels, not the reasons
    default_read = {name.split("/")[0] for name in default.inputs}
    assert default_read == {"encode@train", "encode@val", "grasps@train", "grasps@val", "ik@train", "ik@val",
                            "path@train", "path@val"}
    assert read == default_read | {"plan_check@train"}
    seed_inputs = ["model.ik_channels=false", "model.path_channels=false"]
    (seed,) = [t for t in build_tasks(compose_config(["+experiment=smoke", *seed_inputs, "+train.reason_weight=0.1"]))
               if t.stage == "train"]
    assert {name.split("/")[0] for name in seed.inputs} == {"encode@train", "encode@val", "grasps@train",
                                                            "plan_check@train"}


def test_path_points_need_the_path_channels_and_reach_the_model_config():
    from components.learn.train import model_config_for
    from pipeline.stages import train_params_from_config
    from pipeline.validate import validate_config

    with pytest.raises(Exception, match="model.path_points=true needs model.path_channels=true"):
        validate_config(compose_config(["+experiment=smoke", "model.path_points=true", "model.path_channels=false"]))
    config = compose_config(["+experiment=smoke", "model.path_points=true"])
    validate_config(config)
    params = train_params_from_config({k: config[k] for k in ("model", "train", "loss")})
    assert model_config_for(params, 44)["path_points"] == 8  # 2 for each of the path's 4 parts
    twin = compose_config(["+experiment=smoke", "model.path_points=true", "baseline=context_free_path"])
    assert "path_points" not in model_config_for(train_params_from_config({k: twin[k] for k in ("model", "train", "loss")}), 44)
