"""homing_jax.learners."""
