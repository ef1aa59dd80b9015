name: threads
n_workers: 2
