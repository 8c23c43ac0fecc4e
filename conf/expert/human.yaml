# The simulated expert, preset 'human': pi_H (driver), the person around it (human) and the
# person's judgement of safety (gate), each with hgd's defaults (hgd.experts: HumanConfig,
# ExpertConfig, GateConfig), the paper-faithful person. Set a key here only where it differs.
defaults:
  - /schema/expert_simulated@_here_
  - _self_
