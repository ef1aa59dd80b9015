"""The results report: read run manifests (one run, a multirun folder, or several) and write docs/results.md.

    python -m pipeline.report multirun/2026-12-13/15-00-00 [more dirs ...] --out docs/results.md

Every number comes from a manifest and the artifacts it names; nothing is typed in but the seed's
published figures, kept here for comparison."""
from __future__ import annotations

import argparse
import functools
import hashlib
import json
import sys
from datetime import date
from pathlib import Path

import numpy as np

from components.evaluate.breakdown import blocked_by_scene

# The seed's table (accuracy / safety in %, clean -> with sensor noise) and its train-scene counts.
SEED = {
    "tabletop_mugs": {"none": (80.5, 75.3), "kinect": (80.9, 76.4), "train": "~1500"},
    "box_mugs": {"none": (79.3, 72.3), "kinect": (78.0, 72.0), "train": "~1000"},
    "mixed_mugs": {"none": (79.4, 73.9), "kinect": (79.7, 73.9), "train": "1000 + 1000"},
    "tabletop_mugs_untargeted": {"none": (54.9, None), "train": "~1500"},
    "tabletop_bottles": {"none": (74.2, 68.5), "kinect": (74.1, 67.6), "train": "~1500"},
    "tabletop_3dnet": {"none": (80.5, 63.6), "kinect": (79.1, 59.3), "train": "~1000"},
}
# Rows with no figure of their own in the seed's table, and the row they are compared with.
ORDER = ["tabletop_mugs", "tabletop_mugs_blind", "tabletop_mugs_untargeted", "box_mugs", "mixed_mugs",
         "tabletop_bottles", "tabletop_bottles_anyfree", "tabletop_3dnet", "varied_tabletop", "varied_box"]
# The path-channel networks: with and without context dropout (the default since session 23) and an oriented
# depth patch; each pairs with the same per-pixel baselines, which have no context to add them to.
_PATH_NETWORKS = ("fcn_pixel_ik_path", "fcn_pixel_crop_ik_path", "fcn_pixel_cdrop_ik_path",
                  "fcn_pixel_crop_cdrop_ik_path")
# Model variants of a row: the full models and the two baselines they must beat.
VARIANTS = ("fcn", "fcn_pixel", "fcn_pixel_points", "fcn_pixel_scans", "fcn_pixel_points_scans", "fcn_pixel_ik",
            *_PATH_NETWORKS, "context_free", "context_free_points", "context_free_ik", "context_free_ik_path", "blind")
BASELINES = ("context_free", "blind")
# A full network's context-free baseline reads the same inputs at the proposal's pixel (point features or not),
# as long as they describe the proposal alone: the path channels read the depth image along the goal's path, so
# a per-pixel model with them sees other objects; the path-channel model's context-free baseline is the one with
# the IK channels only, and the per-pixel model with the path channels is a third baseline (PATH_TWIN_OF): the
# full model's lead over it is what the FCN's own context adds beyond that hand-made feature.
CONTEXT_FREE_OF = {"fcn_pixel_points": "context_free_points", "fcn_pixel_points_scans": "context_free_points",
                   "fcn_pixel_ik": "context_free_ik", **{n: "context_free_ik" for n in _PATH_NETWORKS}}
PATH_TWIN_OF = {n: "context_free_ik_path" for n in _PATH_NETWORKS}
VARIANT_NAMES = {"fcn": "VGG16-FCN (the seed's)", "fcn_pixel": "VGG16-FCN + pixel path",
                 "fcn_pixel_points": "VGG16-FCN + pixel path + point features",
                 "fcn_pixel_scans": "VGG16-FCN + pixel path + directional scans",
                 "fcn_pixel_points_scans": "VGG16-FCN + pixel path + point features + directional scans",
                 "fcn_pixel_ik": "VGG16-FCN + pixel path + IK solution channels",
                 "fcn_pixel_ik_path": "VGG16-FCN + pixel path + IK solution and path channels",
                 "fcn_pixel_crop_ik_path": "VGG16-FCN + pixel path + oriented depth patch + IK solution and path channels",
                 "fcn_pixel_cdrop_ik_path": "VGG16-FCN + pixel path (context dropout) + IK solution and path channels",
                 "fcn_pixel_crop_cdrop_ik_path":
                     "VGG16-FCN + pixel path + oriented depth patch (context dropout) + IK solution and path channels",
                 "context_free_points": "context-free (1x1 convs) + point features",
                 "context_free_ik": "context-free (1x1 convs) + IK solution channels",
                 "context_free_ik_path": "context-free (1x1 convs) + IK solution and path channels",
                 "context_free": "context-free (1x1 convs)", "blind": "depth blanked"}
# A verdict needs the full model this far (accuracy points) above always predicting the majority class.
MAJORITY_MARGIN = 5.0
FIGURES = {"tabletop_mugs": "Fig. 4", "box_mugs": "Fig. 5", "tabletop_bottles": "Fig. 7", "tabletop_3dnet": "Fig. 8"}


def find_manifests(paths: list[Path]) -> list[Path]:
    found = []
    for path in paths:
        if path.is_file() and path.name == "manifest.json":
            found.append(path)
        elif path.is_dir():
            found.extend(sorted(path.rglob("manifest.json")))
        else:
            raise FileNotFoundError(f"{path}: neither a manifest.json nor a folder")
    if not found:
        raise FileNotFoundError(f"no manifest.json under {', '.join(map(str, paths))}")
    return found


def _pct(value) -> str:
    return "n/a" if value is None else f"{100 * value:.1f}"


def _open(path: str):
    import zarr

    return zarr.open_group(path, mode="r")


CONF = Path(__file__).resolve().parents[1] / "conf"


@functools.lru_cache(maxsize=None)
def _conf_file(relative: str) -> dict:
    """A yaml file of the project's conf/ tree, parsed once per process ({} where absent)."""
    import yaml

    path = CONF / relative
    return (yaml.safe_load(path.read_text()) or {}) if path.is_file() else {}


def _conf_value(relative: str, dotted: str):
    """A default from the project's conf/ tree (`relative` yaml file, `dotted` key); None where absent."""
    value = _conf_file(relative)
    for part in dotted.split("."):
        if not isinstance(value, dict) or part not in value:
            return None
        value = value[part]
    return value


def _variant_order(variant: str) -> int:
    """A variant's place in the tables: VARIANTS' order, a network not listed there last."""
    return VARIANTS.index(variant) if variant in VARIANTS else len(VARIANTS)


def network_name(model: dict) -> str:
    """The architecture a run's model config describes, blanked or not (a key of VARIANT_NAMES)."""
    network = ("context_free" if model.get("arch") == "pixel_mlp"
               else "fcn_pixel" if model.get("pixel_path") else "fcn")
    for key, suffix in (("point_features", "_points"), ("scan_channels", "_scans"), ("crop_size", "_crop"),
                        ("context_dropout", "_cdrop"), ("ik_channels", "_ik"), ("path_channels", "_path")):
        if model.get(key):
            network += suffix
    return network


def training_settings(config: dict, path: bool = True) -> str:
    """The training settings a row differs by from the project's defaults, read from conf/ (focal alpha of the
    experiment's file or else conf/config.yaml, weight decay of conf/config.yaml, the corpus's own instances a
    class, the model's own context channels and pixel-path width, the rate's schedule (a run made before the key: constant); no weight average and no reason loss, which are absent there),
    as a short label; rows pair with baselines of the same settings only
    ("" for the defaults)."""
    parts = []
    train = config.get("train") or {}
    corpus = config.get("corpus") or {}
    # the experiment's own alpha where its file sets one (varied_tabletop, tabletop_3dnet: 0.5), else the project's
    experiment_alpha = _conf_value(f"experiment/{config.get('name')}.yaml", "loss.alpha") if config.get("name") else None
    default_alpha = experiment_alpha if experiment_alpha is not None else _conf_value("config.yaml", "loss.alpha")
    alpha = (config.get("loss") or {}).get("alpha", default_alpha)
    if alpha != default_alpha:
        parts.append(f"loss.alpha={alpha}")
    # the project's schedule (conf/config.yaml; absent there, and in runs made before the key: constant)
    default_schedule = _conf_value("config.yaml", "train.lr_schedule") or "constant"
    schedule = train.get("lr_schedule", "constant")
    if schedule != default_schedule:
        parts.append(f"lr {schedule}")
    ema = train.get("ema_decay", 0.0)
    if ema:
        parts.append(f"weight average {ema}")
    reason_weight = train.get("reason_weight", 0.0)
    if reason_weight:
        parts.append(f"reason loss {reason_weight:g}")
    default_weight_decay = _conf_value("config.yaml", "train.weight_decay")
    weight_decay = train.get("weight_decay", default_weight_decay)
    if weight_decay != default_weight_decay:
        parts.append(f"weight decay {weight_decay:g}")
    instances = corpus.get("instances_per_class")
    if "name" in corpus and instances != _conf_value(f"corpus/{corpus['name']}.yaml", "instances_per_class"):
        parts.append(f"{instances} instances a class")
    noise = config.get("noise") or {}
    if noise.get("name") == "kinect":  # the model at the sensor's size, then reduced to the image's (docs/noise.md)
        sensor_width = noise.get("sensor_width_px", 0)  # absent: a run made before the option, on the image itself
        if sensor_width != _conf_value("noise/kinect.yaml", "sensor_width_px"):
            parts.append("Kinect at the image's size" if sensor_width == 0 else f"Kinect sensor {sensor_width} px wide")
    model = config.get("model") or {}
    # the context dropout rate where it is on and differs from the model file's (the network's name says whether
    # it is on at all)
    dropout, file_dropout = model.get("context_dropout"), \
        (_conf_value(f"model/{model.get('name')}.yaml", "context_dropout") if "name" in model else None)
    if dropout and file_dropout and dropout != file_dropout:
        parts.append(f"context dropout {dropout:g}")
    for key, label in (("context_channels", "context channels"), ("pixel_hidden", "pixel hidden")):
        default = _conf_value(f"model/{model.get('name')}.yaml", key) if "name" in model else None
        if key in model and default is not None and model[key] != default:
            parts.append(f"{label} {model[key]}")
    # the path channels' own settings (pipeline.stages.PATH_CHANNEL_KEYS), where they differ from the default
    # model's file (conf/model/fcn_pixel.yaml: its per-pixel twin reads the same) or, absent there, from
    # PathChannelParams' defaults
    from pipeline.stages import PATH_CHANNEL_KEYS

    if path and model.get("path_channels"):
        from components.learn.path_params import PathChannelParams

        params_defaults = PathChannelParams()
        for key, field in PATH_CHANNEL_KEYS.items():
            in_file = _conf_value("model/fcn_pixel.yaml", key)
            default = in_file if in_file is not None else getattr(params_defaults, field)
            value = model.get(key, getattr(params_defaults, field))  # absent: a run made before the key
            if value != default:
                parts.append(f"path {field.replace('_', ' ')} {str(value).lower()}")
    return ", ".join(parts)


