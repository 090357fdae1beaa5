"""Compact blob encoding of a :class:`~pedictl.records.Trajectory`.

One trial's trajectory is stored as ONE blob (not one row per sample, which is what makes
MLflow-style stores slow and huge): every channel's samples as a raw little-endian array in
the channel's own dtype, the arrays concatenated in channel order, the whole zlib-compressed.
Names, units and dtypes travel beside the blob as a small JSON list (``channels_meta``), so a
reader can list channels without inflating the data.

Codecs (the name is stored beside each blob; every one stays readable):

- ``zlib-le-v1``: the arrays as they are, zlib level 6.
- ``zlib-shuffle-le-v2`` (written now): each array's bytes regrouped by significance (all the
  samples' first bytes, then all their second bytes, ...: the byte shuffle of HDF5 and Blosc),
  zlib level 1. A signal that changes slowly has near-constant high bytes, which zlib then
  finds: a hop trial's blob is 20 % smaller and encodes in half the time (12 ms against 22 ms
  for 1,600 ticks of 115 channels), which every ``pedictl run`` pays once per trial.

Round trip is exact, bit for bit (NaN payloads and signed zeros included), for float16/32/64,
signed/unsigned integers and bool.
"""

from __future__ import annotations

import zlib
from typing import Any, TypedDict

import numpy as np

from pedictl.records import Channel, Trajectory

CODEC_NAME = "zlib-shuffle-le-v2"
"""Name written beside every blob; a future codec gets a new name and decode dispatches on it."""
CODECS = ("zlib-le-v1", CODEC_NAME)  # every codec this pedictl reads

ZLIB_LEVEL = 1  # on shuffled bytes level 6 gains 2 % of size for 35 % more time

# numpy kinds we store: f = float, i = signed int, u = unsigned int, b = bool.
_ALLOWED_KINDS = frozenset("fiub")


class ChannelMeta(TypedDict):
    """Description of one channel inside a blob (stored as JSON in ``trajectories.channels``)."""

    name: str
    unit: str
    dtype: str  # numpy dtype name, e.g. "float64", "float32", "int32", "bool"


class CodecError(ValueError):
    """A trajectory cannot be encoded, or a blob does not match its channel metadata."""


def _le(dtype: np.dtype[Any]) -> np.dtype[Any]:
    """The little-endian version of ``dtype`` (bool and 1-byte types have no byte order)."""
    return dtype.newbyteorder("<")


def encode(traj: Trajectory) -> tuple[str, list[ChannelMeta], bytes]:
    """Encode ``traj`` as ``(codec_name, channels_meta, blob)``.

    Every channel must be a 1-D numeric or bool array, all of the same length (one sample per
    control tick). Raises :class:`CodecError` otherwise.
    """
    n_ticks = len(traj)
    meta: list[ChannelMeta] = []
    parts: list[bytes] = []
    seen: set[str] = set()
    for ch in traj.channels:
        data = np.asarray(ch.data)
        if data.ndim != 1:
            raise CodecError(f"channel {ch.name!r}: expected a 1-D array, got shape {data.shape}")
        if data.dtype.kind not in _ALLOWED_KINDS:
            raise CodecError(f"channel {ch.name!r}: dtype {data.dtype} is not float, int or bool")
        if len(data) != n_ticks:
            raise CodecError(
                f"channel {ch.name!r} has {len(data)} samples, expected {n_ticks} "
                "(every channel has one sample per tick)"
            )
        if ch.name in seen:
            raise CodecError(f"channel {ch.name!r} appears twice")
        seen.add(ch.name)
        meta.append({"name": ch.name, "unit": ch.unit, "dtype": data.dtype.name})
        parts.append(_shuffle(data.astype(_le(data.dtype), copy=False)))
    return CODEC_NAME, meta, zlib.compress(b"".join(parts), ZLIB_LEVEL)


def _shuffle(le: np.ndarray) -> bytes:
    """The bytes of the little-endian array ``le`` grouped by significance: byte 0 of every
    sample, then byte 1 of every sample, ... (one plane per byte of the dtype)."""
    if le.dtype.itemsize == 1:
        return le.tobytes()
    return np.ascontiguousarray(le.view(np.uint8).reshape(-1, le.dtype.itemsize).T).tobytes()


def _unshuffle(raw: bytes, offset: int, n: int, le: np.dtype[Any]) -> np.ndarray:
    """Inverse of :func:`_shuffle` for ``n`` samples of ``le`` starting at byte ``offset``."""
    planes = np.frombuffer(raw, dtype=np.uint8, count=n * le.itemsize, offset=offset)
    return np.ascontiguousarray(planes.reshape(le.itemsize, n).T).view(le).reshape(n)


def decode(
    channels_meta: list[ChannelMeta] | list[dict[str, Any]],
    blob: bytes,
    n_ticks: int,
    codec: str = CODEC_NAME,
) -> Trajectory:
    """Rebuild the :class:`Trajectory` encoded by :func:`encode`.

    ``n_ticks`` is the number of samples per channel (stored beside the blob). Arrays come back
    in native byte order, writable, in the dtype they were saved with.
    """
    if codec not in CODECS:
        raise CodecError(f"unknown trajectory codec {codec!r} (this pedictl reads {', '.join(CODECS)})")
    try:
        raw = zlib.decompress(blob)
    except zlib.error as exc:
        raise CodecError(f"corrupt trajectory blob: {exc}") from exc
    dtypes = [np.dtype(m["dtype"]) for m in channels_meta]
    expected = sum(n_ticks * dt.itemsize for dt in dtypes)
    if len(raw) != expected:
        raise CodecError(
            f"trajectory blob holds {len(raw)} bytes, channel metadata says {expected} "
            f"({len(dtypes)} channels x {n_ticks} ticks)"
        )
    channels: list[Channel] = []
    offset = 0
    for m, dt in zip(channels_meta, dtypes):
        if codec == "zlib-le-v1":
            arr = np.frombuffer(raw, dtype=_le(dt), count=n_ticks, offset=offset)
        else:
            arr = _unshuffle(raw, offset, n_ticks, _le(dt))
        offset += n_ticks * dt.itemsize
        # astype copies into a native-order array that owns its memory (frombuffer is read-only).
        channels.append(Channel(name=m["name"], unit=m["unit"], data=arr.astype(dt, copy=True)))
    return Trajectory(channels=channels)
