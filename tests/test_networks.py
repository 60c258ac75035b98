"""The Q-networks' convolution: same numbers as ``lax.conv_general_dilated`` and ``nn.Conv``."""

from __future__ import annotations

import chex
import flax.linen as nn
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from homing_jax.learners.networks import NatureCNN, data_conv, loop_safe_conv

DN = ("NHWC", "HWIO", "NHWC")


def _lax_conv(x, w, s):
    return jax.lax.conv_general_dilated(x, w, (s, s), "VALID", dimension_numbers=DN)


@pytest.mark.parametrize("k, s, hw", [(8, 4, 23), (4, 2, 9), (3, 1, 7), (2, 3, 10)])
def test_loop_safe_conv_gradients_equal_lax(k, s, hw):
    # sizes where the last input rows or columns lie past the last window (23 = 3*4 + 8 + 3)
    kx, kw, kg = jax.random.split(jax.random.PRNGKey(k * 10 + s), 3)
    x = jax.random.normal(kx, (3, hw, hw + 1, 2))
    w = jax.random.normal(kw, (k, k, 2, 5))
    y = _lax_conv(x, w, s)
    g = jax.random.normal(kg, y.shape)
    chex.assert_trees_all_close(loop_safe_conv(x, w, s), y, rtol=1e-6)
    _, vjp_ref = jax.vjp(lambda a, b: _lax_conv(a, b, s), x, w)
    _, vjp_new = jax.vjp(lambda a, b: loop_safe_conv(a, b, s), x, w)
    dx_ref, dw_ref = vjp_ref(g)
    dx_new, dw_new = vjp_new(g)
    assert dw_new.shape == w.shape and dx_new.shape == x.shape
    chex.assert_trees_all_close((dx_new, dw_new), (dx_ref, dw_ref), rtol=1e-5, atol=1e-5)


def test_nature_cnn_matches_flax_conv_layers():
    # Parameter names, initial values, outputs and gradients of the flax-nn.Conv layout.
    class Reference(nn.Module):
        @nn.compact
        def __call__(self, obs):
            x = obs.astype(jnp.float32) / 255.0
            for f, k, s in zip((16, 32, 64), (8, 4, 3), (4, 2, 1), strict=True):
                x = nn.relu(nn.Conv(f, (k, k), strides=(s, s), padding="VALID")(x))
            x = nn.relu(nn.Dense(512)(x.reshape((x.shape[0], -1))))
            return nn.Dense(5)(x)

    obs = jax.random.randint(jax.random.PRNGKey(1), (2, 85, 84, 4), 0, 256).astype(jnp.uint8)
    ref, new = Reference(), NatureCNN(5)
    p_ref, p_new = ref.init(jax.random.PRNGKey(0), obs), new.init(jax.random.PRNGKey(0), obs)
    chex.assert_trees_all_equal(p_new, p_ref)
    chex.assert_trees_all_close(new.apply(p_new, obs), ref.apply(p_ref, obs), rtol=1e-6)

    def grads(m, p):
        return jax.grad(lambda q: jnp.sum(m.apply(q, obs) ** 2))(p)

    chex.assert_trees_all_close(grads(new, p_new), grads(ref, p_ref), rtol=1e-4, atol=1e-7)


def test_data_conv_keeps_the_kernel_gradient_and_drops_the_unused_input_gradient():
    kx, kw, kg = jax.random.split(jax.random.PRNGKey(7), 3)
    x = jax.random.normal(kx, (2, 23, 24, 3))
    w = jax.random.normal(kw, (8, 8, 3, 4))
    y = _lax_conv(x, w, 4)
    g = jax.random.normal(kg, y.shape)
    chex.assert_trees_all_close(data_conv(x, w, 4), y, rtol=1e-6)
    _, vjp_ref = jax.vjp(lambda a, b: _lax_conv(a, b, 4), x, w)
    _, vjp_new = jax.vjp(lambda a, b: data_conv(a, b, 4), x, w)
    (_, dw_ref), (dx_new, dw_new) = vjp_ref(g), vjp_new(g)
    chex.assert_trees_all_close(dw_new, dw_ref, rtol=1e-5, atol=1e-5)
    assert not np.any(np.asarray(dx_new))  # the observation is data: no gradient flows to it