def summarise(manifest_path: Path) -> dict | None:
    manifest = json.loads(manifest_path.read_text())
    config = manifest.get("config") or {}
    metrics = manifest.get("metrics")
    if metrics is None:
        return None
    tasks = manifest["tasks"]
    label_noise = []
    for t in tasks:
        if t["stage"] == "plan_check" and t.get("split") == "test":
            value = _open(t["path"]).attrs.get("label_noise")
            if isinstance(value, dict):
                value = value.get("disagreement")
            if value is not None:
                label_noise.append(float(value))
    counts = {role: sum(1 for t in tasks if t["stage"] == "scene" and t.get("role", t.get("split")) == role)
              for role in ("train", "val", "test")}
    camera = config.get("camera", {})
    model = config.get("model") or {}
    blank_depth = bool(model.get("blank_depth", False))
    network = network_name(model)
    variant = "blind" if blank_depth else network
    experiment = manifest.get("name") or config.get("name")
    corpus = config.get("corpus") or {}
    return {
        "variant": variant, "network": network, "base": experiment.removesuffix("_blind") if blank_depth else experiment,
        "corpus": corpus.get("name"), "real_meshes": bool(corpus.get("root")),
        "manifest": str(manifest_path), "run_dir": str(manifest_path.parent),
        "experiment": experiment,
        "noise": (config.get("noise") or {}).get("name", "none"),
        "planner": (config.get("planner") or {}).get("name"),
        "blank_depth": blank_depth,
        # a per-pixel model has no convolutional body for model.width to size: None, so that it pairs with full
        # models of any width (its weights do not depend on the setting: seeds come from the data's keys)
        "image": f"{camera.get('width')}x{camera.get('height')}",
        "width": None if model.get("arch") == "pixel_mlp" else model.get("width"),
        "model_file": model.get("name"),  # conf/model/<name>.yaml, whose width is that model's default
        "epochs": (config.get("train") or {}).get("max_epochs"), "scenes": counts, "metrics": metrics,
        "replicate": int((config.get("train") or {}).get("replicate", 0) or 0),
        "training": ", ".join(p for p in (training_settings(config), older_labels(tasks)) if p),
        # the same less the path channels' settings: what a baseline that reads no path channels must share
        "training_apart_from_path": ", ".join(p for p in (training_settings(config, path=False), older_labels(tasks))
                                              if p),
        "reads_path": bool(model.get("path_channels")),
        "labels": labelled_scenes(tasks),
        "label_noise": float(np.mean(label_noise)) if label_noise else None,
        "seconds": manifest.get("seconds"), "tasks": tasks,
        "blocking": blocking_metrics(tasks),
    }


# Stage versions that changed the labels: a row made before one is named for what changed, so that it
# stands apart from today's rows. A later label change adds its (stage, first new version, name) here.
LABEL_CHANGES = (("ik", 3, "IK restarts per scene"),)  # v3: one restart sequence for every scene


def older_labels(tasks: list[dict]) -> str:
    """The names of the label changes (LABEL_CHANGES) that a run's artifacts predate, joined ("" for
    today's labels, or where the run lacks the stage or its store is gone)."""
    names = []
    for stage, since, name in LABEL_CHANGES:
        task = next((t for t in tasks if t["stage"] == stage), None)
        if task is None:
            continue
        try:
            version = int(_open(task["path"]).attrs.get("version"))
        except Exception:  # a store that is gone, or no version: the row keeps its other fields
            continue
        if version < since:
            names.append(name)
    return ", ".join(names)


def labelled_scenes(tasks: list[dict]) -> str:
    """A fingerprint of the run's labelled scenes (its plan_check keys): rows compare, pair and count as
    replicates only where they were trained and tested on the same scenes and labels."""
    keys = sorted(t["key"] for t in tasks if t["stage"] == "plan_check")
    return hashlib.sha256("\n".join(keys).encode()).hexdigest()[:16]


def blocking_metrics(tasks: list[dict]) -> dict | None:
    """"Blocked by the scene?" (components/evaluate/breakdown.py: blocked_by_scene) on a run's test proposals,
    read from its evaluate artifact."""
    task = next((t for t in tasks if t["stage"] == "evaluate"), None)
    if task is None:
        return None
    try:
        group = _open(task["path"])
        if "proposals" not in group or "reference" not in group["proposals"]:
            return None
        p = np.asarray(group["proposals/p"][...])
        reachable = np.asarray(group["proposals/reachable"][...], dtype=bool)
        reference = np.asarray(group["proposals/reference"][...], dtype=bool)
    except (OSError, KeyError, ValueError):
        return None
    return blocked_by_scene(p, reachable, reference)


def _seed_verdict(row: dict) -> tuple[str, bool | None]:
    """(text, beats) of the row against the seed's published accuracy and safety alone."""
    if row["experiment"].endswith("_untargeted"):  # an ablation: lower than the targeted row is the point
        return "ablation: compare with the targeted row", None
    seed = SEED.get(row["base"] if "base" in row else row["experiment"], {}).get(row["noise"])
    if seed is None:
        return "no seed figure", None
    accuracy, safety = 100 * row["metrics"]["accuracy"], row["metrics"]["safety"]
    safety = None if safety is None else 100 * safety
    beats_acc = accuracy > seed[0]
    beats_safety = seed[1] is None or (safety is not None and safety > seed[1])
    if beats_acc and beats_safety:
        return "beats the seed", True
    missed = [n for n, ok in (("accuracy", beats_acc), ("safety", beats_safety)) if not ok]
    return "below the seed on " + " and ".join(missed), False


def _dependent(row: dict | None) -> dict | None:
    return None if row is None else row["metrics"].get("scene_dependent")


def baseline_checks(row: dict, rows: list[dict], load=None) -> list[tuple[str, bool | None]]:
    """What a verdict needs beyond the seed's figures, each (what, holds; None = not measured): the full
    model beats its context-free and its blanked baseline (and, for a path-channel model, the per-pixel model
    with the same path channels) on the scene-dependent proposals by more than TWIN_LEVEL points (the
    replicates' spread), with the 95% interval of that lead above 0 where both runs' test proposals can be read
    (load(row) -> its proposal vectors, proposal_vectors by default) and by more than TWIN_LEVEL points at the
    thresholds each one's validation scenes chose where both recorded them, and clears the majority class by
    MAJORITY_MARGIN points."""
    load = load or proposal_vectors
    mine = _dependent(row)
    rivals = [(f"the {VARIANT_NAMES[variant]} baseline", _baseline_variant(row, variant)) for variant in BASELINES]
    twin = PATH_TWIN_OF.get(row.get("network", row.get("variant")))
    if twin is not None:
        rivals.append(("the per-pixel model with the same path channels", twin))
    checks = []
    for name, variant in rivals:
        other = find_variant(rows, row, variant)
        theirs = _dependent(other)
        what = f"beats {name} on scene-dependent proposals"
        if mine is None or theirs is None or mine.get("accuracy") is None or theirs.get("accuracy") is None:
            checks.append((what + (" (no such run)" if other is None else " (no scene-dependent proposals)"), None))
        else:
            # a lead within the replicates' spread is no finding: it must exceed TWIN_LEVEL points, and where both
            # runs' test proposals can be read, its 95% scene-bootstrap interval must lie above 0 as well
            ok = round(100 * (mine["accuracy"] - theirs["accuracy"]), 6) > TWIN_LEVEL  # 0.5 is not > 0.5
            vectors = load(row), load(other)
            leads = paired_leads(*vectors) if None not in vectors else None
            interval = ""
            if None not in vectors and leads is None:
                ok, interval = None, "; other test proposals"  # both readable, not the same proposals: unverified
            elif leads is not None and leads["sd"] is not None:
                ok = ok and leads["sd"].sign > 0
                interval = f", 95% interval of the lead {leads['sd'].text()} above 0"
            # at p = 0.5 a baseline whose last epoch drifted in calibration can trail by more than the models
            # differ: the lead must hold at the thresholds each one's validation scenes chose as well
            tuned = _tuned(row, "scene_dependent_accuracy"), _tuned(other, "scene_dependent_accuracy")
            if ok is not None and None not in tuned:
                ok = ok and round(100 * (tuned[0] - tuned[1]), 6) > TWIN_LEVEL
                interval += f"; at the tuned thresholds {_pct(tuned[0])} vs {_pct(tuned[1])}"
            checks.append((what + f" by > {TWIN_LEVEL} points ({_pct(mine['accuracy'])} vs {_pct(theirs['accuracy'])}"
                           f"{interval})", ok))
    majority = (row["metrics"].get("majority") or {}).get("accuracy")
    if majority is None:
        checks.append(("clears the majority class", None))
    else:
        margin = 100 * (row["metrics"]["accuracy"] - majority)
        checks.append((f"clears the majority class by >= {MAJORITY_MARGIN:.0f} points ({margin:+.1f})",
                       margin >= MAJORITY_MARGIN))
    return checks


def _verdict(row: dict, rows: list[dict] | None = None) -> str:
    """The seed comparison, and, for a full model, whether its baselines let the claim stand."""
    text, beats = _seed_verdict(row)
    if _is_baseline(row):
        return "baseline"
    if rows is None:
        return text
    checks = baseline_checks(row, rows)
    failed = [what for what, ok in checks if ok is False]
    unmeasured = [what for what, ok in checks if ok is None]
    # a claim stands only if it stands in every replicate of the same setting (+train.replicate)
    for other in replicates_of(row, rows):
        failed += [f"{what} in replicate {other.get('replicate', 0)}"
                   for what, ok in baseline_checks(other, rows) if ok is False]
    if not failed and not unmeasured:
        # "no seed figure" says nothing once the baselines hold; the ablation keeps its label
        return f"{text}; holds against its baselines" if beats is not None or text.startswith("ablation") \
            else "holds against its baselines"
    parts = []
    if failed:
        parts.append("fails: " + "; ".join(failed))
    if unmeasured:
        parts.append("unverified: " + "; ".join(unmeasured))
    if beats:
        text = "beats the seed's figures only"
    return f"{text} ({'; '.join(parts)})"


def setting_of(row: dict) -> tuple:
    """What replicates of one setting share: experiment, noise, model, scene counts, epochs, width, training
    settings and labelled scenes (everything but `+train.replicate`)."""
    return (row.get("base", row["experiment"]), row["noise"], row.get("variant"), row.get("network"),
            tuple(sorted((row.get("scenes") or {}).items())), row.get("epochs"), row.get("width"),
            row.get("training", ""), row.get("labels"))


