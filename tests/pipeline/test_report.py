"""The report's generated notes, on synthetic rows (the smoke DAG test covers reading real manifests)."""
import numpy as np

from pipeline.report import notes, protocol_differences


def _row(experiment, noise="none", accuracy=0.9, safety=0.9, blank_depth=False, train=300, label_noise=0.05):
    # as pipeline.report reads a manifest: a blanked row names its network and the experiment it is the twin of
    return {"experiment": experiment, "base": experiment.removesuffix("_blind"), "network": "fcn_pixel",
            "variant": "blind" if blank_depth else "fcn_pixel",
            "noise": noise, "blank_depth": blank_depth, "image": "160x120", "width": 0.25,
            "epochs": 20, "scenes": {"train": train, "val": 20, "test": 20}, "label_noise": label_noise,
            "metrics": {"accuracy": accuracy, "safety": safety, "recall": 0.7, "auroc": 0.9,
                        "majority": {"accuracy": 0.6}}}


def test_protocol_differences_name_counts_image_and_width():
    diffs = protocol_differences(_row("box_mugs"))
    assert any("300 training scenes (the seed: ~1000)" in d for d in diffs)
    assert any("160x120" in d for d in diffs) and any("width 0.25" in d for d in diffs)
    mixed = _row("mixed_mugs", train=600)
    assert any("(the seed: 1000 + 1000)" in d for d in protocol_differences(mixed))
    full = dict(_row("box_mugs", train=1000), image="640x480", width=1.0)
    assert protocol_differences(full) == []


def test_notes_explain_rows_below_the_seed_and_compare_baselines():
    rows = [_row("tabletop_mugs", accuracy=0.88, safety=0.92),
            _row("tabletop_mugs_blind", accuracy=0.87, safety=0.93, blank_depth=True),
            _row("tabletop_mugs_untargeted", accuracy=0.59, safety=None),
            _row("tabletop_3dnet", accuracy=0.85, safety=0.60, label_noise=0.11)]  # seed 80.5 / 63.6: safety below
    text = "\n".join(notes(rows))
    assert "tabletop_3dnet, noise=none: below the seed" in text and "safety 60.0 vs 63.6" in text
    assert "label noise 11.0 (tabletop_mugs: 5.0)" in text
    assert "tabletop_mugs, noise=none: below" not in text  # 88/92 beats 80.5/75.3
    assert "Does the image matter?" in text and "+1.0 points" in text
    assert "88.0 vs 59.0 accuracy" in text
    assert "above the majority class" not in text  # 85 vs 60: far above
    untargeted_blind = _row("tabletop_mugs_untargeted", accuracy=0.51, safety=None, blank_depth=True)
    assert "vs 51.0 accuracy" not in "\n".join(notes(rows + [untargeted_blind]))  # the losses of full models only
    # each untargeted replicate beside the targeted run of its own replicate
    pair = [dict(_row("tabletop_mugs", accuracy=0.95), replicate=1), dict(_row("tabletop_mugs_untargeted", accuracy=0.7),
                                                                          replicate=1)]
    assert "95.0 vs 70.0 accuracy" in "\n".join(notes(rows + pair)) and "88.0 vs 70.0" not in "\n".join(notes(rows + pair))
    close = "\n".join(notes([_row("tabletop_3dnet", accuracy=0.62, safety=0.7)]))
    assert ("tabletop_3dnet, VGG16-FCN + pixel path, noise=none, 300 training scenes: only 2.0 points above the "
            "majority class") in close


def _variant_row(variant, accuracy, dependent, majority=0.6, experiment="tabletop_mugs"):
    row = _row(experiment, accuracy=accuracy, safety=0.95, blank_depth=variant == "blind")
    row.update(variant=variant, base="tabletop_mugs", network="fcn_pixel" if variant == "blind" else variant)
    row["metrics"].update(scene_dependent={"accuracy": dependent, "n_proposals": 150, "share": 0.04},
                          majority={"accuracy": majority})
    return row


def test_verdict_holds_only_against_its_baselines():
    from pipeline.report import _verdict, image_table

    full = _variant_row("fcn_pixel", 0.92, 0.85)
    rows = [full, _variant_row("context_free", 0.91, 0.50), _variant_row("blind", 0.90, 0.80)]
    assert _verdict(full, rows) == "beats the seed; holds against its baselines"
    assert _verdict(rows[1], rows) == "baseline"
    weak = [full, _variant_row("context_free", 0.91, 0.90), rows[2]]  # context-free better where the scene decides
    text = _verdict(full, weak)
    assert text.startswith("beats the seed's figures only") and "context-free" in text and "85.0 vs 90.0" in text
    assert "unverified" in _verdict(full, [full]) and "no such run" in _verdict(full, [full])
    ablation = [{**r, "experiment": "tabletop_mugs_untargeted"} for r in rows]  # the untargeted loss: no seed claim
    assert _verdict(ablation[0], ablation) == "ablation: compare with the targeted row; holds against its baselines"
    near_majority = _variant_row("fcn_pixel", 0.92, 0.85, majority=0.9)
    assert "majority class by >= 5 points (+2.0)" in _verdict(near_majority, [near_majority, *rows[1:]])
    table = "\n".join(image_table(rows))
    assert "| +35.0 |" in table  # context gain: 85 - 50 on the scene-dependent subset
    assert "+2.0 / +5.0" in table  # image gain: overall and on the scene-dependent subset


