"""homing_jax.sim."""