def replicates_of(row: dict, rows: list[dict]) -> list[dict]:
    """The other replicates of `row`'s setting (setting_of)."""
    return [r for r in rows if r is not row and r.get("replicate", 0) != row.get("replicate", 0)
            and setting_of(r) == setting_of(row)]


def _same_training(a: dict, b: dict) -> bool:
    """Trained alike: the same network width, the same non-default training settings and the same labelled
    scenes (rows without a fingerprint, as in tests, compare on the rest). Where one of the two reads no path
    channels (the scene-blind context-free baseline), the path channels' settings are not part of it: a model
    with `model.path_samples=8` pairs with the same context-free runs as the default."""
    key = "training" if a.get("reads_path", True) and b.get("reads_path", True) else "training_apart_from_path"
    return (_widths_match(a, b) and a.get(key, a.get("training", "")) == b.get(key, b.get("training", ""))
            and a.get("labels") == b.get("labels"))


def _widths_match(a: dict, b: dict) -> bool:
    """The same network width, where both rows have one (a per-pixel model has none: summarise)."""
    return a.get("width") is None or b.get("width") is None or a.get("width") == b.get("width")


def _model_name(row: dict) -> str:
    variant = row.get("variant", "fcn")
    if variant == "blind":
        name = f"{VARIANT_NAMES.get(row.get('network', 'fcn'), row.get('network'))}, depth blanked"
    else:
        name = VARIANT_NAMES.get(variant, variant)
    name += f" ({row['training']})" if row.get("training") else ""
    # an image size other than the cpu scale's (conf/scale/cpu.yaml), so that such a row is told apart
    default_image = f"{_conf_value('scale/cpu.yaml', 'camera.width')}x{_conf_value('scale/cpu.yaml', 'camera.height')}"
    name += f" ({row['image']})" if row.get("image") not in (None, default_image) else ""
    # a width other than the model file's own (conf/model/<name>.yaml), so that two widths' rows are told apart
    default_width = _conf_value(f"model/{row['model_file']}.yaml", "width") if row.get("model_file") else None
    if row.get("width") is not None and default_width is not None and float(row["width"]) != float(default_width):
        name += f" (width {row['width']:g})"
    return name + (f" (replicate {row['replicate']})" if row.get("replicate") else "")


def _row_label(row: dict) -> str:
    """A row named so that two rows of one experiment are told apart: model, noise, training scenes."""
    return f"{row['experiment']}, {_model_name(row)}, noise={row['noise']}, {row['scenes']['train']} training scenes"


def find_variant(rows: list[dict], row: dict, variant: str) -> dict | None:
    """The run of `row`'s experiment, noise and scene counts with another model variant (the blanked
    baseline of the same network as `row`'s)."""
    return next((r for r in rows if r.get("base", r["experiment"]) == row.get("base", row["experiment"])
                 and r["noise"] == row["noise"] and r.get("variant") == variant
                 and r.get("scenes") == row.get("scenes") and r.get("epochs") == row.get("epochs")
                 and r.get("replicate", 0) == row.get("replicate", 0) and _same_training(r, row)
                 and (variant != "blind" or r.get("network", "fcn") == row.get("network", row.get("variant")))),
                None)


def _seed_train_count(text: str) -> int:
    """'~1500' -> 1500, '1000 + 1000' -> 2000."""
    return sum(int(part.strip().lstrip("~")) for part in text.split("+"))


def protocol_differences(row: dict) -> list[str]:
    """How this run's protocol differs from the seed's (scene counts, image size, network width)."""
    out = []
    seed_train = SEED.get(row["experiment"], {}).get("train")
    if seed_train and row["scenes"]["train"] < _seed_train_count(seed_train):
        out.append(f"{row['scenes']['train']} training scenes (the seed: {seed_train})")
    if row["image"] != "640x480":
        out.append(f"{row['image']} images (the seed: 640x480)")
    if row["width"] is not None and float(row["width"]) != 1.0:
        out.append(f"network width {row['width']} of VGG16's channels (the seed: the full VGG16)")
    return out


def _find(rows: list[dict], experiment: str, noise: str, blank_depth: bool = False,
          like: dict | None = None) -> dict | None:
    """The first non-context-free run of `experiment` and `noise`; with `like`, of its network, scene counts and
    replicate too."""
    same = ("network", "scenes", "replicate")
    return next((r for r in rows if r["experiment"] == experiment and r["noise"] == noise
                 and r["blank_depth"] == blank_depth and not str(r.get("variant", "")).startswith("context_free")
                 and (like is None or all(r.get(k, 0) == like.get(k, 0) for k in same))), None)


def _is_baseline(row: dict) -> bool:
    return row["blank_depth"] or str(row.get("variant", "")).startswith("context_free")


def _baseline_variant(row: dict, baseline: str) -> str:
    """The variant name of `row`'s baseline: its context-free twin reads the same inputs."""
    if baseline == "context_free":
        return CONTEXT_FREE_OF.get(row.get("network", row.get("variant")), "context_free")
    return baseline


def notes(rows: list[dict]) -> list[str]:
    """Generated remarks: why a row is below the seed (what was measured beside it), and what the
    baselines and the ablation show. Facts from the rows only."""
    out = []
    reference = {noise: _find(rows, "tabletop_mugs", noise) for noise in ("none", "kinect")}
    for r in rows:
        if _is_baseline(r) or not _verdict(r).startswith("below"):
            continue
        seed = SEED[r["experiment"]][r["noise"]]
        m = r["metrics"]
        gaps = [f"accuracy {100 * m['accuracy']:.1f} vs {seed[0]:.1f}"]
        if seed[1] is not None:
            gaps.append(f"safety {_pct(m['safety'])} vs {seed[1]:.1f}")
        facts = []
        diffs = protocol_differences(r)
        if diffs:
            facts.append("the protocol differs from the seed's: " + "; ".join(diffs))
        ref = reference.get(r["noise"])
        if r["label_noise"] is not None:
            ref_txt = (f" (tabletop_mugs: {_pct(ref['label_noise'])})"
                       if ref is not None and ref is not r and ref["label_noise"] is not None else "")
            facts.append(f"label noise {_pct(r['label_noise'])}{ref_txt}")
        majority = (m.get("majority") or {}).get("accuracy")
        if majority is not None:
            facts.append(f"the majority class alone scores {_pct(majority)}")
        facts.append(f"recall {_pct(m.get('recall'))}, AUROC {_pct(m.get('auroc'))}")
        out.append(f"- **{r['experiment']}, noise={r['noise']}: below the seed** ({'; '.join(gaps)}). Measured beside "
                   f"it: {'; '.join(facts)}.")
    for r in rows:
        majority = (r["metrics"].get("majority") or {}).get("accuracy")
        if _is_baseline(r) or r["experiment"].endswith("_untargeted") or majority is None:
            continue
        margin = 100 * (r["metrics"]["accuracy"] - majority)
        if margin < 5:
            out.append(f"- **{_row_label(r)}: only {margin:.1f} points above the majority class** "
                       f"({_pct(majority)}; the seed's table gives no majority figure). Recall "
                       f"{_pct(r['metrics'].get('recall'))} and AP {_pct(r['metrics'].get('average_precision'))}: the "
                       "model finds few of the reachable proposals; its accuracy says less than the other rows'.")
    for full in rows:
        # its own blanked twin: same network, scenes, epochs and replicate
        r = None if _is_baseline(full) else find_variant(rows, full, "blind")
        if r is None:
            continue
        delta = 100 * (full["metrics"]["accuracy"] - r["metrics"]["accuracy"])
        out.append(f"- **Does the image matter?** {_row_label(full)}: accuracy "
                   f"{_pct(full['metrics']['accuracy'])} with the depth image, {_pct(r['metrics']['accuracy'])} with "
                   f"it blanked ({delta:+.1f} points; safety {_pct(full['metrics']['safety'])} vs "
                   f"{_pct(r['metrics']['safety'])}; AUROC {_pct(full['metrics'].get('auroc'))} vs "
                   f"{_pct(r['metrics'].get('auroc'))}). The blanked model still sees the proposal channels (pixel "
                   "position, normal, theta, sigma).")
    for r in rows:
        if not r["experiment"].endswith("_untargeted") or _is_baseline(r):  # the two losses of the full model
            continue
        # the targeted run of the same model, scene counts and replicate (the two experiments' epochs differ)
        targeted = _find(rows, r["experiment"].removesuffix("_untargeted"), r["noise"], like=r)
        if targeted is None:
            continue
        majority = (r["metrics"].get("majority") or {}).get("accuracy")
        out.append(f"- **Targeted vs untargeted loss**, {_row_label(r)}: {_pct(targeted['metrics']['accuracy'])} vs "
                   f"{_pct(r['metrics']['accuracy'])} accuracy (the seed: 80.5 vs 54.9); the untargeted model's recall "
                   f"is {_pct(r['metrics'].get('recall'))} and the majority class scores {_pct(majority)}.")
    return out


def prediction_figure(row: dict, out_dir: Path) -> Path | None:
    """Depth | ground truth | prediction (p >= 0.5) on the first test scene with proposals."""
    from components.evaluate.figures import _pyplot, label_map

    tasks = row["tasks"]
    evaluate = next((t for t in tasks if t["stage"] == "evaluate"), None)
    encodes = sorted((t for t in tasks if t["stage"] == "encode" and t.get("split") == "test"), key=lambda t: t["scene"])
    if evaluate is None or not encodes:
        return None
    p_all = np.asarray(_open(evaluate["path"])["p"][...])
    for i, task in enumerate(encodes):
        group = _open(task["path"])
        mask = np.asarray(group["mask"][...])
        if mask.any():
            break
    else:
        return None
    y, x = np.asarray(group["y"][...]), np.asarray(group["x"][...])
    predicted = (p_all[i] >= 0.5).astype(np.uint8)
    plt = _pyplot()
    fig, axes = plt.subplots(1, 3, figsize=(12, 3.6), dpi=100)
    depth = np.ma.masked_where(x[0] <= 0, x[0])
    axes[0].imshow(depth, cmap="gray", interpolation="nearest")
    axes[0].set_title("depth")
    axes[1].imshow(label_map(y, mask), interpolation="nearest")
    axes[1].set_title(f"ground truth ({int((y[mask] != 0).sum())}/{int(mask.sum())} reachable)")
    axes[2].imshow(label_map(predicted, mask), interpolation="nearest")
    correct = int((predicted[mask] == y[mask]).sum())
    axes[2].set_title(f"prediction ({correct}/{int(mask.sum())} correct)")
    for ax in axes:
        ax.set_axis_off()
    fig.suptitle(f"{row['experiment']} (noise={row['noise']}), test scene {task['scene']}: "
                 "yellow reachable, blue unreachable, purple no proposal", fontsize=9)
    out_dir.mkdir(parents=True, exist_ok=True)
    # one file per row: rows that differ only in training settings, epochs, width or replicate get their own
    setting = "_".join(str(v) for v in (row.get("epochs"), row.get("width"), row.get("replicate") or 0,
                                         row.get("training", ""), row.get("labels", "")))
    tag = hashlib.sha256(setting.encode()).hexdigest()[:8]
    path = out_dir / (f"prediction_{row['experiment']}_{row.get('variant', 'fcn')}_{row['noise']}"
                      f"_{row['scenes']['train']}_{tag}.png")
    fig.savefig(path)
    plt.close(fig)
    return path