def test_replicates_pair_with_their_own_baselines_and_show_their_spread():
    from pipeline.report import _verdict, find_variant, spread_table

    def rep(variant, accuracy, dependent, replicate):
        return {**_variant_row(variant, accuracy, dependent), "replicate": replicate}

    rows = [rep("fcn_pixel", 0.92, 0.85, 0), rep("blind", 0.90, 0.80, 0), rep("context_free", 0.91, 0.50, 0),
            rep("fcn_pixel", 0.88, 0.78, 1), rep("blind", 0.89, 0.82, 1), rep("context_free", 0.90, 0.52, 1)]
    assert "holds against its baselines" in _verdict(rows[0], rows[:3])
    assert "fails" in _verdict(rows[3], rows) and "78.0 vs 82.0" in _verdict(rows[3], rows)  # its own replicate's blind
    table = "\n".join(spread_table(rows))
    assert "| 2 | 92.0 / 88.0; 90.0, 4.0 |" in table  # the full model: each, mean and range
    assert "+2.0 / -1.0" in table  # image gain per replicate: it does not hold in replicate 1
    # a setting trained otherwise (here with a weight average) is a spread of its own, not more replicates
    averaged = [{**r, "training": "weight average 0.999"} for r in rows]
    table = "\n".join(spread_table(rows + averaged))
    assert table.count("| 2 | 92.0 / 88.0; 90.0, 4.0 |") == 2 and "| 4 |" not in table
    assert "(weight average 0.999)" in table
    # other labelled scenes (another corpus, say) are another setting too, and pair with their own baselines
    other_scenes = [{**r, "labels": "other"} for r in rows]
    table = "\n".join(spread_table(rows + other_scenes))
    assert table.count("| 2 | 92.0 / 88.0; 90.0, 4.0 |") == 2
    assert find_variant(rows + other_scenes, other_scenes[0], "blind") is other_scenes[1]


def test_blocked_by_the_scene_is_balanced(tmp_path):
    import numpy as np

    from pipeline.report import blocking_metrics
    from pipeline.engine.stage import StageOutput
    from pipeline.engine.store import Store

    store = Store(tmp_path)
    store.prepare()
    reference = np.array([1, 1, 1, 1, 0, 1], bool)
    reachable = np.array([1, 1, 0, 0, 0, 1], bool)  # proposals 2, 3: blocked by the scene
    p = np.array([0.9, 0.2, 0.1, 0.7, 0.9, 0.6], np.float32)
    path = store.write("evaluate", "e", StageOutput({"proposals/p": p, "proposals/reachable": reachable,
                                                    "proposals/reference": reference}), {"stage": "evaluate"})
    out = blocking_metrics([{"stage": "evaluate", "path": str(path)}])
    assert (out["n_free"], out["n_blocked"]) == (3, 2)
    assert out["recall_free"] == 2 / 3 and out["specificity_blocked"] == 0.5
    assert abs(out["balanced_accuracy"] - (2 / 3 + 0.5) / 2) < 1e-12
    always = store.write("evaluate", "a", StageOutput({"proposals/p": np.ones(6, np.float32), "proposals/reachable":
                                                       reachable, "proposals/reference": reference}), {"stage": "evaluate"})
    assert blocking_metrics([{"stage": "evaluate", "path": str(always)}])["balanced_accuracy"] == 0.5


def test_a_verdict_must_hold_in_every_replicate():
    from pipeline.report import _verdict

    def rep(variant, accuracy, dependent, replicate):
        return {**_variant_row(variant, accuracy, dependent), "replicate": replicate}

    rows = [rep("fcn_pixel", 0.92, 0.85, 0), rep("blind", 0.90, 0.80, 0), rep("context_free", 0.91, 0.50, 0),
            rep("fcn_pixel", 0.88, 0.78, 1), rep("blind", 0.89, 0.82, 1), rep("context_free", 0.90, 0.52, 1)]
    text = _verdict(rows[0], rows)  # holds in replicate 0, not in replicate 1
    assert "fails" in text and "in replicate 1" in text
    assert "holds against its baselines" in _verdict(rows[0], rows[:3])  # alone, it would stand


def test_a_blanked_row_is_compared_with_its_own_twin_only():
    rows = [_row("varied_tabletop", accuracy=0.71), _row("varied_tabletop", accuracy=0.79, train=1200),
            _row("varied_tabletop_blind", accuracy=0.75, blank_depth=True, train=1200)]
    text = "\n".join(notes(rows))
    assert "varied_tabletop, VGG16-FCN + pixel path, noise=none, 1200 training scenes: accuracy 79.0" in text
    assert "+4.0 points" in text and "71.0 with the depth image" not in text


def test_tuned_table_scores_each_model_at_its_own_validation_threshold():
    from pipeline.report import tuned_table

    full = _variant_row("fcn_pixel", 0.79, 0.7)
    cf, blind = _variant_row("context_free", 0.71, 0.69), _variant_row("blind", 0.75, 0.6)
    for row, threshold, acc in ((full, 0.40, 0.818), (cf, 0.51, 0.713), (blind, 0.51, 0.754)):
        row["metrics"]["tuned"] = {"threshold": threshold, "test_accuracy": acc}
    (line,) = tuned_table([full, cf, blind])[2:]  # one row: the full model's; baselines are its columns
    assert "| 0.40 / 0.51 / 0.51 |" in line and "| 79.0 / 71.0 / 75.0 |" in line
    assert "| 81.8 / 71.3 / 75.4 | +6.4 | +10.5 |" in line
    del blind["metrics"]["tuned"]  # an evaluate from before the tuned threshold: no figure, no gain
    assert "| 81.8 / 71.3 / n/a | n/a | +10.5 |" in tuned_table([full, cf, blind])[2]


def test_learning_curve_lists_each_size_at_p_half_and_at_the_tuned_threshold(tmp_path):
    from pipeline.report import learning_curve_section

    small, large = _row("varied_tabletop", accuracy=0.70, train=150), _row("varied_tabletop", accuracy=0.80, train=1200)
    small["metrics"]["tuned"], large["metrics"]["tuned"] = {"test_accuracy": 0.72}, {"test_accuracy": 0.818}
    large["metrics"]["auroc"] = 0.894
    text = "\n".join(learning_curve_section([large, small], tmp_path / "results.md", tmp_path / "img"))
    assert "| varied_tabletop | none | VGG16-FCN + pixel path | 70.0 / n/a | 80.0 / n/a |" in text
    assert "| varied_tabletop | none | VGG16-FCN + pixel path | 72.0 / 90.0 | 81.8 / 89.4 |" in text
    # a row trained otherwise at one size joins no curve of the default rows (it has no second size)
    other = {**_row("varied_tabletop", accuracy=0.60, train=1200), "training": "weight decay 0.0001"}
    text = "\n".join(learning_curve_section([large, small, other], tmp_path / "results.md", tmp_path / "img"))
    assert "| 70.0 / n/a | 80.0 / n/a |" in text and "60.0" not in text


