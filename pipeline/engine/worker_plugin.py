"""The dask worker plugin of executor=distributed (imported only there: it needs distributed)."""
from __future__ import annotations

from distributed.diagnostics.plugin import WorkerPlugin

from pipeline.engine.execute import _preload

PRELOAD_PLUGIN = "reachfcn-preload"


class PreloadPlugin(WorkerPlugin):
    """Every worker imports the stages' modules when it joins: those connected at the start, one the nanny
    restarts after a crash, and one that joins later (the scheduler keeps the plugin and hands it on)."""

    name = PRELOAD_PLUGIN

    def __init__(self, registry: str, stage_names: tuple[str, ...]):
        self.registry, self.stage_names = registry, tuple(stage_names)

    def setup(self, worker) -> None:
        worker.reachfcn_preload_seconds = _preload(self.registry, self.stage_names)


def preload_seconds(dask_worker) -> float:
    """client.run target: this worker's import seconds (0 before the plugin ran)."""
    return float(getattr(dask_worker, "reachfcn_preload_seconds", 0.0))
