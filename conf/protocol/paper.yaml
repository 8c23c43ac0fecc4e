# The paper's protocol (Algorithm 1, Sec. IV): |D_BC| = 10,000, K = 5 epochs of 2,000 labels, over
# training seeds 1-10, the paper's three methods then the robot-gated two beyond it:
# hgd.protocol.ProtocolConfig's defaults. Set a key here only where it differs from them.
