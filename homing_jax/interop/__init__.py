"""Adapters between homing_jax tasks/learners and other JAX RL libraries (gymnax, rejax)."""
