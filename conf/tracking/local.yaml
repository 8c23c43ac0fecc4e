# MLflow in a local SQLite store, sqlite:///outputs/mlflow.db (MLflow >= 3.13 refuses the plain
# file store): pipeline.base.config.TrackingSchema's defaults.
