"""What the condition study (`python -m pipeline.study`) runs on: its spec and conditions (spec), a condition's
unit of work (units), the engines that run the units (engines), its MLflow runs (tracking) and study.json's
summary, effects and figure (summary)."""