def test_a_model_keeps_its_colour_in_every_panel_of_the_learning_curve(tmp_path):
    from pipeline.report import curve_colors, learning_curve_section, learning_curves

    rows = [_row(base, accuracy=a, train=n) for base in ("tabletop_mugs", "varied_tabletop")
            for a, n in ((0.7, 150), (0.8, 1200))]
    rows += [{**_row(base, accuracy=a, train=n), "variant": "blind"} for base in ("tabletop_mugs", "varied_tabletop")
             for a, n in ((0.6, 150), (0.65, 1200))]
    curves = learning_curves(rows)
    assert len(curves) == 4
    colors = curve_colors(curves, ["red", "blue", "green"])
    assert len(colors) == 2 and set(colors.values()) == {"red", "blue"}  # two models, one colour each, both panels
    learning_curve_section(rows, tmp_path / "results.md", tmp_path / "img")
    assert (tmp_path / "img" / "learning_curve.png").stat().st_size > 0


def test_rows_trained_otherwise_pair_with_baselines_trained_alike():
    from pipeline.report import _model_name, find_variant, training_settings

    def settings(config: dict, **kwargs) -> str:  # a run of this project's schedule (the rest as in config)
        return training_settings({**config, "train": {"lr_schedule": "cosine", **config.get("train", {})}}, **kwargs)

    # the rate's schedule against the project's (conf/config.yaml: cosine since session 31); a run made before
    # the key had the constant rate
    assert training_settings({"loss": {"alpha": 0.25}, "train": {"lr_schedule": "cosine"}}) == ""
    assert training_settings({"loss": {"alpha": 0.25}, "train": {}}) == "lr constant"
    assert training_settings({"loss": {"alpha": 0.5}, "train": {"lr_schedule": "constant"}}) == \
        "loss.alpha=0.5, lr constant"
    # an experiment that sets its own alpha (tabletop_3dnet: 0.5) is named only where a run differs from it
    assert settings({"name": "tabletop_3dnet", "loss": {"alpha": 0.5}}) == ""
    assert settings({"name": "tabletop_3dnet", "loss": {"alpha": 0.25}}) == "loss.alpha=0.25"
    assert settings({"name": "tabletop_mugs", "loss": {"alpha": 0.5}}) == "loss.alpha=0.5"
    assert settings({"train": {"ema_decay": 0.999}}) == "weight average 0.999"
    assert settings({"train": {"reason_weight": 0.1}}) == "reason loss 0.1"
    assert settings({"train": {"weight_decay": 0.0005},
                     "corpus": {"name": "mugs_bowls", "instances_per_class": 200}}) == \
        "weight decay 0.0005, 200 instances a class"
    # each corpus's own default count is no difference (clutter33, tabletop_3dnet's corpus, has 20 a class)
    assert settings({"corpus": {"name": "clutter33", "instances_per_class": 20}}) == ""
    assert settings({"corpus": {"name": "clutter33", "instances_per_class": 50}}) == "50 instances a class"
    # the Kinect model's sensor size against conf/noise/kinect.yaml's (640 px); a run made before the option ran
    # the model on the image itself
    assert settings({"noise": {"name": "kinect", "sensor_width_px": 640}}) == ""
    assert settings({"noise": {"name": "kinect", "sensor_width_px": 0}}) == "Kinect at the image's size"
    assert settings({"noise": {"name": "kinect"}}) == "Kinect at the image's size"
    assert settings({"noise": {"name": "kinect", "sensor_width_px": 1280}}) == "Kinect sensor 1280 px wide"
    assert settings({"noise": {"name": "dexnet"}}) == ""
    # a context dropout rate other than the model file's (fcn_pixel: 0.5); off is the network's name's business
    assert settings({"model": {"name": "fcn_pixel", "context_dropout": 0.5}}) == ""
    assert settings({"model": {"name": "fcn_pixel", "context_dropout": 0.75}}) == "context dropout 0.75"
    assert settings({"model": {"name": "fcn_pixel", "context_dropout": 0.0}}) == ""
    # the head's widths against the model's own yaml (fcn_pixel: 16 context channels, 64 hidden)
    assert settings({"model": {"name": "fcn_pixel", "context_channels": 16, "pixel_hidden": 64}}) == ""
    assert settings({"model": {"name": "fcn_pixel", "context_channels": 64, "pixel_hidden": 64}}) == \
        "context channels 64"
    # the path channels' settings, where the model reads them, against the default model's yaml (fcn_pixel:
    # path_clearance true) or else PathChannelParams' defaults; the per-pixel twin (pixel_mlp) alike
    path = {"name": "fcn_pixel", "ik_channels": True, "path_channels": True}
    assert settings({"model": {**path, "path_samples": 32, "path_footprint": "none", "path_clearance": True}}) == ""
    assert settings({"model": {**path, "name": "pixel_mlp", "path_samples": 32, "path_clearance": True}}) == ""
    assert settings({"model": {**path, "path_samples": 16, "path_clearance": False}}) == \
        "path samples 16, path clearance false"
    # a run made before session 27 (no path_samples in its config) read 8 samples
    assert settings({"model": {**path, "path_clearance": True}}) == "path samples 8"
    now = {**path, "path_samples": 32, "path_clearance": True}
    assert settings({"model": {**now, "path_footprint": "arm"}}) == "path footprint arm"
    assert settings({"model": {**now, "path_hole_window": 9}}) == "path hole window 9"
    assert settings({"model": {**now, "path_points": True}}) == "path points true"
    # a run made before the keys (sessions 14-16) read 8 samples and no clearance
    assert settings({"model": path}) == "path samples 8, path clearance false"
    assert settings({"model": {**path, "path_channels": False, "path_samples": 32}}) == ""
    assert settings({"model": {**path, "path_samples": 8, "path_clearance": True}}, path=False) == ""
    default_blind = {**_variant_row("blind", 0.86, 0.9), "training": ""}
    alpha_blind = {**_variant_row("blind", 0.88, 0.8), "training": "loss.alpha=0.5"}
    wide_blind = {**_variant_row("blind", 0.87, 0.8), "training": "", "width": 0.5}
    full = {**_variant_row("fcn_pixel", 0.89, 0.85), "training": "loss.alpha=0.5"}
    rows = [default_blind, alpha_blind, wide_blind, full]
    assert find_variant(rows, full, "blind") is alpha_blind
    assert find_variant(rows, {**full, "training": "", "width": 0.5}, "blind") is wide_blind
    assert find_variant(rows, {**full, "training": "lr cosine"}, "blind") is None
    assert "(loss.alpha=0.5)" in _model_name(full)
    assert _model_name({**full, "image": "320x240"}).endswith("(loss.alpha=0.5) (320x240)")
    assert "160x120" not in _model_name({**full, "image": "160x120"})
    # a width other than the model file's own is named; the file's own width and per-pixel rows (no width) are not
    assert _model_name({**full, "model_file": "fcn_pixel", "width": 0.25}).endswith("(width 0.25)")
    assert "width" not in _model_name({**full, "model_file": "fcn_pixel", "width": 0.125})
    assert "width" not in _model_name({**full, "model_file": "pixel_mlp", "width": None})


