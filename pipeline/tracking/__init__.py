"""MLflow and provenance: the one client every run logs through (tracker) and what names a run's code and
config (provenance: the git commit and the resolved config's hash)."""
