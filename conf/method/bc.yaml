# Behavioural cloning: the expert drives; every step is a label.
name: bc
