# Local worker processes (spawned, one task at a time each): the default. The label stages are Python
# loops around numpy, torch and FCL, so threads of one process share the GIL; processes do not
# (benchmarks/bench_executors.py: 1.8x faster labels on 2 cores, docs/benchmarks.md).
name: processes
n_workers: null  # null: one per core this process may use (its CPU affinity: taskset, a cpuset)