def _scene_counts(row: dict) -> str:
    s = row["scenes"]
    return f"{s['train']}/{s['val']}/{s['test']}"


def _dep_txt(row: dict | None, key: str = "accuracy") -> str:
    dep = _dependent(row)
    return "n/a" if dep is None else _pct(dep.get(key))


def _gain(a, b) -> str:
    return "n/a" if a is None or b is None else f"{100 * (a - b):+.1f}"


def _sort_key(r: dict):
    base = r.get("base", r["experiment"])
    return (ORDER.index(base) if base in ORDER else 99, base, r["noise"] != "none", r["noise"],
            r["scenes"]["train"], _variant_order(r.get("variant", "fcn")), r["experiment"])


def main_table(rows: list[dict]) -> list[str]:
    lines = ["| experiment | model | noise | planner | train/val/test scenes | image, width, epochs | test proposals | "
             "accuracy | safety | seed acc / safety | verdict | recall | AUROC | AP | majority acc | label noise |",
             "|---|---|---|---|---|---|---:|---:|---:|---|---|---:|---:|---:|---:|---:|"]
    for r in rows:
        m = r["metrics"]
        seed = SEED.get(r.get("base", r["experiment"]), {}).get(r["noise"])
        seed_txt = "n/a" if seed is None else f"{seed[0]:.1f} / {'n/a' if seed[1] is None else f'{seed[1]:.1f}'}"
        lines.append(
            f"| {r['experiment']} | {_model_name(r)} | {r['noise']} | "
            f"{r['planner']} | {_scene_counts(r)} | {r['image']}, {'-' if r['width'] is None else r['width']}, {r['epochs']} | {m['n_proposals']} | "
            f"{_pct(m['accuracy'])} | {_pct(m['safety'])} | {seed_txt} | {_verdict(r, rows)} | {_pct(m.get('recall'))} | "
            f"{_pct(m.get('auroc'))} | {_pct(m.get('average_precision'))} | "
            f"{_pct((m.get('majority') or {}).get('accuracy'))} | {_pct(r['label_noise'])} |")
    return lines


def image_table(rows: list[dict]) -> list[str]:
    """Per full model: the scene-dependent subset, its baselines on it and overall, and the gains."""
    lines = ["| experiment | model | noise | train scenes, epochs | scene-dependent test proposals | accuracy: all / scene-dep. / rest | "
             "context-free: all / scene-dep. | blanked: all / scene-dep. | context gain (scene-dep.) | "
             "image gain: all / scene-dep. | per-pixel + path channels: all / scene-dep. (full's lead) | "
             "scene-blind oracle acc | majority acc | blocked by the scene? balanced acc: "
             "full / context-free / blanked | AUROC: full / context-free / blanked |",
             "|---|---|---|---:|---:|---|---|---|---:|---|---|---:|---:|---|---|"]
    for r in rows:
        if _is_baseline(r) or r["experiment"].endswith("_untargeted"):
            continue
        m = r["metrics"]
        dep = _dependent(r)
        if dep is None:
            continue
        cf, blind = find_variant(rows, r, _baseline_variant(r, "context_free")), find_variant(rows, r, "blind")
        rest = m.get("scene_independent") or {}
        cf_txt = "no run" if cf is None else f"{_pct(cf['metrics']['accuracy'])} / {_dep_txt(cf)}"
        blind_txt = "no run" if blind is None else f"{_pct(blind['metrics']['accuracy'])} / {_dep_txt(blind)}"
        context_gain = _gain(dep.get("accuracy"), _dependent(cf).get("accuracy") if _dependent(cf) else None)
        image_all = _gain(m["accuracy"], blind["metrics"]["accuracy"] if blind else None)
        image_dep = _gain(dep.get("accuracy"), _dependent(blind).get("accuracy") if _dependent(blind) else None)
        twin_variant = PATH_TWIN_OF.get(r.get("network", r.get("variant")))
        twin = None if twin_variant is None else find_variant(rows, r, twin_variant)
        twin_txt = ("-" if twin_variant is None else "no run" if twin is None else
                    f"{_pct(twin['metrics']['accuracy'])} / {_dep_txt(twin)} "
                    f"({_gain(m['accuracy'], twin['metrics']['accuracy'])} / "
                    f"{_gain(dep.get('accuracy'), (_dependent(twin) or {}).get('accuracy'))})")
        lines.append(
            f"| {r['experiment']} | {_model_name(r)} | {r['noise']} | "
            f"{r['scenes']['train']}, {r['epochs']} | {dep['n_proposals']} ({_pct(dep.get('share'))}%) | {_pct(m['accuracy'])} / "
            f"{_pct(dep.get('accuracy'))} / {_pct(rest.get('accuracy'))} | {cf_txt} | {blind_txt} | {context_gain} | "
            f"{image_all} / {image_dep} | {twin_txt} | {_pct((m.get('oracle') or {}).get('accuracy'))} | "
            f"{_pct((m.get('majority') or {}).get('accuracy'))} | {_balanced(r)} / {_balanced(cf)} / {_balanced(blind)} | "
            f"{_auroc(r)} / {_auroc(cf)} / {_auroc(blind)} |")
    return lines


def _tuned(row: dict | None, key: str = "test_accuracy"):
    tuned = None if row is None else row["metrics"].get("tuned")
    return None if not tuned else tuned.get(key)


def tuned_table(rows: list[dict]) -> list[str]:
    """Per full model: accuracy at the operating point its validation scenes choose, beside its baselines' own."""
    lines = ["| experiment | model | noise | train scenes, epochs | threshold: full / context-free / blanked | "
             "accuracy at p = 0.5: full / context-free / blanked | at the tuned threshold: full / context-free / "
             "blanked | tuned image gain | tuned lead over context-free | majority acc |",
             "|---|---|---|---:|---|---|---|---:|---:|---:|"]
    for r in rows:
        if _is_baseline(r) or r["experiment"].endswith("_untargeted") or _tuned(r) is None:
            continue
        cf, blind = find_variant(rows, r, _baseline_variant(r, "context_free")), find_variant(rows, r, "blind")
        trio = (r, cf, blind)
        thresholds = " / ".join("n/a" if _tuned(x, "threshold") is None else f"{_tuned(x, 'threshold'):.2f}"
                                for x in trio)
        at_half = " / ".join("n/a" if x is None else _pct(x["metrics"]["accuracy"]) for x in trio)
        tuned = " / ".join(_pct(_tuned(x)) if _tuned(x) is not None else "n/a" for x in trio)
        lines.append(f"| {r['experiment']} | {_model_name(r)} | {r['noise']} | {r['scenes']['train']}, {r['epochs']} | "
                     f"{thresholds} | {at_half} | {tuned} | {_gain(_tuned(r), _tuned(blind))} | "
                     f"{_gain(_tuned(r), _tuned(cf))} | {_pct((r['metrics'].get('majority') or {}).get('accuracy'))} |")
    return lines


def _auroc(row: dict | None) -> str:
    """Threshold-free: where every model says "unreachable" at p = 0.5 (accuracy at the majority class),
    the ranking still tells which one separates the classes."""
    return "n/a" if row is None else _pct(row["metrics"].get("auroc"))


def _balanced(row: dict | None) -> str:
    blocking = None if row is None else row.get("blocking")
    return "n/a" if blocking is None else _pct(blocking["balanced_accuracy"])


def reason_table(rows: list[dict]) -> list[str]:
    lines = ["| experiment | model | noise | train scenes, epochs | reachable | no IK | gripper in collision | "
             "path in collision |",
             "|---|---|---|---:|---:|---:|---:|---:|"]
    for r in rows:
        by = r["metrics"].get("by_reason")
        if not by:
            continue
        cells = [f"{_pct(by[k]['accuracy'])} (n {by[k]['n']})" for k in ("reachable", "no_ik", "gripper", "path")]
        lines.append(f"| {r['experiment']} | {_model_name(r)} | {r['noise']} | "
                     f"{r['scenes']['train']}, {r['epochs']} | " + " | ".join(cells) + " |")
    return lines


def calibration_table(rows: list[dict]) -> list[str]:
    lines = ["| experiment | model | noise | train scenes, epochs | target safety | threshold (rule) | validation safety | "
             "test safety | test recall |", "|---|---|---|---:|---:|---|---:|---:|---:|"]
    for r in rows:
        cal = r["metrics"].get("calibrated")
        if not cal:
            continue
        rule = f"min {cal.get('min_predicted', 1)} predicted, Wilson z {cal.get('confidence_z', 0.0)}"
        threshold = "none reaches it" if cal.get("threshold") is None else f"p >= {cal['threshold']:.3f}"
        lines.append(f"| {r['experiment']} | {_model_name(r)} | {r['noise']} | "
                     f"{r['scenes']['train']}, {r['epochs']} | {_pct(cal.get('target_safety'))} | {threshold} ({rule}) | "
                     f"{_pct(cal.get('validation_safety'))} | {_pct(cal.get('test_safety'))} | "
                     f"{_pct(cal.get('test_recall'))} |")
    return lines


@functools.lru_cache(maxsize=None)
def _evaluate_vectors(evaluate_path: str) -> dict:
    """An evaluate artifact's per-proposal vectors (p, reachable, scene; reference where recorded)."""
    group = _open(evaluate_path)
    out = {name: np.asarray(group[f"proposals/{name}"][...]) for name in ("p", "reachable", "scene")}
    try:
        out["reference"] = np.asarray(group["proposals/reference"][...], dtype=bool)
    except KeyError:
        out["reference"] = None
    return out


def proposal_vectors(row: dict) -> dict | None:
    """A row's test proposals from its evaluate artifact (None without one, or where its store is gone)."""
    evaluate = next((t for t in row.get("tasks", ()) if t["stage"] == "evaluate"), None)
    if evaluate is None:
        return None
    try:
        return _evaluate_vectors(evaluate["path"])
    except (OSError, KeyError, ValueError):  # the store gone (FileNotFoundError is an OSError), an array missing
        return None


