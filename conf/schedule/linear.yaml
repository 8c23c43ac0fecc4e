# beta falls linearly from initial (epoch 1) to final (last epoch)
kind: linear
initial: 0.85
final: 0.15
