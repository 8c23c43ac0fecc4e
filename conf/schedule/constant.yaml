# beta_i = beta for every epoch
kind: constant
beta: 0.5
