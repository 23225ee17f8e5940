"""Contact surfaces in the x-z plane: height field, signed distance (eq. 18), contact frame.

The surface is ``H = {p : h(p) = 0}`` with ``h(p) = p_z - height(p_x)``. The signed distance is
approximated by eq. (18), ``sd(p) = h(p) / |grad h(p)|`` (exact on flat ground, accurate near
the surface). The contact frame at ``p`` uses the unit normal ``n = grad h / |grad h|`` (equal
to grad sd on the surface) and the tangent ``t = (n_z, -n_x)`` (``t = +x`` on flat ground), so
``[t n]`` is the rotation from contact to world coordinates, ``R_i^c`` in eq. (1b).
"""
from dataclasses import asdict, dataclass

import jax
import jax.numpy as jnp

TERRAIN_KINDS = ('flat', 'sinusoid')


@dataclass(frozen=True)
class Terrain:
    """``kind='flat'``: z = 0. ``kind='sinusoid'``: z = amplitude sin(2 pi x / wavelength)."""
    kind: str = 'flat'
    amplitude: float = 0.0
    wavelength: float = 1.0

    def __post_init__(self):
        if self.kind not in TERRAIN_KINDS:
            raise ValueError('terrain kind must be one of %s, got %r'
                             % (', '.join(TERRAIN_KINDS), self.kind))
        try:
            object.__setattr__(self, 'amplitude', float(self.amplitude))
            object.__setattr__(self, 'wavelength', float(self.wavelength))
        except (TypeError, ValueError):
            raise ValueError('terrain amplitude and wavelength must be numbers') from None
        if not self.wavelength > 0.0:
            raise ValueError('terrain wavelength must be > 0, got %r' % self.wavelength)
        if not jnp.isfinite(self.amplitude):
            raise ValueError('terrain amplitude must be finite')


def terrain_from_dict(d):
    """Terrain from a mapping with keys ``kind``, ``amplitude``, ``wavelength`` (all optional)."""
    if d is None:
        return Terrain()
    if isinstance(d, Terrain):
        return d
    unknown = set(d) - {'kind', 'amplitude', 'wavelength'}
    if unknown:
        raise ValueError('unknown terrain keys: %s' % ', '.join(sorted(unknown)))
    return Terrain(**dict(d))


def terrain_to_dict(terrain):
    return asdict(terrain)


def height(terrain, x):
    """Surface height at horizontal position ``x`` (any shape)."""
    if terrain.kind == 'flat':
        return jnp.zeros_like(jnp.asarray(x, dtype=float))
    k = 2.0 * jnp.pi / terrain.wavelength
    return terrain.amplitude * jnp.sin(k * x)


def _h(terrain, p):
    return p[1] - height(terrain, p[0])


def signed_distance(terrain, p):
    """Signed distance (eq. 18) of the point ``p`` = (x, z), shape (2,); positive above."""
    g = jax.grad(lambda pp: _h(terrain, pp))(p)
    return _h(terrain, p) / jnp.linalg.norm(g)


def contact_frame(terrain, p):
    """Contact frame at ``p`` (2,): ``(t (2,), n (2,))`` with n the unit normal of the level
    set of h through p and t = (n_z, -n_x)."""
    g = jax.grad(lambda pp: _h(terrain, pp))(p)
    n = g / jnp.linalg.norm(g)
    t = jnp.stack([n[1], -n[0]])
    return t, n