def _same_proposals(vectors: list[dict]) -> bool:
    """Proposal vectors of the same test proposals: the same labels of the same scenes, in the same order."""
    y, scene = np.asarray(vectors[0]["reachable"], dtype=bool), np.asarray(vectors[0]["scene"])
    return all(len(v["reachable"]) == len(y) and np.array_equal(np.asarray(v["reachable"], dtype=bool), y)
               and np.array_equal(np.asarray(v["scene"]), scene) for v in vectors[1:])


def paired_leads(mine: dict, theirs: dict) -> dict | None:
    """{"all": lead, "sd": lead or None} of one model's proposal vectors over another's (accuracy at p = 0.5,
    components/evaluate/paired.py); None where they are not the same test proposals and labels."""
    from components.evaluate.paired import paired_lead

    if not _same_proposals([mine, theirs]):
        return None
    y, scene = np.asarray(mine["reachable"], dtype=bool), np.asarray(mine["scene"])
    right_a, right_b = (np.asarray(mine["p"]) >= 0.5) == y, (np.asarray(theirs["p"]) >= 0.5) == y
    reference = mine["reference"]
    return {"all": paired_lead(right_a, right_b, scene),
            "sd": None if reference is None else paired_lead(right_a, right_b, scene, reference != y)}


# The comparisons of the paired table: (column title, the baseline's variant for a full row, None: no such baseline)
PAIRED_BASELINES = (("per-pixel twin", lambda r: PATH_TWIN_OF.get(r.get("network"))),
                    ("blanked model", lambda r: "blind"),
                    ("context-free model", lambda r: _baseline_variant(r, "context_free")))


def paired_table(rows: list[dict], load=proposal_vectors) -> tuple[list[str], list[str]]:
    """Per full model: its accuracy lead over each baseline on the same test proposals, overall and on the
    scene-dependent ones, with a 95% scene-bootstrap interval (components/evaluate/paired.py); bold where the
    interval excludes 0. One summary line per comparison. load(row) -> its proposal vectors (injected by tests)."""
    titles = [t for t, _ in PAIRED_BASELINES]
    lines = ["| experiment | model | noise | train scenes, epochs | "
             + " | ".join(f"over {t}: all | over {t}: scene-dep." for t in titles) + " |",
             "|---|---|---|---:|" + "---|---|" * len(titles)]
    tally = {(t, part): [0, 0, 0] for t in titles for part in ("all", "sd")}  # [above 0, below 0, measured]
    for r in rows:
        if _is_baseline(r):
            continue
        mine = load(r)
        if mine is None:
            continue
        cells = []
        for title, variant_of in PAIRED_BASELINES:
            variant = variant_of(r)
            other = find_variant(rows, r, variant) if variant else None
            theirs = load(other) if other is not None else None
            if variant is None:
                cells += ["-", "-"]
                continue
            if theirs is None:
                cells += ["no run", "no run"]
                continue
            leads = paired_leads(mine, theirs)
            if leads is None:
                cells += ["other proposals", "other proposals"]
                continue
            for part in ("all", "sd"):
                lead = leads[part]
                if lead is None:
                    cells.append("n/a")
                    continue
                counts = tally[(title, part)]
                counts[2] += 1
                counts[0] += lead.sign > 0
                counts[1] += lead.sign < 0
                cells.append(f"**{lead.text()}**" if lead.sign else lead.text())
        lines.append(f"| {r['experiment']} | {_model_name(r)} | {r['noise']} | {r['scenes']['train']}, {r['epochs']} | "
                     + " | ".join(cells) + " |")
    summary = []
    for (title, part), (above, below, measured) in tally.items():
        if measured:
            where = "overall" if part == "all" else "on the scene-dependent proposals"
            summary.append(f"- over its {title}, {where}: ahead with 95% confidence in {above} of {measured} rows, "
                           f"behind in {below}, level (the interval holds 0) in {measured - above - below}")
    return lines, summary


def _disagreement(a: list[np.ndarray], b: list[np.ndarray] | None = None) -> list[float]:
    """Shares of test proposals on which two runs' predictions differ: every pair within a (b None) or across a, b."""
    pairs = [(x, y) for i, x in enumerate(a) for y in a[i + 1:]] if b is None else [(x, y) for x in a for y in b]
    return [float(np.mean(x != y)) for x, y in pairs]


def agreement_table(rows: list[dict], load=proposal_vectors) -> tuple[list[str], list[str]]:
    """Do the FCN and its per-pixel twin (PATH_TWIN_OF) make the same predictions? Per setting with at least two
    trainings of one of the two models (`+train.replicate`): how often two of its trainings disagree (training
    noise: initialisation and batch order), how often the FCN and the twin disagree, the share of test proposals
    wrong in every run of both, and the accuracy of each model's mean probability over the same number of its runs
    (an ensemble averages the training noise out). Each run predicts at the threshold its own validation scenes
    chose (0.5 without one; an ensemble at its members' mean), so that a last epoch that drifted in calibration
    does not count as a different prediction. Where the FCN differs from the twin (on average over the pairs) no
    more than two trainings of one model differ at most, the context changes nothing beyond the noise.
    load(row) -> its proposal vectors (injected by tests)."""
    lines = ["| experiment | model | noise | train scenes, epochs | runs: full / twin | disagree (% of test "
             "proposals): full vs full / twin vs twin / full vs twin | wrong in every run: all / scene-dep. (%) | "
             "mean-probability ensembles of k runs each: full / twin, all / scene-dep. | the twin differs from the FCN |",
             "|---|---|---|---:|---|---|---|---|---|"]
    def runs_of(row):  # (vectors, the threshold its validation scenes chose, else 0.5) of each replicate
        members = sorted([row, *replicates_of(row, rows)], key=lambda x: x.get("replicate", 0))
        loaded = [(load(x), _tuned(x, "threshold")) for x in members]
        return [(v, 0.5 if t is None else float(t)) for v, t in loaded if v is not None]

    same, measured = 0, 0
    for r in rows:
        twin_variant = PATH_TWIN_OF.get(r.get("network"))
        if _is_baseline(r) or r.get("replicate", 0) or twin_variant is None:
            continue
        twin = find_variant(rows, r, twin_variant)
        if twin is None:
            continue
        fulls, twins = runs_of(r), runs_of(twin)
        if not fulls or not twins or max(len(fulls), len(twins)) < 2 or not _same_proposals([v for v, _ in fulls + twins]):
            continue
        y = np.asarray(fulls[0][0]["reachable"], dtype=bool)
        reference = fulls[0][0].get("reference")
        sd = None if reference is None else np.asarray(reference, dtype=bool) != y
        pred_f = [np.asarray(v["p"]) >= t for v, t in fulls]
        pred_t = [np.asarray(v["p"]) >= t for v, t in twins]
        ff, tt, ft = _disagreement(pred_f), _disagreement(pred_t), _disagreement(pred_f, pred_t)
        wrong = np.all([p != y for p in pred_f + pred_t], axis=0)
        wrong_txt = f"{100 * wrong.mean():.2f} / " + ("n/a" if sd is None or not sd.any() else f"{100 * wrong[sd].mean():.1f}")
        k = min(len(fulls), len(twins))
        if k >= 2:
            def ensemble(members):  # the mean probability at the mean of the members' thresholds
                p = np.mean([np.asarray(v["p"]) for v, _ in members[:k]], axis=0)
                right = (p >= np.mean([t for _, t in members[:k]])) == y
                return f"{100 * right.mean():.1f}" + ("" if sd is None or not sd.any() else f" / {100 * right[sd].mean():.1f}")
            ensembles = f"k = {k}: {ensemble(fulls)}; {ensemble(twins)}"
        else:
            ensembles = "n/a (one run of one model)"
        noise_level = max(ff + tt)  # the largest disagreement between two trainings of one model
        alike = float(np.mean(ft)) <= noise_level  # the mean: a maximum over more cross pairs would be biased up
        measured += 1
        same += int(alike)
        pct = lambda values: "-" if not values else " / ".join(f"{100 * v:.2f}" for v in values)  # noqa: E731
        verdict = ("no more than two trainings of one model differ" if alike
                   else f"more than two trainings of one model differ ({100 * np.mean(ft):.2f} on average against at most "
                        f"{100 * noise_level:.2f})")
        lines.append(f"| {r['experiment']} | {_model_name(r)} | {r['noise']} | {r['scenes']['train']}, {r['epochs']} | "
                     f"{len(fulls)} / {len(twins)} | {pct(ff)}; {pct(tt)}; {pct(ft)} | {wrong_txt} | {ensembles} | "
                     f"{verdict} |")
    summary = [f"- the FCN differs from its per-pixel twin no more than two trainings of one model differ from each "
               f"other in {same} of {measured} settings"] if measured else []
    return lines, summary


def spread_table(rows: list[dict]) -> list[str]:
    """Rows trained again from another initialisation and batch order (`+train.replicate=N`): per setting,
    the replicates' accuracies overall and on the scene-dependent subset, and whether the full model's
    lead over its blanked and context-free baselines (same replicate) holds in every one."""
    groups: dict[tuple, dict[int, dict]] = {}
    for r in rows:  # one row per replicate: per-pixel runs that differ only in model.width (which they do not
        # read, summarise) are the same training twice, not two replicates
        groups.setdefault(setting_of(r), {}).setdefault(r.get("replicate", 0), r)
    groups = {k: list(v.values()) for k, v in groups.items()}
    lines = ["| experiment | model | noise | train scenes, epochs | replicates | accuracy (each; mean, range) | "
             "scene-dependent acc (each) | image gain (each) | context gain, scene-dep. (each) |",
             "|---|---|---|---:|---:|---|---|---|---|"]
    for members in groups.values():
        if len(members) < 2:
            continue
        members = sorted(members, key=lambda r: r.get("replicate", 0))
        base, noise, n_train, epochs = (members[0].get("base", members[0]["experiment"]), members[0]["noise"],
                                        members[0]["scenes"]["train"], members[0].get("epochs"))
        acc = [100 * r["metrics"]["accuracy"] for r in members]
        dep = [(_dependent(r) or {}).get("accuracy") for r in members]
        gains, contexts = [], []
        if not _is_baseline(members[0]):
            for r in members:
                blind, cf = find_variant(rows, r, "blind"), find_variant(rows, r, _baseline_variant(r, "context_free"))
                gains.append(_gain(r["metrics"]["accuracy"], blind["metrics"]["accuracy"]) if blind else "no run")
                contexts.append(_gain((_dependent(r) or {}).get("accuracy"), (_dependent(cf) or {}).get("accuracy"))
                                if cf else "no run")
        name = _model_name({**members[0], "replicate": 0})
        lines.append(f"| {base} | {name} | {noise} | {n_train}, {epochs} | {len(members)} | "
                     f"{' / '.join(f'{a:.1f}' for a in acc)}; {np.mean(acc):.1f}, {max(acc) - min(acc):.1f} | "
                     f"{' / '.join(_pct(d) for d in dep)} | {' / '.join(gains) or 'baseline'} | "
                     f"{' / '.join(contexts) or 'baseline'} |")
    return lines


