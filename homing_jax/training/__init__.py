"""homing_jax.training."""