def test_goal_table_says_which_goal_each_row_meets():
    from pipeline.report import goal_table

    def varied(variant, accuracy, dependent):
        row = _variant_row(variant, accuracy, dependent, experiment="varied_tabletop")
        row.update(base="varied_tabletop")
        return row

    full = varied("fcn_pixel", 0.80, 0.78)
    full["metrics"]["calibrated"] = {"target_safety": 0.95, "threshold": None, "test_safety": None}
    rows = [full, varied("context_free", 0.69, 0.50), varied("blind", 0.73, 0.64)]
    lines, summary = goal_table(rows)
    assert len(lines) == 3  # header, rule, the one full model (baselines get no row)
    cells = [c.strip() for c in lines[2].split("|")[5:-1]]
    assert cells[0] == "met +11.0 / met +28.0"  # beats context-free overall and on the scene-dependent proposals
    assert cells[1] == "**not met** +7.0 / met +11.0"  # image gain 7 < 10; lead over context-free 11 >= 10
    assert cells[2] == "**not met** 78.0 / met +28.0"  # 150 scene-dependent proposals: the 85% and +25 goals apply
    assert cells[3] == "**not met** no threshold" and cells[4] == "-"  # not tabletop_3dnet
    assert "- image gain >= 10 (new protocol): met in 0 of 1 rows where measured" in summary
    assert "- context gain >= 25: met in 1 of 1 rows where measured" in summary
    # a baseline right on 80% of the scene-dependent proposals leaves any model at most +20: said so
    near = varied("fcn_pixel", 0.80, 0.95)
    lines, summary = goal_table([near, varied("context_free", 0.69, 0.80), varied("blind", 0.73, 0.64)])
    assert lines[2].split("|")[7].strip() == \
        "met 95.0 / **not met** +15.0 (out of reach: at most +20.0, the baseline's 80.0)"
    assert any(line.startswith("- context gain >= 25: met in 0 of 1 rows where measured; out of reach in 1 ")
               for line in summary)
    # a gain short of 25 that a better model could reach is only not met
    lines, summary = goal_table([varied("fcn_pixel", 0.80, 0.70), varied("context_free", 0.69, 0.50)])
    assert lines[2].split("|")[7].strip() == "**not met** 70.0 / **not met** +20.0"
    assert not any("out of reach" in line for line in summary)
    # without its baselines a goal is unmeasured (n/a), never met
    lines, summary = goal_table([full])
    assert lines[2].split("|")[5].strip() == "n/a / n/a"
    assert not any("beats context-free" in line for line in summary)
    # the new-protocol goals do not apply to the seed's protocol
    mugs = _variant_row("fcn_pixel", 0.9, 0.7)
    assert goal_table([mugs])[0][2].split("|")[6].strip() == "-"



def test_the_context_gain_over_replicates_uses_every_run_of_the_model_and_of_its_baseline():
    from pipeline.report import goal_table

    def varied(variant, dependent, replicate=0):
        row = _variant_row(variant, 0.9, dependent, experiment="varied_tabletop")
        row.update(base="varied_tabletop", replicate=replicate)
        return row

    rows = [varied("fcn_pixel", 0.90), varied("fcn_pixel", 0.92, 1), varied("context_free", 0.67),
            varied("context_free", 0.61, 1), varied("context_free", 0.62, 2)]
    _, summary = goal_table(rows)
    # one row at a time: replicate 0 against its own baseline misses (+23.0), replicate 1 meets it (+31.0) ...
    assert "- context gain >= 25: met in 1 of 2 rows where measured" in summary
    # ... and over the runs: 91.0 - 63.3 = +27.7
    head = summary.index(next(line for line in summary if "over replicates" in line))
    assert "met in 1 of 1 settings" in summary[head]
    assert summary[head + 1].endswith("91.0 (90.0 / 92.0) minus 63.3 (67.0 / 61.0 / 62.0) = +27.7: met")
    # a setting trained once, with one baseline run, has no such line
    assert not any("over replicates" in line for line in goal_table(rows[:1] + rows[2:3])[1])


