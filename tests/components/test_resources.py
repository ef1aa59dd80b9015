"""The worker's resource holder: bounded memos per kind, per-thread robot models, per-thread checker counters."""
import threading

from components.resources import Memo, WorkerResources


def test_memo_builds_once_keeps_the_most_recent_and_clears():
    memo, built = Memo("things", max_items=2), []

    def build(key):
        built.append(key)
        return f"value {key}"

    assert memo.get_or_build("a", lambda: build("a")) == "value a"
    assert memo.get_or_build("a", lambda: build("a")) == "value a" and built == ["a"]
    memo.get_or_build("b", lambda: build("b"))
    memo.get("a")  # a is now the most recent: b goes first
    memo.get_or_build("c", lambda: build("c"))
    assert "a" in memo and "c" in memo and "b" not in memo and len(memo) == 2
    memo["d"] = "value d"
    assert memo["d"] == "value d" and "a" not in memo
    memo.clear()
    assert len(memo) == 0 and memo.get("d") is None


def test_one_memo_per_kind_and_per_thread_memos_are_apart():
    resources = WorkerResources()
    assert resources.memo("checkers", 4) is resources.memo("checkers")
    resources.memo("checkers")["k"] = 1
    mine = resources.per_thread("models")
    mine["robot"] = "main thread's"
    seen = {}

    def other():
        theirs = resources.per_thread("models")
        seen["empty"] = "robot" not in theirs
        theirs["robot"] = "other thread's"

    thread = threading.Thread(target=other)
    thread.start()
    thread.join()
    assert seen["empty"] and mine["robot"] == "main thread's"
    assert resources.sizes() == {"checkers": 1, "models (this thread)": 1}
    resources.clear()
    assert resources.sizes() == {"checkers": 0, "models (this thread)": 0}


def test_checker_counters_are_per_thread():
    from components.collision.checker import CheckStats, RobotCollisionChecker

    checker = RobotCollisionChecker.__new__(RobotCollisionChecker)  # the counters need no robot
    checker.stats.fcl_calls += 3
    counts = {}

    def other():
        counts["fresh"] = checker.stats.fcl_calls
        checker.stats = CheckStats(fcl_calls=7)
        counts["set"] = checker.stats.fcl_calls

    thread = threading.Thread(target=other)
    thread.start()
    thread.join()
    assert counts == {"fresh": 0, "set": 7} and checker.stats.fcl_calls == 3


def test_a_memo_hands_what_it_drops_to_on_drop():
    """Values evicted beyond max_items, and those a clear() drops, go to on_drop (the object models release their
    embree scenes there), each once; values still kept do not."""
    dropped = []
    memo = Memo("test-drops", max_items=2, on_drop=dropped.append)
    for key in "abc":
        memo.get_or_build(key, lambda key=key: key.upper())
    assert dropped == ["A"] and "b" in memo and "c" in memo
    memo.clear()
    assert sorted(dropped) == ["A", "B", "C"] and len(memo) == 0
