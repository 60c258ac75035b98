"""Q-networks for the DQN learner, selected by name from a registry.

``nature_cnn`` is the report's network (Mnih et al. 2013/2015 layout): a uint8 frame stack
``[H, W, C]`` scaled to ``[0, 1]``, conv 16@8x8/4, conv 32@4x4/2, conv 64@3x3/1 (VALID, ReLU),
flatten, dense 512 (ReLU), dense ``num_actions``. For the 84x84 image the flattened size is
7*7*64 = 3136. For the report's 85x84 input (84 image rows + 1 lidar row) it is *also* 3136: with
VALID padding and stride 4 the first conv's windows start at rows 0, 4, ..., 76 and cover rows
0..83 only, so row 84 never reaches the network. The report's PyTorch model (padding 0) therefore
ignored a lidar row appended at the bottom; put the lidar row first (row 0) if it must be seen.

``mlp`` is a small head for low-dimensional float inputs (lidar-only, state vectors). Inputs of
any rank are flattened over their observation axes.

Every network accepts leading batch axes: ``apply(params, obs[..., *obs_shape]) -> q[..., A]``.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from functools import partial
from typing import Any

import flax.linen as nn
import jax
import jax.numpy as jnp

from homing_jax.registry import Registry

Initializer = Callable[..., jax.Array]
NetworkBuilder = Callable[..., nn.Module]

INIT_NAMES = ("flax", "uniform")
INPUT_SCALES = ("unit", "report")
"""How ``nature_cnn`` turns a uint8 frame into its float input: ``"unit"`` divides every byte
by 255; ``"report"`` decodes the homing ``camera_lidar`` frame into the DQN report's values
(section 3.1): grey in [0, 1], target pixels 255, the lidar row in metres."""


def symmetric_uniform(scale: float) -> Initializer:
    """Return an initialiser drawing from U[-scale, scale] (the report uses scale 0.01).

    ``jax.nn.initializers.uniform`` draws from [0, scale), which is not what the report did.
    """

    def init(key: jax.Array, shape: Sequence[int], dtype: Any = jnp.float32) -> jax.Array:
        return jax.random.uniform(key, shape, dtype, minval=-scale, maxval=scale)

    return init


def _initializers(weight_init: str, init_scale: float) -> dict[str, Initializer]:
    """Kernel and bias initialisers: 'flax' (its defaults) or the report's 'uniform'."""
    if weight_init == "flax":
        return {}
    if weight_init == "uniform":
        # The report initialises all weights (biases included) uniformly in [-0.01, 0.01].
        fn = symmetric_uniform(init_scale)
        return {"kernel_init": fn, "bias_init": fn}
    raise ValueError(f"unknown weight_init {weight_init!r}; known: {list(INIT_NAMES)}")


def _to_float(x: jax.Array) -> jax.Array:
    """uint8 images are scaled to [0, 1]; float inputs pass through unchanged."""
    if jnp.issubdtype(x.dtype, jnp.integer):
        return x.astype(jnp.float32) / 255.0
    return x.astype(jnp.float32)


def report_input(x: jax.Array) -> jax.Array:
    """The report's network input from homing ``camera_lidar`` frames ``[..., H + 1, W, C]``.

    Row 0 is the lidar in 0.1 m units (``sensors/observation.py``; the homing task puts it on
    top) and becomes metres (3 m range, 10 beyond: "lengths that are too large to estimate are
    assigned a value of 10"); the image rows hold ``round(254 g)`` with target pixels 255 and
    become ``g`` in [0, 1] with targets 255 ("Colour information ranges from 0 to 1 excluding
    pixels with the colour matching the target which are assigned values of 255").
    """
    f = x.astype(jnp.float32)
    lidar, img = f[..., :1, :, :], f[..., 1:, :, :]
    img = jnp.where(img == 255.0, 255.0, img / 254.0)
    return jnp.concatenate([lidar * 0.1, img], axis=-3)


_NHWC = ("NHWC", "HWIO", "NHWC")


def _conv(x: jax.Array, w: jax.Array, stride: int) -> jax.Array:
    return jax.lax.conv_general_dilated(x, w, (stride, stride), "VALID", dimension_numbers=_NHWC)


@partial(jax.custom_vjp, nondiff_argnums=(2,))
def loop_safe_conv(x: jax.Array, w: jax.Array, stride: int) -> jax.Array:
    """A VALID NHWC/HWIO convolution whose kernel gradient XLA's CPU backend runs fast in loops.

    Forward and input gradient are ``lax.conv_general_dilated``'s own. The kernel gradient is
    the same sum written as a canonical convolution: the input transposed to ``[C_in, H, W, B]``
    (channels as the batch, the batch as the features) convolved with the output gradient
    ``[Y, X, B, C_out]`` dilated by the stride. JAX's own transpose rule gives the same numbers
    in a non-canonical layout, which XLA's CPU backend rewrites to a fast form only outside
    loops: inside the trainer's ``lax.scan`` it ran about 4x slower (``benchmarks/cnn_grad.py``).
    """
    return _conv(x, w, stride)


