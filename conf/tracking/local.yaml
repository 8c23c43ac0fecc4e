# MLflow in a local SQLite store (MLflow >= 3.13 refuses the plain file store).
enabled: true
uri: sqlite:///outputs/mlflow.db
experiment: hgd