# Issue 10's goals: table columns, each of parts (name, target in points, strict: above rather than at least,
# signed: the value is a difference of two models).
GOAL_SD_MIN = 100  # the scene-dependent goals apply to rows with at least this many scene-dependent test proposals
CONTEXT_GAIN_GOAL = "context gain >= 25"
GOALS = (
    ("beats context-free: all / scene-dep.", (("beats context-free overall", 0.0, True, True),
                                              ("beats context-free on the scene-dependent proposals", 0.0, True, True))),
    ("new protocol: image gain / lead over context-free (>= 10)", (("image gain >= 10 (new protocol)", 10.0, False, True),
                                                                   ("lead over context-free >= 10 (new protocol)", 10.0, False, True))),
    (f"scene-dep. accuracy (>= 85) / context gain (>= 25), rows with >= {GOAL_SD_MIN}",
     (("scene-dependent accuracy >= 85", 85.0, False, False), (CONTEXT_GAIN_GOAL, 25.0, False, True))),
    ("calibrated test safety (>= 93 at a 95 target)", (("calibrated test safety >= 93", 93.0, False, False),)),
    ("tabletop_3dnet: over the majority (>= 10) / recall (>= 50)", (("tabletop_3dnet over the majority >= 10", 10.0, False, True),
                                                                    ("tabletop_3dnet recall >= 50", 50.0, False, False))),
)
NO_THRESHOLD = "no threshold"  # a calibration whose validation scenes reach no threshold: the goal is not met


def _points(a):
    """A fraction in points; None where it is missing."""
    return None if a is None else 100 * a


def _lead(a, b):
    """a - b in points; None where either is missing (a baseline without a run, say)."""
    return None if a is None or b is None else 100 * (a - b)


def _goal_met(value, target: float, strict: bool) -> bool | None:
    if value is None:
        return None
    if value == NO_THRESHOLD:
        return False
    return value > target if strict else value >= target


def _goal_values(r: dict, rows: list[dict]) -> list[tuple | None]:
    """One tuple of measured values (points, None where a run it needs is missing) per GOALS column, or None
    where the goal does not apply to the row. Differences are signed."""
    m, dep = r["metrics"], _dependent(r) or {}
    cf, blind = find_variant(rows, r, _baseline_variant(r, "context_free")), find_variant(rows, r, "blind")
    cf_acc = cf["metrics"]["accuracy"] if cf else None
    cf_dep = (_dependent(cf) or {}).get("accuracy")
    dep_acc = dep.get("accuracy")
    lead_all, lead_dep = _lead(m["accuracy"], cf_acc), _lead(dep_acc, cf_dep)
    base = r.get("base", r["experiment"])
    out = [(lead_all, lead_dep)]
    out.append((_lead(m["accuracy"], blind["metrics"]["accuracy"] if blind else None), lead_all)
               if base.startswith("varied_") else None)
    out.append((_points(dep_acc), lead_dep) if (dep.get("n_proposals") or 0) >= GOAL_SD_MIN else None)
    cal = m.get("calibrated") or {}
    if cal and abs((cal.get("target_safety") or 0) - 0.95) < 1e-9:
        out.append((NO_THRESHOLD if cal.get("threshold") is None else _points(cal.get("test_safety")),))
    else:
        out.append(None)
    majority = (m.get("majority") or {}).get("accuracy")
    out.append((_lead(m["accuracy"], majority), _points(m.get("recall"))) if base == "tabletop_3dnet" else None)
    return out


def _context_gain_ceiling(r: dict, rows: list[dict]) -> float | None:
    """The largest context gain any model could show on r's scene-dependent proposals (points): 100 minus its
    context-free baseline's accuracy there (None without that baseline)."""
    cf = find_variant(rows, r, _baseline_variant(r, "context_free"))
    cf_dep = (_dependent(cf) or {}).get("accuracy") if cf else None
    return None if cf_dep is None else 100 * (1 - cf_dep)


def goal_table(rows: list[dict]) -> tuple[list[str], list[str]]:
    """Per full model: issue 10's goals, met or not, with the measured value ("-" where a goal does not apply,
    n/a where a run it needs is missing); and one summary line per goal. A context gain that not even a perfect
    model could reach (its baseline already right on more than 75% of those proposals) says so."""
    lines = ["| experiment | model | noise | train scenes, epochs | " + " | ".join(c for c, _ in GOALS) + " |",
             "|---|---|---|---:|" + "---|" * len(GOALS)]
    tally: dict[str, list[int]] = {name: [0, 0] for _, parts in GOALS for name, *_ in parts}  # [met, measured]
    out_of_reach = 0  # rows whose context-gain goal exceeds its ceiling
    for r in rows:
        if _is_baseline(r) or r["experiment"].endswith("_untargeted"):
            continue
        cells = []
        for (_, parts), values in zip(GOALS, _goal_values(r, rows)):
            if values is None:
                cells.append("-")
                continue
            texts = []
            for (name, target, strict, signed), value in zip(parts, values):
                met = _goal_met(value, target, strict)
                if met is None:
                    texts.append("n/a")
                    continue
                tally[name][0] += int(met)
                tally[name][1] += 1
                shown = value if isinstance(value, str) else f"{value:+.1f}" if signed else f"{value:.1f}"
                if name == CONTEXT_GAIN_GOAL and not met:
                    ceiling = _context_gain_ceiling(r, rows)
                    if ceiling is not None and ceiling < target:
                        out_of_reach += 1
                        shown += f" (out of reach: at most +{ceiling:.1f}, the baseline's {100 - ceiling:.1f})"
                texts.append(f"{'met' if met else '**not met**'} {shown}")
            cells.append(" / ".join(texts))
        lines.append(f"| {r['experiment']} | {_model_name(r)} | {r['noise']} | {r['scenes']['train']}, {r['epochs']} | "
                     + " | ".join(cells) + " |")
    summary = [f"- {name}: met in {met} of {measured} rows where measured"
               + (f"; out of reach in {out_of_reach} of the rest (the context-free baseline is right on more than "
                  f"75% of their scene-dependent proposals, so no model can lead it by 25)"
                  if name == CONTEXT_GAIN_GOAL and out_of_reach else "")
               for name, (met, measured) in tally.items() if measured]
    return lines, summary + replicate_context_gains(rows)


def replicate_context_gains(rows: list[dict]) -> list[str]:
    """The context gain of each setting that was trained more than once (the full model or its context-free
    baseline, `+train.replicate=N`): the mean scene-dependent accuracy of the full model's replicates minus that of
    the baseline's, so that a verdict does not rest on one draw of either (each run listed). Rows as goal_table's,
    with at least GOAL_SD_MIN scene-dependent test proposals."""
    items, met = [], 0
    for r in rows:
        if _is_baseline(r) or r["experiment"].endswith("_untargeted") or r.get("replicate", 0):
            continue
        if ((_dependent(r) or {}).get("n_proposals") or 0) < GOAL_SD_MIN:
            continue
        cf = find_variant(rows, r, _baseline_variant(r, "context_free"))
        if cf is None:
            continue
        runs = [[x for x in (row, *replicates_of(row, rows)) if (_dependent(x) or {}).get("accuracy") is not None]
                for row in (r, cf)]
        if not all(runs) or max(len(x) for x in runs) < 2:
            continue
        full, base = ([100 * _dependent(x)["accuracy"] for x in sorted(group, key=lambda x: x.get("replicate", 0))]
                      for group in runs)
        gain = float(np.mean(full) - np.mean(base))
        met += int(gain >= 25.0)
        items.append(f"  - {r['experiment']}, {_model_name(r)}, noise={r['noise']}, {r['scenes']['train']} scenes, "
                     f"{r['epochs']} epochs: {np.mean(full):.1f} ({' / '.join(f'{v:.1f}' for v in full)}) minus "
                     f"{np.mean(base):.1f} ({' / '.join(f'{v:.1f}' for v in base)}) = {gain:+.1f}: "
                     f"{'met' if gain >= 25.0 else '**not met**'}")
    if not items:
        return []
    return [f"- {CONTEXT_GAIN_GOAL}, over replicates (the mean scene-dependent accuracy of a setting's full-model runs "
            f"minus that of its context-free baseline's runs, where either was trained more than once): met in {met} "
            f"of {len(items)} settings", *items]


def learning_curves(rows: list[dict]) -> dict[tuple, list[dict]]:
    """(base, noise, variant, network, epochs, width, training settings) -> rows over >= 2 training-set sizes, by
    size: a curve joins sizes trained alike only (before, a size's last row of any weight decay was taken)."""
    curves: dict[tuple, dict[int, dict]] = {}
    for r in rows:
        if r.get("replicate"):
            continue  # the curve is of first runs; replicates are in the spread table
        curves.setdefault((r.get("base", r["experiment"]), r["noise"], r.get("variant"), r.get("network"),
                           r.get("epochs"), r.get("width"), r.get("training", "")), {})[r["scenes"]["train"]] = r
    return {k: [v[n] for n in sorted(v)] for k, v in curves.items() if len(v) >= 2}


TWIN_LEVEL = 0.5  # points: the replicates' spread of the fixed-table rows (docs/experiments.md, sessions 15-18)
TREND_POINTS = 3  # the image-gain trend is fitted over a curve's largest sizes, where the image has begun to count
IMAGE_GAIN_GOAL = 10.0  # points of accuracy (issue 10, new protocol)


def _log2_line(values: dict[int, float]) -> tuple[list[int], float, float]:
    """The trends' fit: (the largest TREND_POINTS sizes, slope, intercept) of a least-squares line of
    values[size] in log2(size)."""
    fit = sorted(values)[-TREND_POINTS:]
    slope, intercept = np.polyfit(np.log2(np.asarray(fit, dtype=np.float64)), [values[n] for n in fit], 1)
    return fit, slope, intercept


def _grows(fit: list[int], slope: float) -> bool:
    """Whether a fitted line grows by more than run-to-run noise: its rise across the fitted sizes must exceed
    TWIN_LEVEL (the replicates' spread). A smaller positive slope is noise, and projecting it would name an
    absurd size (millions of scenes for a slope of a few hundredths of a point per doubling)."""
    return slope * float(np.log2(fit[-1] / fit[0])) > TWIN_LEVEL


