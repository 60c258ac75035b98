"""homing_jax.tasks."""
