"""The launcher: from a spec or a preset name to compiled, resumable sweeps.

``presets`` (the preset registry), ``overrides`` (the one place that classifies an override key:
static, traced, or refused), ``sweep_spec`` (TOML/dict specs and the plan of static groups),
``sweep`` (the vmapped, sharded, checkpointed driver), ``runs`` (run directories: evaluation,
learners of a run), ``distributed`` and ``inflight`` (multi-process and asynchronous host work),
``describe`` (``homing-jax show``).
"""