def test_learning_curve_projects_the_image_gain_from_its_largest_sizes():
    from pipeline.report import image_gain_trends, learning_curves

    rows = []
    # tuned gains +2 at 300, +4 at 600, +6 at 1200, +8 at 2400: 2 points per doubling, +10 at 4800 scenes
    for n, full, blind in ((150, 0.70, 0.71), (300, 0.72, 0.70), (600, 0.76, 0.72), (1200, 0.80, 0.74),
                           (2400, 0.83, 0.75)):
        f, b = _row("varied_tabletop", train=n), _row("varied_tabletop_blind", train=n, blank_depth=True)
        f["metrics"]["tuned"], b["metrics"]["tuned"] = {"test_accuracy": full}, {"test_accuracy": blind}
        rows += [f, b]
    (line,) = image_gain_trends(learning_curves(rows))
    assert "150: -1.0, 300: +2.0, 600: +4.0, 1200: +6.0, 2400: +8.0" in line
    assert "over 600, 1200, 2400 it grows +2.0 points per doubling" in line
    assert "reaches +10 at about 4,800 training scenes" in line
    # a gain that shrinks with the data predicts nothing
    for r in rows:
        if r["blank_depth"] and r["scenes"]["train"] == 2400:
            r["metrics"]["tuned"]["test_accuracy"] = 0.80
    (line,) = image_gain_trends(learning_curves(rows))
    assert "does not grow there" in line
    # a replicate with its own blanked twin joins its size's mean: (+3.0 + +1.0) / 2 at 2400
    f, b = _row("varied_tabletop", train=2400), _row("varied_tabletop_blind", train=2400, blank_depth=True)
    f["replicate"] = b["replicate"] = 1
    f["metrics"]["tuned"], b["metrics"]["tuned"] = {"test_accuracy": 0.83}, {"test_accuracy": 0.82}
    (line,) = image_gain_trends(learning_curves(rows + [f, b]), rows + [f, b])
    assert "2400: +2.0 (mean of 2 replicates)" in line
    # a rise within the replicates' spread (TWIN_LEVEL) across the fitted sizes is no growth: no projected size
    for r in rows:
        if r["blank_depth"] and r["scenes"]["train"] >= 600:
            full = next(f for f in rows if not f["blank_depth"] and f["scenes"]["train"] == r["scenes"]["train"])
            gain = {600: 0.040, 1200: 0.041, 2400: 0.042}[r["scenes"]["train"]]  # +0.1 a doubling
            r["metrics"]["tuned"]["test_accuracy"] = full["metrics"]["tuned"]["test_accuracy"] - gain
    (line,) = image_gain_trends(learning_curves(rows))
    assert "does not grow there" in line and "training scenes (see" not in line
    # a flat gain already above the goal says so
    for r in rows:
        if r["blank_depth"] and r["scenes"]["train"] >= 600:
            r["metrics"]["tuned"]["test_accuracy"] -= 0.10
    (line,) = image_gain_trends(learning_curves(rows))
    assert "above +10 at 2400 scenes already" in line
    # without a blanked twin at three sizes there is no trend
    assert image_gain_trends(learning_curves([r for r in rows if not r["blank_depth"] or r["scenes"]["train"] < 600])) == []


def test_learning_curve_projects_the_lead_over_the_per_pixel_twin():
    from pipeline.report import learning_curves, twin_lead_trends

    def path_row(variant, n, accuracy, dependent):
        row = _row("varied_tabletop", train=n, accuracy=accuracy)
        row.update(variant=variant, network=variant)
        row["metrics"]["tuned"] = {"test_accuracy": accuracy}
        row["metrics"]["scene_dependent"] = {"accuracy": dependent, "n_proposals": 2000, "share": 0.25}
        return row

    rows = []
    # leads -2.0 at 300, -1.0 at 600, 0.0 at 1200, +1.0 at 2400: +1.0 a doubling over the largest three
    for n, full, twin in ((300, 0.90, 0.92), (600, 0.91, 0.92), (1200, 0.92, 0.92), (2400, 0.93, 0.92)):
        rows += [path_row("fcn_pixel_ik_path", n, full, full - 0.01), path_row("context_free_ik_path", n, twin, twin)]
    (line,) = twin_lead_trends(learning_curves(rows))
    assert "300: -2.0 / -3.0, 600: -1.0 / -2.0, 1200: +0.0 / -1.0, 2400: +1.0 / +0.0" in line
    assert "over 600, 1200, 2400 the tuned lead grows +1.0 points per doubling" in line
    assert "the line is above zero at 2400 scenes" in line
    # the lead is read at the tuned threshold: a twin whose last epoch drifts at p = 0.5 does not make one
    for r in rows:
        if r["variant"] == "context_free_ik_path" and r["scenes"]["train"] == 2400:
            r["metrics"]["accuracy"] = 0.80
    assert "2400: +1.0 / +0.0" in twin_lead_trends(learning_curves(rows))[0]
    # behind at the largest size, but closing: the line names where it would cross zero
    for r in rows:  # leads -3.0 at 600, -2.0 at 1200, -1.0 at 2400: zero at 4,800
        if r["variant"] == "context_free_ik_path" and r["scenes"]["train"] >= 600:
            r["metrics"]["tuned"]["test_accuracy"] = {600: 0.94, 1200: 0.94, 2400: 0.94}[r["scenes"]["train"]]
    (line,) = twin_lead_trends(learning_curves(rows))
    assert "the line crosses zero at about 4,800 training scenes" in line
    # within TWIN_LEVEL of zero at the largest size: level, whatever the slope
    for r in rows:
        if r["variant"] == "context_free_ik_path" and r["scenes"]["train"] >= 600:
            r["metrics"]["tuned"]["test_accuracy"] = {600: 0.922, 1200: 0.921, 2400: 0.929}[r["scenes"]["train"]]
    assert "level with the twin at 2400 scenes" in twin_lead_trends(learning_curves(rows))[0]
    # behind and closing by less than the replicates' spread across the fitted sizes: no crossing is named
    for r in rows:  # leads -1.2, -1.1, -1.0: +0.1 a doubling
        if r["variant"] == "context_free_ik_path" and r["scenes"]["train"] >= 600:
            full = next(f for f in rows if f["variant"] == "fcn_pixel_ik_path" and f["scenes"]["train"] == r["scenes"]["train"])
            lead = {600: 0.012, 1200: 0.011, 2400: 0.010}[r["scenes"]["train"]]
            r["metrics"]["tuned"]["test_accuracy"] = full["metrics"]["tuned"]["test_accuracy"] + lead
    (line,) = twin_lead_trends(learning_curves(rows))
    assert "does not grow there" in line and "crosses zero" not in line
    # a lead that shrinks predicts nothing; a full model without twins at three sizes gives no line
    for r in rows:
        if r["variant"] == "context_free_ik_path" and r["scenes"]["train"] == 2400:
            r["metrics"]["tuned"]["test_accuracy"] = 0.96
    (line,) = twin_lead_trends(learning_curves(rows))
    assert "does not grow there" in line
    assert twin_lead_trends(learning_curves([r for r in rows if r["variant"] != "context_free_ik_path"
                                             or r["scenes"]["train"] < 1200])) == []