def image_gain_trends(curves: dict[tuple, list[dict]], rows: list[dict] | None = None) -> list[str]:
    """What the learning curve predicts: for each full model's curve with a blanked twin trained alike at
    >= TREND_POINTS sizes, the image gain at the tuned threshold (full minus blanked, points) at each size (the
    mean over the replicates of `rows` that have their own blanked twin), a least-squares line in
    log2(training scenes) over the largest TREND_POINTS sizes, and the size at which that line reaches
    IMAGE_GAIN_GOAL. A projection from few runs: each point carries a replicate's spread."""
    rows = rows or []
    pool = rows or [r for curve in curves.values() for r in curve]  # where the blanked twins are looked up
    lines = []
    for key, curve in sorted(curves.items(), key=lambda kv: (kv[0][0], kv[0][1], VARIANTS.index(kv[0][2]))):
        base, noise, _, network, *rest = key
        if _is_baseline(curve[0]) or (base, noise, "blind", network, *rest) not in curves:
            continue
        gains, counts = {}, {}
        for full in curve:
            gain_of = (_lead(_tuned(r), _tuned(find_variant(pool, r, "blind"))) for r in [full, *replicates_of(full, rows)])
            values = [g for g in gain_of if g is not None]
            if values:
                gains[full["scenes"]["train"]], counts[full["scenes"]["train"]] = float(np.mean(values)), len(values)
        shared = sorted(gains)
        if len(shared) < TREND_POINTS:
            continue
        fit, slope, intercept = _log2_line(gains)
        listed = ", ".join(f"{n}: {gains[n]:+.1f}" + (f" (mean of {counts[n]} replicates)" if counts[n] > 1 else "")
                           for n in shared)
        if intercept + slope * np.log2(fit[-1]) >= IMAGE_GAIN_GOAL:
            verdict = f"the line is above {IMAGE_GAIN_GOAL:+.0f} at {fit[-1]} scenes already"
        elif _grows(fit, slope):
            needed = 2 ** ((IMAGE_GAIN_GOAL - intercept) / slope)
            verdict = f"the line reaches {IMAGE_GAIN_GOAL:+.0f} at about {needed:,.0f} training scenes"
        else:
            verdict = (f"the gain does not grow there (a rise within {TWIN_LEVEL} points across those sizes is "
                       "noise): more scenes of this kind are not predicted to reach the goal")
        lines.append(f"- {base}, {_model_name(curve[0])}, noise={noise}: image gain at the tuned threshold by training "
                     f"scenes {listed}; over {', '.join(str(n) for n in fit)} it grows {slope:+.1f} points per doubling "
                     f"and {verdict} (see the run-to-run spread).")
    return lines


def twin_lead_trends(curves: dict[tuple, list[dict]], rows: list[dict] | None = None) -> list[str]:
    """What the learning curve predicts for the FCN's own context: for each path-channel model's curve with its
    per-pixel twin (PATH_TWIN_OF, trained alike) at >= TREND_POINTS sizes, the full model's lead over the twin at
    the threshold each one's validation scenes choose (robust to a last epoch that drifts in calibration) and on
    the scene-dependent proposals at p = 0.5 (means over the replicates of `rows` that have their own twin), a
    least-squares line of the tuned lead in log2(training scenes) over the largest TREND_POINTS sizes, and where
    that line crosses zero. A line within TWIN_LEVEL points of zero at the largest size is level, not a lead."""
    rows = rows or []
    pool = rows or [r for curve in curves.values() for r in curve]
    lines = []
    for key, curve in sorted(curves.items(), key=lambda kv: (kv[0][0], kv[0][1], VARIANTS.index(kv[0][2]))):
        base, noise, _, network, *_ = key
        twin_variant = PATH_TWIN_OF.get(network or curve[0].get("variant"))
        if _is_baseline(curve[0]) or twin_variant is None:
            continue
        leads, dep_leads, counts = {}, {}, {}
        for full in curve:
            pairs = [(r, find_variant(pool, r, twin_variant)) for r in [full, *replicates_of(full, rows)]]
            pairs = [(r, t) for r, t in pairs if t is not None and _tuned(r) is not None and _tuned(t) is not None]
            if not pairs:
                continue
            n = full["scenes"]["train"]
            leads[n] = float(np.mean([_lead(_tuned(r), _tuned(t)) for r, t in pairs]))
            dep = [_lead((_dependent(r) or {}).get("accuracy"), (_dependent(t) or {}).get("accuracy")) for r, t in pairs]
            dep_leads[n] = None if any(d is None for d in dep) else float(np.mean(dep))
            counts[n] = len(pairs)
        shared = sorted(leads)
        if len(shared) < TREND_POINTS:
            continue
        fit, slope, intercept = _log2_line(leads)
        listed = ", ".join(f"{n}: {leads[n]:+.1f}" + ("" if dep_leads[n] is None else f" / {dep_leads[n]:+.1f}")
                           + (f" (mean of {counts[n]} replicates)" if counts[n] > 1 else "") for n in shared)
        last = fit[-1]
        slope = slope if abs(slope) > 1e-9 else 0.0  # a flat line (float noise) crosses nowhere
        at_last = intercept + slope * np.log2(last)
        if abs(at_last) < TWIN_LEVEL:
            verdict = f"the line is level with the twin at {last} scenes (within {TWIN_LEVEL} points)"
        elif _grows(fit, slope) and at_last < 0:
            crossing = 2 ** (-intercept / slope)
            verdict = f"the line crosses zero at about {crossing:,.0f} training scenes"
        elif at_last > 0:
            verdict = f"the line is above zero at {last} scenes"
        else:
            verdict = (f"the lead does not grow there (a rise within {TWIN_LEVEL} points across those sizes is "
                       "noise): more scenes of this kind are not predicted to put the FCN ahead")
        lines.append(f"- {base}, {_model_name(curve[0])}, noise={noise}: lead over {VARIANT_NAMES[twin_variant]} by "
                     f"training scenes, at the tuned threshold / on the scene-dependent proposals at p = 0.5: {listed}; "
                     f"over {', '.join(str(n) for n in fit)} the tuned lead grows {slope:+.1f} points per doubling and "
                     f"{verdict} (see the run-to-run spread).")
    return lines


def _curve_name(curve: list[dict], noise: str) -> str:
    return f"{_model_name(curve[0])}, {noise}"


def curve_colors(curves: dict[tuple, list[dict]], palette: list[str]) -> dict[str, str]:
    """{curve name: colour}: one colour per model and noise, the same in every experiment's panel (in the
    order the curves come, cycling through `palette`)."""
    colors: dict[str, str] = {}
    for (_, noise, *_), curve in curves.items():
        colors.setdefault(_curve_name(curve, noise), palette[len(colors) % len(palette)])
    return colors


def learning_curve_section(rows: list[dict], out: Path, figures_dir: Path) -> list[str]:
    curves = learning_curves(rows)
    if not curves:
        return []
    sizes = sorted({r["scenes"]["train"] for c in curves.values() for r in c})
    lines = ["## Learning curve (test accuracy %, overall / scene-dependent, by training scenes)", "",
             "| experiment | noise | model | " + " | ".join(str(n) for n in sizes) + " |",
             "|---|---|---|" + "---:|" * len(sizes)]
    for (base, noise, variant, *_), curve in sorted(curves.items(), key=lambda kv: (kv[0][0], kv[0][1],
                                                                                      VARIANTS.index(kv[0][2]))):
        by_size = {r["scenes"]["train"]: r for r in curve}
        cells = [("" if n not in by_size else f"{_pct(by_size[n]['metrics']['accuracy'])} / {_dep_txt(by_size[n])}")
                 for n in sizes]
        lines.append(f"| {base} | {noise} | {_model_name(curve[0])} | " + " | ".join(cells) + " |")
    if any(_tuned(r) is not None for c in curves.values() for r in c):
        lines += ["", "The same runs at the threshold their validation scenes choose, and threshold-free (accuracy at "
                  "the tuned threshold / AUROC, %):", "",
                  "| experiment | noise | model | " + " | ".join(str(n) for n in sizes) + " |",
                  "|---|---|---|" + "---:|" * len(sizes)]
        for (base, noise, variant, *_), curve in sorted(curves.items(), key=lambda kv: (kv[0][0], kv[0][1],
                                                                                          VARIANTS.index(kv[0][2]))):
            by_size = {r["scenes"]["train"]: r for r in curve}
            cells = [("" if n not in by_size else f"{_pct(_tuned(by_size[n]))} / {_auroc(by_size[n])}") for n in sizes]
            lines.append(f"| {base} | {noise} | {_model_name(curve[0])} | " + " | ".join(cells) + " |")
    trends = image_gain_trends(curves, rows)
    if trends:
        lines += ["", f"What the curve predicts for the image gain (goal >= {IMAGE_GAIN_GOAL:.0f} points on the new "
                  f"protocol): a straight line in log2(training scenes) through the largest {TREND_POINTS} sizes "
                  "with a blanked twin.", ""] + trends
    twin_trends = twin_lead_trends(curves, rows)
    if twin_trends:
        lines += ["", "What the curve predicts for the FCN's own context (its lead over the per-pixel model with the "
                  f"same path channels at the tuned threshold; goal > 0): a straight line in log2(training scenes) through the largest "
                  f"{TREND_POINTS} sizes with that twin.", ""] + twin_trends
    try:
        from components.evaluate.figures import _pyplot

        plt = _pyplot()
        from matplotlib.lines import Line2D

        bases = sorted({k[0] for k in curves})
        colors = curve_colors(curves, plt.rcParams["axes.prop_cycle"].by_key()["color"])
        fig, axes = plt.subplots(1, len(bases), figsize=(5.5 * len(bases), 3.8), dpi=100, squeeze=False)
        for ax, base in zip(axes[0], bases):
            for (b, noise, variant, *_), curve in curves.items():
                if b != base:
                    continue
                n = [r["scenes"]["train"] for r in curve]
                color = colors[_curve_name(curve, noise)]
                ax.plot(n, [100 * r["metrics"]["accuracy"] for r in curve], "o-", color=color)
                dep = [(_dependent(r) or {}).get("accuracy") for r in curve]
                if all(d is not None for d in dep):
                    ax.plot(n, [100 * d for d in dep], "s--", color=color)
            ax.set_xscale("log")
            ax.set_xticks(sizes, [str(size) for size in sizes])
            ax.minorticks_off()
            ax.set_xlabel("training scenes")
            ax.set_ylabel("test accuracy %")
            ax.set_title(base)
        # one legend under the panels: a model keeps its colour in every panel, and no panel's legend covers another
        handles = [Line2D([], [], color=color, marker="o") for color in colors.values()] + [
            Line2D([], [], color="gray", marker="o", linestyle="-"), Line2D([], [], color="gray", marker="s", linestyle="--")]
        fig.legend(handles, list(colors) + ["all test proposals", "scene-dependent proposals"], fontsize=7,
                   loc="upper center", bbox_to_anchor=(0.5, 0.0), ncol=2)
        figures_dir.mkdir(parents=True, exist_ok=True)
        path = figures_dir / "learning_curve.png"
        fig.tight_layout()
        fig.savefig(path, bbox_inches="tight")
        plt.close(fig)
        rel = path.relative_to(out.parent) if path.is_relative_to(out.parent) else path
        lines += ["", f"![learning curve]({rel})"]
    except ImportError:  # matplotlib is a dependency; a broken install only loses the picture
        pass
    return lines + [""]


