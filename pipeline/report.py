"""The results report: read run manifests (one run, a multirun folder, or several) and write docs/results.md.

    python -m pipeline.report multirun/2026-12-13/15-00-00 [more dirs ...] --out docs/results.md

Every number comes from a manifest and the artifacts it names; nothing is typed in but the seed's
published figures, kept here for comparison."""
from __future__ import annotations

import argparse
import json
import sys
from datetime import date
from pathlib import Path

import numpy as np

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
         "tabletop_bottles", "tabletop_bottles_anyfree", "tabletop_3dnet"]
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
    return {
        "manifest": str(manifest_path), "run_dir": str(manifest_path.parent),
        "experiment": manifest.get("name") or config.get("name"),
        "noise": (config.get("noise") or {}).get("name", "none"),
        "planner": (config.get("planner") or {}).get("name"),
        "blank_depth": bool((config.get("model") or {}).get("blank_depth", False)),
        "image": f"{camera.get('width')}x{camera.get('height')}", "width": (config.get("model") or {}).get("width"),
        "epochs": (config.get("train") or {}).get("max_epochs"), "scenes": counts, "metrics": metrics,
        "label_noise": float(np.mean(label_noise)) if label_noise else None,
        "seconds": manifest.get("seconds"), "tasks": tasks,
    }


def _verdict(row: dict) -> str:
    if row["experiment"].endswith("_untargeted"):  # an ablation: lower than the targeted row is the point
        return "ablation: compare with the targeted row"
    seed = SEED.get(row["experiment"], {}).get(row["noise"])
    if seed is None:
        return "no seed figure"
    accuracy, safety = 100 * row["metrics"]["accuracy"], row["metrics"]["safety"]
    safety = None if safety is None else 100 * safety
    beats_acc = accuracy > seed[0]
    beats_safety = seed[1] is None or (safety is not None and safety > seed[1])
    if beats_acc and beats_safety:
        return "beats the seed"
    missed = [n for n, ok in (("accuracy", beats_acc), ("safety", beats_safety)) if not ok]
    return "below the seed on " + " and ".join(missed)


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


def _find(rows: list[dict], experiment: str, noise: str, blank_depth: bool = False) -> dict | None:
    return next((r for r in rows if r["experiment"] == experiment and r["noise"] == noise
                 and r["blank_depth"] == blank_depth), None)


