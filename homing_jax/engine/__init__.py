"""The engine: the generic trainer and what it runs on.

``trainer`` (the chunked, pure training program of any task x learner), ``trainer_types`` (its
static config, hyper and carry), ``metrics``, ``datasets``, ``batching``, ``loop`` (the
``Trainer`` protocol and the single-run driver), ``rollout`` and ``episode`` (greedy episodes of a
trained learner). Nothing here reads a spec, a preset or a run directory: that is
:mod:`homing_jax.launch`'s.
"""
