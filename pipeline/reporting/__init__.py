"""What the report stage (pipeline.report) writes, and the headline reads: results.json gathered from every
seed's artifacts (results), report.md section by section (render: the first screen in summary, the study's
tables in study, the sections beyond the paper in beyond) and its markdown cells (markdown)."""