def test_rows_labelled_by_an_older_ik_are_named_apart(tmp_path, monkeypatch):
    import zarr

    import pipeline.report as report
    from pipeline.report import older_labels

    def artifact(stage: str, version: str) -> dict:
        path = str(tmp_path / f"{stage}{version}")
        zarr.open_group(path, mode="w").attrs.update({"stage": stage, "version": version})
        return {"stage": stage, "path": path}

    scene = {"stage": "scene", "path": "unused"}
    assert older_labels([scene, artifact("ik", "1")]) == "IK restarts per scene"
    assert older_labels([scene, artifact("ik", "2")]) == "IK restarts per scene"
    assert older_labels([scene, artifact("ik", "3")]) == ""
    assert older_labels([scene]) == ""
    # a later label change names the rows before it too, beside the earlier change where a row predates both
    monkeypatch.setattr(report, "LABEL_CHANGES", report.LABEL_CHANGES + (("plan_check", 9, "older planner"),))
    assert older_labels([artifact("ik", "2"), artifact("plan_check", "8")]) == "IK restarts per scene, older planner"
    assert older_labels([artifact("ik", "3"), artifact("plan_check", "9")]) == ""


def test_ik_channel_rows_meet_baselines_that_read_the_ik_channels_too():
    from pipeline.report import _baseline_variant, _verdict, baseline_checks, find_variant

    def variant(name: str, blank_depth: bool = False) -> dict:
        row = _row("varied_tabletop", train=1200, blank_depth=blank_depth)
        row.update(network=name, variant="blind" if blank_depth else name)
        return row

    full, plain_full = variant("fcn_pixel_ik"), variant("fcn_pixel")
    cf, plain_cf = variant("context_free_ik"), variant("context_free")
    blind, plain_blind = variant("fcn_pixel_ik", blank_depth=True), variant("fcn_pixel", blank_depth=True)
    rows = [plain_full, plain_cf, plain_blind, full, cf, blind]
    assert _baseline_variant(full, "context_free") == "context_free_ik"
    assert find_variant(rows, full, "context_free_ik") is cf
    assert find_variant(rows, full, "blind") is blind and find_variant(rows, plain_full, "blind") is plain_blind
    assert find_variant(rows, plain_full, _baseline_variant(plain_full, "context_free")) is plain_cf
    # with the path channels too: their own blanked twin; their context-free baseline is the IK-only one (the
    # path channels read the depth image along the path, so a per-pixel model with them sees other objects),
    # and the per-pixel model with the same path channels is a third baseline the verdict names
    path_full, path_cf = variant("fcn_pixel_ik_path"), variant("context_free_ik_path")
    path_blind = variant("fcn_pixel_ik_path", blank_depth=True)
    rows += [path_full, path_cf, path_blind]
    assert find_variant(rows, path_full, _baseline_variant(path_full, "context_free")) is cf
    assert find_variant(rows, path_full, "blind") is path_blind and find_variant(rows, full, "blind") is blind
    for row, accuracy in ((path_full, 0.9), (cf, 0.6), (path_blind, 0.7), (path_cf, 0.92)):
        row["metrics"]["scene_dependent"] = {"accuracy": accuracy, "n_proposals": 500, "share": 0.3}
    checks = dict(baseline_checks(path_full, rows))
    assert checks["beats the per-pixel model with the same path channels on scene-dependent proposals by > 0.5 points "
                  "(90.0 vs 92.0)"] is False
    assert checks["beats the context-free (1x1 convs) baseline on scene-dependent proposals by > 0.5 points "
                  "(90.0 vs 60.0)"] is True
    assert "fails: beats the per-pixel model with the same path channels" in _verdict(path_full, rows)
    path_cf["metrics"]["scene_dependent"]["accuracy"] = 0.897  # a lead of 0.3 points: within the replicates' spread
    assert dict(baseline_checks(path_full, rows))["beats the per-pixel model with the same path channels on "
                                                  "scene-dependent proposals by > 0.5 points (90.0 vs 89.7)"] is False
    path_cf["metrics"]["scene_dependent"]["accuracy"] = 0.89
    assert "fails" not in _verdict(path_full, rows)
    path_full["metrics"]["scene_dependent"]["accuracy"], path_cf["metrics"]["scene_dependent"]["accuracy"] = 0.805, 0.8
    assert dict(baseline_checks(path_full, rows))["beats the per-pixel model with the same path channels on "
                                                  "scene-dependent proposals by > 0.5 points (80.5 vs 80.0)"] is False
    assert not any("path channels" in what for what, _ in baseline_checks(full, rows))


def test_a_per_pixel_baseline_pairs_with_full_models_of_any_width(tmp_path):
    import json

    from pipeline.report import find_variant, summarise

    # summarise gives a pixel_mlp run no width (model.width sizes nothing in it); FCN runs keep theirs
    config = {"name": "varied_tabletop", "model": {"arch": "pixel_mlp", "width": 0.25, "ik_channels": True,
                                                    "path_channels": True}, "camera": {"width": 160, "height": 120}}
    manifest = tmp_path / "summarised.json"  # not manifest.json: the suite checks those against the schema
    manifest.write_text(json.dumps({"config": config, "metrics": {"accuracy": 0.9, "n_proposals": 10}, "tasks": []}))
    assert summarise(manifest)["width"] is None
    config["model"] = {"width": 0.125, "pixel_path": True}
    manifest.write_text(json.dumps({"config": config, "metrics": {"accuracy": 0.9, "n_proposals": 10}, "tasks": []}))
    assert summarise(manifest)["width"] == 0.125

    narrow = dict(_row("varied_tabletop"), width=0.125)
    twin = dict(_row("varied_tabletop"), variant="context_free_ik_path", network="context_free_ik_path", width=None)
    wide_blind = _row("varied_tabletop_blind", blank_depth=True)  # an FCN of width 0.25, depth blanked
    assert find_variant([narrow, twin, wide_blind], narrow, "context_free_ik_path") is twin
    assert find_variant([narrow, twin, wide_blind], narrow, "blind") is None  # widths differ: not trained alike
    narrow_blind = dict(wide_blind, width=0.125)
    assert find_variant([narrow, twin, wide_blind, narrow_blind], narrow, "blind") is narrow_blind


