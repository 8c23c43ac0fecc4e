"""What every stage runs on: composing and checking the config (config, schema, yaml_bounds), the
artifact tree (layout), reading artifacts (readers) and writing them atomically (atomic), and a
stage's context and worker pool over its seeds (common, workers). A stage's DVC deps name this
folder once, beside the stage's own module and the stage table (pipeline/stages.py)."""
