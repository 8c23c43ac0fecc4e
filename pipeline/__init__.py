"""The pipeline: one module per DVC stage, the sweep and study entry points, and what they run on.

Importing it pins the CPU code paths of numpy, OpenBLAS, MKL, oneDNN and torch to AVX2
(pipeline.base.cpu) before any of them is imported, so every stage, worker, sweep job, study unit
and test computes the same bytes on every x86-64 machine with AVX2."""

from pipeline.base.cpu import pin as _pin

_pin()
