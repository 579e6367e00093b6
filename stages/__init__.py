"""The DVC stages: one module per stage, run as ``python -m stages.NAME`` from the repository
root (so the code that runs is this checkout's, the code dvc.yaml lists as the stage's deps).
Each takes the paths dvc.yaml gives it and calls the library; settings come from params.yaml."""
