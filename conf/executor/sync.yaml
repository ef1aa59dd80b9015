name: sync
n_workers: 1
