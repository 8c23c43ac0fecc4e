"""The pipeline: at the top one module per DVC stage and per command (params, verify, sweep, study, collect,
headline), the stage table and its runner; what they run on in packages by job (base, reporting, studies,
sweeps, tracking).

Importing it pins the CPU code paths of numpy, OpenBLAS, MKL, oneDNN and torch to AVX2
(pipeline.base.cpu) before any of them is imported, so every stage, worker, sweep job, study unit
and test computes the same bytes on every x86-64 machine with AVX2."""

from pipeline.base.cpu import pin as _pin

_pin()
