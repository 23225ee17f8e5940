"""Named variable blocks and their affine scaling (paper Sec. VI, "affine scaling").

Every decision variable of the subproblem lives in a named block. A block carries an affine
scaling ``z = scale * zhat + offset`` between the physical value ``z`` (what the transcription and
the user see) and the scaled value ``zhat`` (what the convex solver sees). The layout gives each
block a contiguous range of global indices, in declaration order.
"""
from dataclasses import dataclass, field

import numpy as np


@dataclass(frozen=True)
class Block:
    """One named block of decision variables.

    Attributes:
        name: unique name of the block.
        shape: shape of the block's value (``()`` for a scalar).
        scale: positive scale, broadcastable to ``shape``: ``z = scale * zhat + offset``.
        offset: offset, broadcastable to ``shape``.
    """

    name: str
    shape: tuple
    scale: object = 1.0
    offset: object = 0.0

    def __post_init__(self):
        shape = (tuple(int(s) for s in self.shape) if isinstance(self.shape, (tuple, list))
                 else (int(self.shape),))
        if any(s < 0 for s in shape):
            raise ValueError(f'block {self.name!r}: negative dimension in shape {shape}')
        object.__setattr__(self, 'shape', shape)
        try:
            scale = np.broadcast_to(np.asarray(self.scale, dtype=float), shape).copy()
            offset = np.broadcast_to(np.asarray(self.offset, dtype=float), shape).copy()
        except ValueError as exc:
            raise ValueError(
                f'block {self.name!r}: scale/offset not broadcastable to shape {shape}') from exc
        if not np.all(np.isfinite(scale)) or np.any(scale <= 0.0):
            raise ValueError(f'block {self.name!r}: scale must be finite and > 0')
        if not np.all(np.isfinite(offset)):
            raise ValueError(f'block {self.name!r}: offset must be finite')
        scale.setflags(write=False)
        offset.setflags(write=False)
        object.__setattr__(self, 'scale', scale)
        object.__setattr__(self, 'offset', offset)

    @property
    def size(self) -> int:
        """Number of scalar variables in the block."""
        return int(np.prod(self.shape, dtype=int))


@dataclass(frozen=True)
class VariableLayout:
    """Global indexing of named blocks: block ``i`` occupies ``[start_i, start_i + size_i)``.

    Attributes:
        blocks: the blocks, in order.
        n: total number of scalar variables.
        scale: (n,) per-variable scale ``D`` (``z = D zhat + c``).
        offset: (n,) per-variable offset ``c``.
    """

    blocks: tuple
    n: int = field(init=False)
    scale: np.ndarray = field(init=False, repr=False)
    offset: np.ndarray = field(init=False, repr=False)
    _starts: dict = field(init=False, repr=False)

    def __post_init__(self):
        blocks = tuple(self.blocks)
        object.__setattr__(self, 'blocks', blocks)
        starts, start = {}, 0
        for b in blocks:
            if not isinstance(b, Block):
                raise TypeError(f'VariableLayout expects Block objects, got {type(b).__name__}')
            if b.name in starts:
                raise ValueError(f'duplicate block name {b.name!r}')
            starts[b.name] = start
            start += b.size
        object.__setattr__(self, '_starts', starts)
        object.__setattr__(self, 'n', start)
        scale = np.concatenate([b.scale.ravel() for b in blocks]) if blocks else np.zeros(0)
        offset = np.concatenate([b.offset.ravel() for b in blocks]) if blocks else np.zeros(0)
        scale.setflags(write=False)
        offset.setflags(write=False)
        object.__setattr__(self, 'scale', scale)
        object.__setattr__(self, 'offset', offset)

    def block(self, name: str) -> Block:
        """The block called ``name``."""
        for b in self.blocks:
            if b.name == name:
                return b
        raise KeyError(f'no block {name!r} in layout (blocks: {list(self._starts)})')

    def slice(self, name: str) -> slice:
        """The global index range of block ``name``."""
        b = self.block(name)
        s = self._starts[name]
        return slice(s, s + b.size)

    def index(self, name: str) -> np.ndarray:
        """Global indices of block ``name``, an int array of the block's shape."""
        b = self.block(name)
        s = self._starts[name]
        return np.arange(s, s + b.size, dtype=np.int64).reshape(b.shape)

    def pack(self, values: dict) -> np.ndarray:
        """(n,) physical vector from ``{block name: array of block shape}``; missing -> offset."""
        z = np.array(self.offset, dtype=float)
        unknown = set(values) - set(self._starts)
        if unknown:
            raise KeyError(f'unknown block(s) {sorted(unknown)}')
        for name, v in values.items():
            b = self.block(name)
            v = np.asarray(v, dtype=float)
            if v.shape != b.shape:
                v = np.broadcast_to(v, b.shape) if v.ndim == 0 else v
                if v.shape != b.shape:
                    raise ValueError(f'block {name!r}: expected shape {b.shape}, got {v.shape}')
            z[self.slice(name)] = v.ravel()
        return z

    def unpack(self, z: np.ndarray) -> dict:
        """``{block name: array of block shape}`` from a (n,) vector (copies)."""
        z = np.asarray(z, dtype=float)
        if z.shape != (self.n,):
            raise ValueError(f'expected a vector of shape ({self.n},), got {z.shape}')
        return {b.name: z[self.slice(b.name)].reshape(b.shape).copy() for b in self.blocks}

    def to_scaled(self, z: np.ndarray) -> np.ndarray:
        """zhat = (z - c) / D, (n,) -> (n,)."""
        return (np.asarray(z, dtype=float) - self.offset) / self.scale

    def from_scaled(self, zhat: np.ndarray) -> np.ndarray:
        """z = D zhat + c, (n,) -> (n,)."""
        return self.scale * np.asarray(zhat, dtype=float) + self.offset
