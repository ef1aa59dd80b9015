"""A two-stage toy application on the engine alone (tests/pipeline/test_engine.py): numbers per item, summed."""
from __future__ import annotations

import os
import sys

import numpy as np

from pipeline.engine.stage import Registry, StageOutput

TOY = Registry()
FORBIDDEN = ("components", "torch", "trimesh", "fcl", "pybullet", "pipeline.stages", "pipeline.layout")


def domain_modules() -> list[str]:
    """Modules of the robot application present in this process (there should be none)."""
    return sorted(m for m in sys.modules if m.split(".")[0] in FORBIDDEN or m in FORBIDDEN)


@TOY.register("numbers", "1", reads=("scale",))
def numbers(params, inputs, context):
    return StageOutput({"v": np.arange(4, dtype=np.float64) * params["scale"] + params["offset"]},
                       {"worker_modules": domain_modules(),
                        "native_threads": os.environ.get("OPENBLAS_NUM_THREADS")})  # what its worker process got


@TOY.register("total", "1", reads=(), inputs=("numbers@odd", "numbers@even"), per_item=False)
def total(params, inputs, context):
    parts = sorted(inputs)
    return StageOutput({"sum": np.asarray([sum(float(inputs[n]["v"].sum()) for n in parts)])},
                       {"inputs_seen": parts, "worker_modules": domain_modules()})
