# The paper's evaluation (Section IV): hgd.evaluation.config.EvalConfig's defaults, where
# every setting is explained. Set a key here only where it differs from them. Its sections:
# final, start_set, safety, map, classification, steering, fallback, margins (eval.<section>.<key>).
