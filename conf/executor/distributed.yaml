# dask.distributed. Without `address`: a LocalCluster of worker processes on this machine (loopback).
# With `address` (e.g. tcp://scheduler-host:8786): join that scheduler; every worker must import reachfcn
# and reach store.root (a shared folder or an fsspec URL). See docs/cluster.md.
name: distributed
address: null  # tcp://host:port of an existing scheduler; null = start a LocalCluster
n_workers: 2  # LocalCluster only
threads_per_worker: 1  # LocalCluster only (one task at a time per worker process)
memory_limit: auto  # LocalCluster only: per worker, e.g. 4GiB
host: 127.0.0.1  # LocalCluster only: the interface the scheduler and workers bind to
dashboard_address: ":0"  # LocalCluster only: ":8787" for a fixed port, ":0" picks a free one
worker_resources: null  # LocalCluster only: abstract resources every local worker offers, e.g. {GPU: 1}
train_resources: null  # e.g. {GPU: 1}: train and evaluate run only on a worker offering these
train_device: null  # device of train / evaluate (null = `device`), e.g. cuda on a GPU worker
task_threads: null  # torch threads of a label task; null: LocalCluster cores // (n_workers * threads_per_worker),
#                    an existing cluster: the worker's cores // its threads
train_threads: null  # torch threads of train / evaluate; null: the (worker's) cores
connect_timeout_s: 30
retries: 1  # a task that raised runs again this often (object-store hiccups); labels are deterministic
allowed_failures: 3  # LocalCluster only: a task whose worker died is rescheduled this often (then KilledWorker)
