"""What a sweep (`python -m pipeline.sweep`) runs on: a job, the stage table's plan run in one process into
one folder (job; a study's condition runs one too), and the guard that ends the sweep's MLflow runs with one
line saying why it stopped (guard)."""
