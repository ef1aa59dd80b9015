"""The DAG engine: stage registry, content keys, the task graph, the artifact store, the plan and the
executors. It knows nothing of the application: an application declares its stages in a `Registry`, turns
its config into `Item`s (pipeline/layout.py says what they are) and hands both to `build_tasks`, then runs the
tasks with `run_tasks` (a `Runtime` names the registry as "module:attribute" for the workers)."""
