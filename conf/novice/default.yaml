# The novice: an MLP ensemble; its doubt is the L2 norm of the members' output variances.
# Its settings: hgd.novice.config.EnsembleConfig's defaults. Set a key here only where it differs.
