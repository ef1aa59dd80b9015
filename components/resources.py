"""What a worker process builds once and reuses across its tasks, in one place.

Robot models (URDF parse and kinematic chain), collision checkers of the last few scenes (prune and plan_check
of one scene share one: its distance field and sphere fits are the expensive part), the corpus objects' collision
structures in their own frames (components/collision/objects.py: one per object, posed in every scene), and per-robot tables
(sphere fits, self-collision pairs, joint-space pair distance tables). Each kind is a bounded, thread-safe
`Memo` of the process's `RESOURCES`; the tables are also kept on disk (components/disk_cache.py), so a new
worker loads them instead of computing them. Nothing here is an artifact: `RESOURCES.clear()` only costs time.

Why one holder: the memos used to be module-level dicts and LRU caches in five modules, each with its own
bound and locking (or none); here they are listed, bounded and cleared together, and a test or a benchmark
can see what a worker holds (`RESOURCES.sizes()`).
"""
from __future__ import annotations

import threading
from collections import OrderedDict
from typing import Any, Callable, Hashable


class Memo:
    """key -> value, kept per process, the least recently used dropped beyond `max_items` (None: unbounded).
    on_drop: called with each value the memo drops (evicted or cleared), to release what it holds."""

    def __init__(self, kind: str, max_items: int | None = None, on_drop: Callable[[Any], None] | None = None):
        self.kind, self.max_items, self.on_drop = kind, max_items, on_drop
        self._items: OrderedDict[Hashable, Any] = OrderedDict()
        self._lock = threading.RLock()  # re-entrant: a build may ask the same memo for another key

    def get(self, key: Hashable) -> Any | None:
        with self._lock:
            if key not in self._items:
                return None
            self._items.move_to_end(key)
            return self._items[key]

    def put(self, key: Hashable, value: Any) -> Any:
        with self._lock:
            self._items[key] = value
            self._items.move_to_end(key)
            while self.max_items is not None and len(self._items) > self.max_items:
                self._drop(self._items.popitem(last=False)[1])
        return value

    def _drop(self, value: Any) -> None:
        if self.on_drop is not None:
            self.on_drop(value)

    def get_or_build(self, key: Hashable, build: Callable[[], Any]) -> Any:
        """The value of `key`, built now if absent. The build runs outside the lock (a build may take the locks
        of other resources, e.g. embree's); two threads may then build the same value, the first kept."""
        found = self.get(key)
        if found is not None:
            return found
        value = build()
        with self._lock:
            if key in self._items:
                return self.get(key)
            return self.put(key, value)

    def __getitem__(self, key: Hashable) -> Any:
        with self._lock:
            value = self._items[key]  # KeyError when absent, as a dict
            self._items.move_to_end(key)
            return value

    def __setitem__(self, key: Hashable, value: Any) -> None:
        self.put(key, value)

    def __contains__(self, key: Hashable) -> bool:
        with self._lock:
            return key in self._items

    def __len__(self) -> int:
        return len(self._items)

    def clear(self) -> None:
        with self._lock:
            for value in self._items.values():
                self._drop(value)
            self._items.clear()


class WorkerResources:
    """The process's memos by kind. Robot models and collision checkers are per thread (`per_thread`): a model
    carries torch state and a checker moves its fcl objects, which concurrent tasks of one process
    (executor=threads) should not share."""

    def __init__(self):
        self._memos: dict[str, Memo] = {}
        self._lock = threading.Lock()
        self._local = threading.local()

    def memo(self, kind: str, max_items: int | None = None, on_drop: Callable[[Any], None] | None = None) -> Memo:
        with self._lock:
            if kind not in self._memos:
                self._memos[kind] = Memo(kind, max_items, on_drop)
            return self._memos[kind]

    def per_thread(self, kind: str, max_items: int | None = None) -> Memo:
        memos = self._local.__dict__.setdefault("memos", {})
        if kind not in memos:
            memos[kind] = Memo(kind, max_items)
        return memos[kind]

    def sizes(self) -> dict[str, int]:
        """How many values each process-wide kind holds (this thread's per-thread kinds too)."""
        out = {kind: len(memo) for kind, memo in self._memos.items()}
        out.update({f"{kind} (this thread)": len(memo) for kind, memo in self._local.__dict__.get("memos", {}).items()})
        return out

    def clear(self) -> None:
        with self._lock:
            for memo in self._memos.values():
                memo.clear()
        for memo in self._local.__dict__.get("memos", {}).values():
            memo.clear()


RESOURCES = WorkerResources()  # one per process
