"""homing_jax.io."""
