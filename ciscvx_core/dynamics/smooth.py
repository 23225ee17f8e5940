"""Smooth surrogates of nonsmooth functions (paper Sec. II notation and eq. 16).

All functions act elementwise (``smooth_norm`` reduces over the last axis) and are jnp-pure, so
they differentiate and vmap. ``h > 0`` is the smoothing width.
"""
import jax.numpy as jnp


def smooth_norm(x, h):
    """Pseudo-Huber Euclidean norm over the last axis: ``sqrt(|x|^2 + h^2) - h``.

    A 0-d ``x`` is treated as a scalar (then it equals :func:`smooth_abs`).
    """
    x = jnp.asarray(x)
    sq = x * x if x.ndim == 0 else jnp.sum(x * x, axis=-1)
    return jnp.sqrt(sq + h * h) - h


def smooth_abs(x, h):
    """Pseudo-Huber absolute value, elementwise: ``sqrt(x^2 + h^2) - h``."""
    return jnp.sqrt(x * x + h * h) - h


def smooth_ramp(x, h):
    """Huber ramp: 0 for x <= 0, x^2/(2h) for 0 < x < h, x - h/2 for x >= h.

    C^1, convex, and exactly zero where x <= 0 (a feasible path constraint g <= 0 adds nothing).
    """
    xc = jnp.clip(x, 0.0, h)
    return jnp.where(x >= h, x - 0.5 * h, xc * xc / (2.0 * h))


def fischer_burmeister(a, b, delta):
    """Relaxed Fischer-Burmeister function of eq. (16): ``a + b - sqrt(a^2 + b^2 + delta)``."""
    return a + b - jnp.sqrt(a * a + b * b + delta)