def notes(rows: list[dict]) -> list[str]:
    """Generated remarks: why a row is below the seed (what was measured beside it), and what the
    baselines and the ablation show. Facts from the rows only."""
    out = []
    reference = {noise: _find(rows, "tabletop_mugs", noise) for noise in ("none", "kinect")}
    for r in rows:
        if r["blank_depth"] or not _verdict(r).startswith("below"):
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
        if r["blank_depth"] or r["experiment"].endswith("_untargeted") or majority is None:
            continue
        margin = 100 * (r["metrics"]["accuracy"] - majority)
        if margin < 5:
            out.append(f"- **{r['experiment']}, noise={r['noise']}: only {margin:.1f} points above the majority class** "
                       f"({_pct(majority)}; the seed's table gives no majority figure). Recall "
                       f"{_pct(r['metrics'].get('recall'))} and AP {_pct(r['metrics'].get('average_precision'))}: the "
                       "model finds few of the reachable proposals; its accuracy says less than the other rows'.")
    for r in rows:
        if not r["blank_depth"]:
            continue
        full = _find(rows, r["experiment"].removesuffix("_blind"), r["noise"])
        if full is None:
            continue
        delta = 100 * (full["metrics"]["accuracy"] - r["metrics"]["accuracy"])
        out.append(f"- **Does the image matter?** {full['experiment']}, noise={r['noise']}: accuracy "
                   f"{_pct(full['metrics']['accuracy'])} with the depth image, {_pct(r['metrics']['accuracy'])} with "
                   f"it blanked ({delta:+.1f} points; safety {_pct(full['metrics']['safety'])} vs "
                   f"{_pct(r['metrics']['safety'])}). The blanked model still sees the proposal channels (pixel "
                   "position, normal, theta, sigma) with a fixed camera and table.")
    for r in rows:
        if not r["experiment"].endswith("_untargeted"):
            continue
        targeted = _find(rows, r["experiment"].removesuffix("_untargeted"), r["noise"])
        if targeted is None:
            continue
        majority = (r["metrics"].get("majority") or {}).get("accuracy")
        out.append(f"- **Targeted vs untargeted loss**, noise={r['noise']}: {_pct(targeted['metrics']['accuracy'])} vs "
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
    path = out_dir / f"prediction_{row['experiment']}_{row['noise']}{'_blind' if row['blank_depth'] else ''}.png"
    fig.savefig(path)
    plt.close(fig)
    return path


def render_report(rows: list[dict], out: Path, figures_dir: Path, commands: list[str]) -> str:
    rows = sorted(rows, key=lambda r: (ORDER.index(r["experiment"]) if r["experiment"] in ORDER else 99,
                                       r["experiment"], r["blank_depth"], r["noise"] != "none", r["noise"]))
    lines = ["# Results", "",
             f"Generated by `python -m pipeline.report` from {len(rows)} run manifests on {date.today().isoformat()}; "
             "do not edit by hand. Accuracy and safety (precision of \"reachable\") in %, p rounded at 0.5 on "
             "proposal pixels of the test scenes, beside the seed's figures.", ""]
    if commands:
        lines += ["Produced with:", "", "```bash", *commands, "```", ""]
    lines += ["| experiment | noise | planner | train/val/test scenes | image, width, epochs | test proposals | "
              "accuracy | safety | seed acc / safety | verdict | recall | AUROC | AP | recall @ safety 0.95 "
              "(test safety) | majority acc | label noise |",
              "|---|---|---|---|---|---:|---:|---:|---|---|---:|---:|---:|---|---:|---:|"]
    for r in rows:
        m = r["metrics"]
        seed = SEED.get(r["experiment"], {}).get(r["noise"])
        seed_txt = "n/a" if seed is None else f"{seed[0]:.1f} / {'n/a' if seed[1] is None else f'{seed[1]:.1f}'}"
        cal = m.get("calibrated") or {}
        cal_txt = ("n/a" if cal.get("threshold") is None
                   else f"{_pct(cal.get('test_recall'))} ({_pct(cal.get('test_safety'))}) at p >= {cal['threshold']:.2f}")
        name = r["experiment"] + (" (depth blanked)" if r["blank_depth"] else "")
        verdict = "baseline" if r["blank_depth"] else _verdict(r)
        s = r["scenes"]
        lines.append(
            f"| {name} | {r['noise']} | {r['planner']} | {s['train']}/{s['val']}/{s['test']} | {r['image']}, "
            f"{r['width']}, {r['epochs']} | {m['n_proposals']} | {_pct(m['accuracy'])} | {_pct(m['safety'])} | "
            f"{seed_txt} | {verdict} | {_pct(m.get('recall'))} | {_pct(m.get('auroc'))} | "
            f"{_pct(m.get('average_precision'))} | {cal_txt} | {_pct((m.get('majority') or {}).get('accuracy'))} | "
            f"{_pct(r['label_noise'])} |")
    lines += ["", "Label noise: the share of test proposals whose label disagrees with the majority of their "
              "neighbouring proposals (plan_check's `label_noise`). Majority: always predicting the training set's "
              "majority class. Recall @ safety 0.95: the threshold is chosen on the validation scenes as the lowest "
              "that keeps validation safety >= 0.95, then applied to the test scenes.", ""]
    remarks = notes(rows)
    if remarks:
        lines += ["## Notes (generated from the rows above)", "", *remarks, ""]
    figure_lines = []
    for r in rows:
        if r["blank_depth"]:
            continue
        path = prediction_figure(r, figures_dir)
        if path is not None:
            label = FIGURES.get(r["experiment"], "")
            rel = path.relative_to(out.parent) if path.is_relative_to(out.parent) else path
            suffix = f" (the seed's {label})" if label else ""
            figure_lines += [f"### {r['experiment']}, noise={r['noise']}{suffix}",
                             "", f"![prediction beside ground truth]({rel})", ""]
    if figure_lines:
        lines += ["## Prediction beside ground truth", "", *figure_lines]
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m pipeline.report", description=__doc__.split("\n")[0])
    parser.add_argument("paths", nargs="+", type=Path, help="run dirs, multirun dirs or manifest.json files")
    parser.add_argument("--out", type=Path, default=Path("docs/results.md"))
    parser.add_argument("--figures", type=Path, default=None, help="default: <out's folder>/img/results")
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
    figures = args.figures or args.out.parent / "img" / "results"
    text = render_report(rows, args.out.resolve(), figures.resolve(), args.command)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(text)
    print(f"wrote {args.out} ({len(rows)} runs)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
