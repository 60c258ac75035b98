"""The experiments: named builders and presets of the two studies (DQN homing, DSOM-Q facing).

The generic engine is :mod:`homing_jax.engine`, the launcher :mod:`homing_jax.launch`.
"""