def protocol_notes(rows: list[dict]) -> list[str]:
    """How every row's protocol differs from the seed's, beyond the per-row scene counts."""
    out = ["- Robot: the Franka Panda of pybullet_data (the seed: ABB YuMi); planner: the snap planner on FCL and "
           "pybullet (the seed: OpenRAVE); depth from pybullet's renderer (the seed: Blender).",
           "- Objects: procedural meshes (trimesh) in place of ShapeNet; validation scenes use objects of their own, "
           "apart from the train and test objects (corpus.val_fraction)."]
    if any(r.get("base") == "tabletop_3dnet" and not r.get("real_meshes") for r in rows):
        out.append("- tabletop_3dnet is the procedural 33-class stand-in (corpus clutter33) for 3DNet: no real 3DNet "
                   "meshes were used.")
    images = sorted({r["image"] for r in rows})
    widths = sorted({str(r["width"]) for r in rows if r["width"] is not None})  # per-pixel models have none
    out.append(f"- Images {', '.join(images)} (the seed: 640x480); network width {', '.join(widths)} of VGG16's channels "
               "(the seed: 1.0).")
    trains = sorted({r["scenes"]["train"] for r in rows})
    out.append(f"- Training scenes per run: {', '.join(map(str, trains))} (the seed: about 1000-1500).")
    if any(r.get("base", "").startswith("varied_") for r in rows):
        out.append("- varied_* rows are this project's protocol, not the seed's: the environment varies per scene and "
                   "distractor obstacles stand among the targets (docs/worlds.md); they have no seed figure.")
    return out


def _section(title: str, intro: str | None, table: list[str], footer: list[str] = ()) -> list[str]:
    """A report section: its heading, an optional paragraph, a table and footer lines (a summary), or nothing
    when the table has no rows (a header and its rule line only)."""
    if len(table) <= 2:
        return []
    return [f"## {title}", "", *([intro, ""] if intro else []), *table, "", *([*footer, ""] if footer else [])]


def render_report(rows: list[dict], out: Path, figures_dir: Path, commands: list[str]) -> str:
    rows = sorted(rows, key=_sort_key)
    lines = ["# Results", "",
             f"Generated by `python -m pipeline.report` from {len(rows)} run manifests on {date.today().isoformat()}; "
             "do not edit by hand. Accuracy and safety (precision of \"reachable\") in %, p rounded at 0.5 on "
             "proposal pixels of the test scenes, beside the seed's figures.", ""]
    if commands:
        lines += ["Produced with:", "", "```bash", *commands, "```", ""]
    lines += main_table(rows)
    lines += ["", f"A verdict \"beats the seed\" stands only where the full model also beats its context-free and its "
              f"depth-blanked baseline (and a path-channel model its per-pixel twin with the same path channels) on "
              f"the scene-dependent test proposals by more than {TWIN_LEVEL} points (the replicates' spread) at "
              f"p = 0.5 and at the thresholds each one's validation scenes choose, the "
              f"95% interval of that lead (a paired bootstrap over the test scenes) above 0, and "
              f"clears the majority class by "
              f"{MAJORITY_MARGIN:.0f} points, in every replicate of the setting where there are several "
              f"(`+train.replicate`); otherwise the verdict says which of these fails or was not measured. A verdict "
              f"of a single run can flip in a replicate: see the run-to-run spread below. "
              "Label noise: the share of test proposals whose label disagrees with the majority of their "
              "neighbouring proposals (plan_check's `label_noise`). Majority: always predicting the training set's "
              "majority class.", "", "Protocol differences from the seed:", "", *protocol_notes(rows), ""]
    image = image_table(rows)
    if len(image) > 2:
        lines += ["## What the image adds", "",
                  "Scene-dependent: test proposals whose label changes when they are labelled again with their own "
                  "object alone in the environment's nominal setting (same IK solutions, same planner; the `reference` "
                  "stage). Only the rest of the scene decides them. Context-free: the same 8 inputs at the proposal's "
                  "own pixel (1x1 convolutions), trained the same way. Blanked: the same model with depth zeroed (it "
                  "still sees the proposal channels, which outline every object). Scene-blind oracle: predicting each "
                  "proposal's object-alone label (wrong on every scene-dependent proposal by construction). Gains in "
                  "accuracy points. The scene-dependent subset is one-sided: the rest of the scene only takes "
                  "reachability away, so a model that predicts \"unreachable\" more often scores higher on it. "
                  "\"Blocked by the scene?\" asks the question both ways: among the test proposals reachable with "
                  "their own object alone, the balanced accuracy (mean of the recall on those the scene leaves "
                  "reachable and the specificity on those it blocks; 50 for any constant prediction).",
                  "", *image, ""]
    lines += _section(
        "Accuracy at a threshold chosen on the validation scenes",
        "The focal loss (alpha 0.25 on the reachable class) pulls every model towards \"unreachable\", each by its "
        "own amount, so accuracy at p = 0.5 compares operating points as well as models. Here each model's own "
        "validation scenes (objects apart from the train and test objects) choose the threshold of highest "
        "accuracy, and the test scenes are scored at it. Gains in accuracy points, full minus baseline.",
        tuned_table(rows))
    lines += _section("Accuracy by label reason (%)", None, reason_table(rows))
    lines += _section(
        "Safety calibrated on unseen objects",
        "The validation scenes (objects apart from the train and test objects) choose the lowest threshold "
        "whose validation safety holds at the target, predicting at least the stated number of proposals, "
        "with the Wilson lower bound of that safety at the target; the test scenes show what it reaches.",
        calibration_table(rows))
    lines += _section(
        "Run-to-run spread",
        "The same setting trained again from another initialisation and batch order (`+train.replicate=N`; "
        "same scenes and labels). Image gain: full minus blanked accuracy, each replicate against its own "
        "blanked twin; context gain: full minus context-free accuracy on the scene-dependent proposals. A "
        "gain smaller than the range of the replicates is not a finding.", spread_table(rows))
    lines += _section(
        "Leads over the baselines, with 95% intervals",
        "Each full model against each baseline on the same test proposals: accuracy at p = 0.5, full minus "
        "baseline in points, with the 95% interval of a paired bootstrap over the test scenes (2,000 "
        "resamples of whole scenes, so that the proposals of one scene count as one draw; "
        "components/evaluate/paired.py). Bold: the interval excludes 0. The interval covers which test "
        "scenes were drawn, not the training's own randomness (initialisation, batch order): the replicates "
        "above measure that, and a lead must clear both.",
        *paired_table(rows))
    lines += _section(
        "The FCN and its per-pixel twin: the same predictions?",
        "Where a setting has two or more trainings of the full model or of its per-pixel twin (the same "
        "inputs, path channels included, through 1x1 convolutions: it never sees a neighbouring pixel), how "
        "often two runs' predictions differ on the test proposals, each run at the threshold its own validation "
        "scenes chose (an ensemble at its members' mean threshold): two trainings of one model "
        "(another initialisation and batch order), and the FCN against the twin; the proposals every run "
        "gets wrong; and the accuracy of each model's mean probability over k of its runs. Each pair is "
        "listed. Where the FCN and the twin disagree (on average over their pairs) no more often than the most "
        "two trainings of one model disagree, the FCN's context changes its predictions no more than the "
        "training's noise does.",
        *agreement_table(rows))
    lines += _section(
        "The goals of issue 10, met or not",
        "Each full model against the goals it is held to: it beats its context-free baseline (accuracy at "
        "p = 0.5, points) overall and on the scene-dependent proposals; on the new protocol (varied_*) it "
        "beats the blanked and the context-free baselines by 10 points; where a row has at least "
        f"{GOAL_SD_MIN} scene-dependent test proposals, 85% accuracy on them and a context gain of 25 points; "
        "a calibrated threshold (target 0.95, chosen on validation scenes of unseen objects) reaches 0.93 "
        "test safety (\"no threshold\": none reaches the target on the validation scenes, not met); "
        "tabletop_3dnet clears its majority class by 10 points with a recall of 50%. \"-\": the goal does not apply; n/a: a run it "
        "needs (a baseline trained alike) is missing. What was tried where a goal is not met (width, "
        "resolution, scenes, epochs, loss weighting, schedules, weight averaging and decay, corpus size, "
        "input channels), what the learning curve predicts and which setting should reach it on a GPU "
        "(`scale=paper`: 640x480, full width) are in docs/experiments.md.",
        *goal_table(rows))
    lines += learning_curve_section(rows, out, figures_dir)
    remarks = notes(rows)
    if remarks:
        lines += ["## Notes (generated from the rows above)", "", *remarks, ""]
    figure_lines = []
    for r in rows:
        if _is_baseline(r):
            continue
        path = prediction_figure(r, figures_dir)
        if path is not None:
            label = FIGURES.get(r["experiment"], "")
            rel = path.relative_to(out.parent) if path.is_relative_to(out.parent) else path
            suffix = f" (the seed's {label})" if label else ""
            figure_lines += [f"### {r['experiment']}, {_model_name(r)}, noise={r['noise']}, "
                             f"{r['scenes']['train']} training scenes{suffix}",
                             "", f"![prediction beside ground truth]({rel})", ""]
    if figure_lines:
        lines += ["## Prediction beside ground truth", "", *figure_lines]
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m pipeline.report", description=__doc__.split("\n")[0])
    parser.add_argument("paths", nargs="+", type=Path, help="run dirs, multirun dirs or manifest.json files")
    parser.add_argument("--out", type=Path, default=Path("docs/results.md"))
    parser.add_argument("--figures", type=Path, default=None,
                        help="default: <out's folder>/img/<out's name>, so that a report beside docs/results.md "
                             "(docs/results_<date>.md) leaves results.md's figures as they are")
    parser.add_argument("--command", action="append", default=[], help="a command to list as how the runs were made")
    args = parser.parse_args(argv)
    try:
        manifests = find_manifests(args.paths)
    except FileNotFoundError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    rows = [row for row in (summarise(m) for m in manifests) if row is not None]
    if not rows:
        print("error: no manifest with metrics (did the runs finish?)", file=sys.stderr)
        return 2
    figures = args.figures or args.out.parent / "img" / args.out.stem
    text = render_report(rows, args.out.resolve(), figures.resolve(), args.command)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(text)
    print(f"wrote {args.out} ({len(rows)} runs)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
