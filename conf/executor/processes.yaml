name: processes
n_workers: 2
