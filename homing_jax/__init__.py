"""homing_jax: vectorised JAX/MJX training of differential-drive robots for visual homing."""