def _loop_safe_fwd(x, w, stride):
    return _conv(x, w, stride), (x, w)


def _kernel_grad(x, w, g, stride):
    kh, kw = w.shape[:2]
    xt = x.transpose(3, 1, 2, 0)  # [C_in, H, W, B]
    gt = g.transpose(1, 2, 0, 3)  # [Y, X, B, C_out]
    dw = jax.lax.conv_general_dilated(
        xt, gt, (1, 1), "VALID", rhs_dilation=(stride, stride), dimension_numbers=_NHWC
    )  # [C_in, >= kh, >= kw, C_out]: rows past the last window are not part of the kernel
    return dw[:, :kh, :kw, :].transpose(1, 2, 0, 3).astype(w.dtype)


def _loop_safe_bwd(stride, res, g):
    x, w = res
    _, vjp_x = jax.vjp(lambda xx: _conv(xx, w, stride), x)
    return vjp_x(g)[0], _kernel_grad(x, w, g, stride)


loop_safe_conv.defvjp(_loop_safe_fwd, _loop_safe_bwd)


@partial(jax.custom_vjp, nondiff_argnums=(2,))
def data_conv(x: jax.Array, w: jax.Array, stride: int) -> jax.Array:
    """:func:`loop_safe_conv` of a layer whose input is data (the observation): the same
    forward and kernel gradient, and a zero input gradient instead of the transposed
    convolution nobody reads (a network's first layer; about a third of the Nature CNN's
    backward convolution work)."""
    return _conv(x, w, stride)


def _data_bwd(stride, res, g):
    x, w = res
    return jnp.zeros_like(x), _kernel_grad(x, w, g, stride)


def _data_fwd(x, w, stride):
    return _conv(x, w, stride), (x, w)


data_conv.defvjp(_data_fwd, _data_bwd)


class Conv(nn.Module):
    """A VALID convolution with bias over ``[B, H, W, C]`` (``nn.Conv``'s parameter names and
    initialisers), differentiated by :func:`loop_safe_conv`, or by :func:`data_conv` (no
    input gradient) with ``input_is_data``: the first layer, whose input is the observation."""

    features: int
    kernel: int
    stride: int
    kernel_init: Initializer = nn.initializers.lecun_normal()
    bias_init: Initializer = nn.initializers.zeros_init()
    input_is_data: bool = False

    @nn.compact
    def __call__(self, x: jax.Array) -> jax.Array:
        shape = (self.kernel, self.kernel, x.shape[-1], self.features)
        w = self.param("kernel", self.kernel_init, shape, jnp.float32)
        b = self.param("bias", self.bias_init, (self.features,), jnp.float32)
        conv = data_conv if self.input_is_data else loop_safe_conv
        return conv(x, w, self.stride) + b


class NatureCNN(nn.Module):
    """Three VALID convs + two dense layers over a ``[..., H, W, C]`` frame stack."""

    num_actions: int
    features: tuple[int, ...] = (16, 32, 64)
    kernels: tuple[int, ...] = (8, 4, 3)
    strides: tuple[int, ...] = (4, 2, 1)
    hidden: int = 512
    weight_init: str = "flax"
    init_scale: float = 0.01
    input_scale: str = "unit"

    @nn.compact
    def __call__(self, obs: jax.Array) -> jax.Array:
        inits = _initializers(self.weight_init, self.init_scale)
        batch_shape = obs.shape[:-3]
        x = report_input(obs) if self.input_scale == "report" else _to_float(obs)
        x = x.reshape((-1, *obs.shape[-3:]))  # flax conv wants one batch axis
        layers = zip(self.features, self.kernels, self.strides, strict=True)
        for i, (feat, k, s) in enumerate(layers):
            x = Conv(feat, k, s, name=f"Conv_{i}", input_is_data=i == 0, **inits)(x)
            x = nn.relu(x)
        x = x.reshape((x.shape[0], -1))
        x = nn.relu(nn.Dense(self.hidden, **inits)(x))
        q = nn.Dense(self.num_actions, **inits)(x)
        return q.reshape((*batch_shape, self.num_actions))


