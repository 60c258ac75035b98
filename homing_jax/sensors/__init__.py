"""homing_jax.sensors."""