def test_per_pixel_runs_differing_only_in_width_are_not_replicates():
    from pipeline.report import spread_table

    twin = dict(_row("varied_tabletop"), variant="context_free_ik_path", network="context_free_ik_path", width=None)
    again = dict(twin, run_dir="another")  # the same training under another model.width: still replicate 0
    assert len(spread_table([twin, again])) == 2  # header and rule: no setting with two replicates
    replicate = dict(twin, replicate=1)
    assert len(spread_table([twin, again, replicate])) == 3  # one row: replicates 0 and 1


def test_every_network_of_the_default_model_options_has_a_name_an_order_and_baselines():
    from pipeline.report import CONTEXT_FREE_OF, PATH_TWIN_OF, VARIANT_NAMES, VARIANTS, network_name

    default = {"arch": "vgg16_fcn", "pixel_path": True, "ik_channels": True, "path_channels": True}
    for options in ({}, {"crop_size": 20}, {"context_dropout": 0.5}, {"crop_size": 20, "context_dropout": 0.5}):
        network = network_name({**default, **options})
        assert network in VARIANTS and network in VARIANT_NAMES
        assert PATH_TWIN_OF[network] == "context_free_ik_path" and CONTEXT_FREE_OF[network] == "context_free_ik"
    assert network_name({**default, "crop_size": 0, "context_dropout": 0.0}) == "fcn_pixel_ik_path"
    assert network_name({"arch": "pixel_mlp", "ik_channels": True, "path_channels": True}) == "context_free_ik_path"
    assert set(VARIANT_NAMES) <= set(VARIANTS)


def test_paired_table_gives_each_lead_its_scene_bootstrap_interval():
    from pipeline.report import paired_table

    rng = np.random.default_rng(3)
    scene = np.repeat(np.arange(60), 40)
    reachable = rng.random(len(scene)) < 0.4
    reference = reachable.copy()
    reference[rng.random(len(scene)) < 0.1] ^= True  # a tenth of the proposals decided by the scene

    def predictions(accuracy):  # p on the right side of 0.5 with the given chance
        right = rng.random(len(scene)) < accuracy
        return np.where(right == reachable, 0.9, 0.1)

    vectors = {"fcn_pixel_ik_path": predictions(0.97), "context_free_ik_path": predictions(0.80),
               "blind": predictions(0.97)}
    rows = []
    for variant in vectors:
        row = _variant_row(variant, 0.9, 0.8)
        row["network"] = "fcn_pixel_ik_path"
        rows.append(row)
    rows.append({**_variant_row("context_free_ik", 0.9, 0.8), "network": "context_free_ik"})  # no artifact: no run
    by_id = {id(r): vectors.get(r["variant"]) for r in rows}

    def load(row):
        p = by_id[id(row)]
        return None if p is None else {"p": p, "reachable": reachable, "scene": scene, "reference": reference}

    lines, summary = paired_table(rows, load=load)
    assert len(lines) == 3  # header, rule, the one full model
    cells = [c.strip() for c in lines[2].split("|")[5:-1]]
    assert cells[0].startswith("**+") and cells[0].endswith("]**")  # 97 vs 80 percent: ahead beyond doubt
    assert cells[1].startswith("**+")  # on the scene-dependent tenth too
    assert not cells[2].startswith("**")  # level with the blanked model (the same accuracy drawn twice)
    # the scene-dependent cell is scored on that subset alone: a model wrong only there trails there, not overall
    sd = reference != reachable
    vectors["blind"] = np.where(sd, np.where(reachable, 0.1, 0.9), np.where(reachable, 0.9, 0.1))  # right off sd
    vectors["fcn_pixel_ik_path"] = np.where(reachable, 0.9, 0.1)  # right everywhere
    by_id = {id(r): vectors.get(r["variant"]) for r in rows}
    cells = [c.strip() for c in paired_table(rows, load=load)[0][2].split("|")[5:-1]]
    assert cells[3].startswith("**+100.0 [") and cells[2].startswith("**+")  # all of sd against none of it
    assert cells[4:] == ["no run", "no run"]
    assert "- over its per-pixel twin, overall: ahead with 95% confidence in 1 of 1 rows, behind in 0, " \
           "level (the interval holds 0) in 0" in summary
    # other labels (another test set) are not compared
    by_id[id(rows[1])] = None
    other = {"p": vectors["context_free_ik_path"], "reachable": ~reachable, "scene": scene, "reference": reference}
    lines, _ = paired_table(rows, load=lambda r: other if r is rows[1] else load(r))
    assert lines[2].split("|")[5].strip() == "other proposals"


def test_a_verdict_needs_its_scene_dependent_lead_clear_of_zero_where_the_proposals_can_be_read():
    from pipeline.report import baseline_checks

    full = _variant_row("fcn_pixel", 0.92, 0.85)
    rows = [full, _variant_row("context_free", 0.91, 0.80), _variant_row("blind", 0.90, 0.80)]
    # the metrics alone: +5 points on the scene-dependent proposals holds
    assert all(ok for _, ok in baseline_checks(full, rows, load=lambda r: None))
    scene = np.repeat(np.arange(20), 10)
    reachable = np.zeros(200, dtype=bool)
    reference = np.ones(200, dtype=bool)  # every proposal scene-dependent
    few = np.zeros(200)
    few[::10] = 0.9  # one proposal a scene wrong ...

    def load(row):  # ... for a baseline; the full model wrong on all ten of scene 0
        p = np.where(scene == 0, 0.9, 0.1) if row is full else few
        return {"p": p, "reachable": reachable, "scene": scene, "reference": reference}

    checks = baseline_checks(full, rows, load=load)
    context_free = next(ok for what, ok in checks if "context-free" in what)
    assert context_free is False  # its 10 errors all in one scene: resampling that scene, the interval holds 0
    assert any("95% interval of the lead +5.0 [" in what for what, _ in checks)  # 20 errors against 10
    # the full model right everywhere, every baseline wrong in every scene: the interval clears 0
    # both runs readable but not the same test proposals: unverified, never held by the metrics alone
    def other_labels(row):
        vectors = load(row)
        return vectors if row is full else {**vectors, "reachable": ~reachable}

    checks = baseline_checks(full, rows, load=other_labels)
    assert all(ok is None and "other test proposals" in what for what, ok in checks if what.startswith("beats"))

    def spread(row):
        return {"p": np.full(200, 0.1) if row is full else few, "reachable": reachable, "scene": scene,
                "reference": reference}

    assert all(ok for _, ok in baseline_checks(full, rows, load=spread))


