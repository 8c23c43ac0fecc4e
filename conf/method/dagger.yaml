# DAgger: the expert is executed with probability beta_i (schedule group); every state is labelled.
name: dagger