class MLP(nn.Module):
    """Dense ReLU layers over the flattened last ``obs_ndim`` axes of the input."""

    num_actions: int
    obs_ndim: int = 1
    hidden_sizes: tuple[int, ...] = (64, 64)
    weight_init: str = "flax"
    init_scale: float = 0.01

    @nn.compact
    def __call__(self, obs: jax.Array) -> jax.Array:
        inits = _initializers(self.weight_init, self.init_scale)
        batch_shape = obs.shape[: obs.ndim - self.obs_ndim]
        x = _to_float(obs).reshape((*batch_shape, -1))
        for size in self.hidden_sizes:
            x = nn.relu(nn.Dense(size, **inits)(x))
        return nn.Dense(self.num_actions, **inits)(x)


def conv_output_hw(
    height: int, width: int, kernels: Sequence[int], strides: Sequence[int]
) -> list[tuple[int, int]]:
    """Spatial sizes after each VALID conv; raises ValueError when the image is too small.

    Args:
        height: input rows.
        width: input columns.
        kernels: square kernel size per conv layer.
        strides: stride per conv layer.

    Returns:
        ``[(h1, w1), (h2, w2), ...]``, one entry per layer.
    """
    sizes = []
    h, w = height, width
    for i, (k, s) in enumerate(zip(kernels, strides, strict=True)):
        if h < k or w < k:
            raise ValueError(
                f"image {height}x{width} is too small for the conv stack: layer {i} gets "
                f"{h}x{w} but its kernel is {k}x{k} (kernels={tuple(kernels)}, "
                f"strides={tuple(strides)})"
            )
        h, w = (h - k) // s + 1, (w - k) // s + 1
        sizes.append((h, w))
    return sizes


def _build_nature_cnn(obs_shape: tuple[int, ...], num_actions: int, **kwargs: Any) -> nn.Module:
    if len(obs_shape) != 3:
        raise ValueError(f"nature_cnn wants an [H, W, C] observation, got shape {obs_shape}")
    net = NatureCNN(num_actions=num_actions, **kwargs)
    if net.input_scale not in INPUT_SCALES:
        raise ValueError(f"unknown input_scale {net.input_scale!r}; known: {list(INPUT_SCALES)}")
    if net.input_scale == "report" and obs_shape[0] != obs_shape[1] + 1:
        raise ValueError(
            f"input_scale='report' decodes the homing camera_lidar frame [W + 1, W, C] (lidar "
            f"row on top), got an observation of shape {obs_shape}"
        )
    if not len(net.features) == len(net.kernels) == len(net.strides):
        raise ValueError("nature_cnn: features, kernels and strides must have equal lengths")
    conv_output_hw(obs_shape[0], obs_shape[1], net.kernels, net.strides)
    return net


def _build_mlp(obs_shape: tuple[int, ...], num_actions: int, **kwargs: Any) -> nn.Module:
    if len(obs_shape) == 0:
        raise ValueError("mlp wants an observation with at least one axis")
    return MLP(num_actions=num_actions, obs_ndim=len(obs_shape), **kwargs)


_NETWORKS = Registry("network")  # the one registry mechanism (homing_jax/registry.py)
_NETWORKS.register("nature_cnn", _build_nature_cnn)
_NETWORKS.register("mlp", _build_mlp)


def register_network(name: str, builder: NetworkBuilder, *, replace: bool = False) -> None:
    """Add ``builder(obs_shape, num_actions, **kwargs) -> nn.Module`` under ``name``.

    Raises:
        ValueError: if ``name`` is already registered and ``replace`` is False.
    """
    _NETWORKS.register(name, builder, replace=replace)


def network_names() -> list[str]:
    """Return the registered network names."""
    return _NETWORKS.names()


def make_network(name: str, obs_shape: Sequence[int], num_actions: int, **kwargs: Any) -> nn.Module:
    """Build and validate the network ``name`` for one observation of ``obs_shape``.

    Validation (names, image size against the conv stack) happens here, in Python, so a bad
    configuration fails before anything is traced or compiled.

    Args:
        name: a registered network name (see ``network_names()``).
        obs_shape: shape of one unbatched observation, e.g. ``(85, 84, 4)``.
        num_actions: size of the Q-value output.
        **kwargs: module fields, e.g. ``hidden_sizes=(32,)``, ``weight_init='uniform'``
            (report init, U[-init_scale, init_scale] with ``init_scale=0.01``) or 'flax'.

    Returns:
        A flax linen module mapping ``[..., *obs_shape] -> [..., num_actions]``.
    """
    builder = _NETWORKS.get(name)  # KeyError listing the known names
    if num_actions < 1:
        raise ValueError(f"num_actions must be >= 1, got {num_actions}")
    weight_init = kwargs.get("weight_init", "flax")
    if weight_init not in INIT_NAMES:
        raise ValueError(f"unknown weight_init {weight_init!r}; known: {list(INIT_NAMES)}")
    return builder(tuple(int(d) for d in obs_shape), num_actions, **kwargs)