def test_a_lead_at_p_05_must_hold_at_the_thresholds_the_validation_scenes_chose():
    """A baseline whose last epoch drifted in calibration trails at p = 0.5 but not at its own tuned threshold:
    the lead does not hold then; where neither run recorded a tuned threshold, p = 0.5 decides alone."""
    from pipeline.report import baseline_checks

    full = _variant_row("fcn_pixel", 0.92, 0.85)
    cf, blind = _variant_row("context_free", 0.91, 0.80), _variant_row("blind", 0.90, 0.80)
    rows = [full, cf, blind]
    full["metrics"]["tuned"] = {"scene_dependent_accuracy": 0.85}
    cf["metrics"]["tuned"] = {"scene_dependent_accuracy": 0.848}  # level once each picks its threshold
    blind["metrics"]["tuned"] = {"scene_dependent_accuracy": 0.79}
    checks = dict(baseline_checks(full, rows, load=lambda r: None))
    context_free = next(what for what in checks if "context-free" in what)
    assert checks[context_free] is False and "at the tuned thresholds 85.0 vs 84.8" in context_free
    assert checks[next(what for what in checks if "blanked" in what)] is True  # +6.0 at the tuned thresholds too
    del cf["metrics"]["tuned"]
    assert all(ok for _, ok in baseline_checks(full, rows, load=lambda r: None))


def test_path_settings_do_not_keep_a_model_from_its_scene_blind_baseline():
    """A full model with other path settings (model.path_samples=8) pairs with the context-free runs that read no
    path channels, as the default does, but not with a per-pixel twin or a blanked model that read other ones."""
    from pipeline.report import _same_training

    eight = {"training": "path samples 8", "training_apart_from_path": "", "reads_path": True}
    scene_blind = {"training": "", "training_apart_from_path": "", "reads_path": False}
    twin_32 = {"training": "", "training_apart_from_path": "", "reads_path": True}
    assert _same_training(eight, scene_blind) and _same_training(scene_blind, eight)
    assert not _same_training(eight, twin_32)
    assert _same_training(eight, {**twin_32, "training": "path samples 8"})
    # another training setting still keeps them apart
    assert not _same_training(eight, {**scene_blind, "training": "loss.alpha=0.5",
                                      "training_apart_from_path": "loss.alpha=0.5"})


def test_agreement_table_sets_the_fcn_against_its_twin_beside_the_training_noise():
    from pipeline.report import agreement_table

    rng = np.random.default_rng(5)
    scene = np.repeat(np.arange(50), 40)
    reachable = rng.random(len(scene)) < 0.4
    reference = reachable.copy()
    reference[:200] ^= True  # the first five scenes' proposals decided by the scene
    hard = rng.random(len(scene)) < 0.05  # every run wrong there

    def run(flip_share):  # a training: wrong on the hard proposals and on a random flip_share of the rest
        wrong = hard | (rng.random(len(scene)) < flip_share)
        return np.where(wrong != reachable, 0.8, 0.2)

    def rows_with(full_flips, twin_flips):
        rows, vectors = [], {}
        for variant, flips in (("fcn_pixel_ik_path", full_flips), ("context_free_ik_path", twin_flips)):
            for replicate, flip in enumerate(flips):
                row = {**_variant_row(variant, 0.9, 0.8), "network": "fcn_pixel_ik_path", "replicate": replicate}
                rows.append(row)
                vectors[id(row)] = run(flip)
        load = lambda r: {"p": vectors[id(r)], "reachable": reachable, "scene": scene,  # noqa: E731
                          "reference": reference}
        return rows, load, vectors

    rows, load, vectors = rows_with([0.02, 0.02], [0.02, 0.02])  # the same model four times: alike
    lines, summary = agreement_table(rows, load=load)
    assert len(lines) == 3  # header, rule, one setting (its replicate 0)
    cells = [c.strip() for c in lines[2].split("|")[1:-1]]
    assert cells[4] == "2 / 2"
    ff, tt, ft = (part.split(" / ") for part in cells[5].split("; "))
    assert len(ff) == 1 and len(tt) == 1 and len(ft) == 4  # one pair within each model, four across
    assert 2.0 < float(ff[0]) < 6.0  # two runs each 2% off at random: ~4% apart
    assert 4.0 < float(cells[6].split(" / ")[0]) < 6.5  # the hard 5% wrong in every run (and a few shared flips)
    assert cells[7].startswith("k = 2: ")
    assert "in 1 of 1 settings" in summary[0]
    # a run whose last epoch drifted in calibration predicts at the threshold its validation scenes chose: the
    # same predictions, the same disagreements
    vectors[id(rows[3])] = vectors[id(rows[3])] * 0.5  # 0.8 -> 0.4: every "reachable" below 0.5
    rows[3]["metrics"]["tuned"] = {"threshold": 0.3}
    squeezed = [c.strip() for c in agreement_table(rows, load=load)[0][2].split("|")[1:-1]]
    assert squeezed[5:7] == cells[5:7]  # the disagreements and the shared errors (an ensemble mixes the two scales)
    del rows[3]["metrics"]["tuned"]
    drifted = [c.strip() for c in agreement_table(rows, load=load)[0][2].split("|")[1:-1]]
    assert float(drifted[5].split("; ")[1]) > 30  # at 0.5 the twins would disagree on every reachable prediction
    # a twin far noisier than the FCN's trainings differ: not the same predictions
    rows, load, _ = rows_with([0.01, 0.01], [0.15])
    lines, summary = agreement_table(rows, load=load)
    cells = [c.strip() for c in lines[2].split("|")[1:-1]]
    assert cells[4] == "2 / 1" and cells[7].startswith("n/a")
    assert cells[8].startswith("more than two trainings") and "in 0 of 1 settings" in summary[0]
    # one run of each: no measure of the training's noise, no row
    rows, load, _ = rows_with([0.01], [0.01])
    assert len(agreement_table(rows, load=load)[0]) == 2
