"""The episodes of a Minari HDF5 dataset written with h5py's low-level API: the same file, byte for byte, as
``minari.create_dataset_from_buffers`` (its ``HDF5Storage.update_episodes``) followed by
``storage.update_episode_metadata``, at a fraction of the cost.

Minari writes every episode through h5py's high-level API: one ``create_dataset`` per array and one
``attrs[...] =`` per attribute, each rebuilding its property lists, datatype and dataspace in Python (about
2 ms per episode of a passive-shoulder dataset: more than the episode's solve and replay).  :class:`EpisodeWriter`
makes exactly the same HDF5 calls in the same order, with the same arguments, but builds each property list,
datatype and dataspace once (HDF5 copies them into the object it creates) and skips the checks that cannot fail
here.  The chunk shape of each kind of array is h5py's own (``chunks=True``), read back from the first dataset of
that shape, which is created through the high-level API exactly as Minari does.

:func:`write_episodes` is Minari's ``update_episodes`` (one file session, the file's root group tracking creation
order), :func:`write_episode_attrs` its ``update_episode_metadata`` (a second session).  The results' byte
identity with Minari's own writer is pinned by ``tests/training/test_datasets.py``.

| Minari's call | here |
|---------------|------|
| ``file.create_group("episode_<i>")`` | ``h5g.create`` with h5py's link and group creation property lists (no times tracked) |
| ``group.attrs["id"] = i``, ``["total_steps"]`` | ``h5a.create`` + ``write`` with the datatype h5py derives from the value |
| ``group.create_dataset(key, data=a, chunks=True, maxshape=(None, *a.shape[1:]))`` | ``h5d.create`` + ``write`` with the same chunk shape, no times, no attribute order tracking |
| ``infos`` (a dict) | a subgroup ``infos``, its arrays the same way, in the dict's order |
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

import h5py
import numpy as np
from h5py import h5a, h5d, h5g, h5p, h5s, h5t

__all__ = ["EpisodeWriter", "write_episodes", "write_episode_attrs", "EPISODE_ARRAYS", "HDF5_FILE"]

HDF5_FILE = "main_data.hdf5"
"""The HDF5 file of a Minari dataset's ``data`` directory (Minari's ``HDF5Storage``)."""

_STR = h5t.string_dtype()
"""h5py's dtype of a ``str`` value (variable-length UTF-8)."""

EPISODE_ARRAYS = ("observations", "actions", "rewards", "terminations", "truncations")
"""The episode's arrays in the order Minari writes them (then the ``infos`` group)."""


class EpisodeWriter:
    """Writes episode groups into an open :class:`h5py.File` the way Minari's ``HDF5Storage`` does (module
    docstring), reusing property lists, datatypes and dataspaces."""

    def __init__(self) -> None:
        self._lcpl = h5p.create(h5p.LINK_CREATE)  # h5py's default link creation list, ASCII names
        self._lcpl.set_create_intermediate_group(True)
        self._lcpl.set_char_encoding(h5t.CSET_ASCII)
        self._gcpl = h5p.create(h5p.GROUP_CREATE)  # create_group(track_order=False, track_times=False)
        self._gcpl.set_obj_track_times(False)
        self._types: dict[Any, tuple[Any, Any]] = {}
        self._spaces: dict[tuple, Any] = {}
        self._dcpls: dict[tuple, tuple[Any, bool]] = {}
        """Per array shape and dtype: the dataset creation list, and whether the array is one whole chunk."""

    # -- the pieces h5py would rebuild each time -------------------------------------------------------------
    def _type(self, dtype: np.dtype) -> tuple[Any, Any]:
        """``(py_create(dtype, logical=True), py_create(dtype))``: the file and memory types h5py uses (keyed by
        the dtype and its metadata: h5py's string dtypes are object dtypes that compare equal)."""
        key = (dtype.str, repr(dtype.metadata))
        t = self._types.get(key)
        if t is None:
            t = self._types[key] = (h5t.py_create(dtype, logical=True), h5t.py_create(dtype))
        return t

    def _space(self, shape: tuple, maxshape: tuple | None = None) -> Any:
        key = (shape, maxshape)
        s = self._spaces.get(key)
        if s is None:
            s = self._spaces[key] = h5s.create_simple(shape) if maxshape is None else h5s.create_simple(shape, maxshape)
        return s

    # -- groups, attributes, datasets ----------------------------------------------------------------------
    def group(self, parent: Any, name: str) -> Any:
        """``parent.create_group(name)`` (h5py's defaults): the new group's low-level id."""
        return h5g.create(parent, name.encode("ascii"), lcpl=self._lcpl, gcpl=self._gcpl)

    def attr(self, obj: Any, name: str, value: Any) -> None:
        """``obj.attrs[name] = value`` for ``obj`` a group's low-level id, as h5py does it: the value as an array
        (a ``str`` variable-length UTF-8), an existing attribute of that name replaced."""
        if isinstance(value, str):
            data = np.asarray(value, dtype=_STR).view(_STR)
        else:
            data = np.asarray(value, order="C")
            if data.dtype.kind not in "biuf":  # bytes, objects, structured: h5py itself
                h5py.Group(obj).attrs[name] = value
                return
        ftype, mtype = self._type(data.dtype)
        bname = name.encode("ascii")
        if h5a.exists(obj, bname):
            h5a.delete(obj, bname)
        attr = h5a.create(obj, bname, ftype, self._space(data.shape))
        try:
            attr.write(data, mtype=mtype)
        finally:
            attr.close()

    def dataset(self, parent: Any, name: str, data: np.ndarray) -> None:
        """``parent.create_dataset(name, data=data, chunks=True, maxshape=(None, *data.shape[1:]))`` (Minari's
        call for an episode's array).  An array that is one whole chunk (h5py's chunk shape for an episode's
        arrays up to thousands of steps) goes to the file as that chunk (``write_direct_chunk``: no filters,
        and a native numeric array's bytes are the file's), the same bytes as a ``write`` through HDF5's chunk
        cache."""
        data = np.asarray(data, order="C")
        if data.ndim == 0 or data.dtype.kind not in "biuf" or not data.dtype.isnative:
            raise ValueError(f"episode array {name!r}: expected a native numeric array of at least one dimension")
        maxshape = (None, *data.shape[1:])
        key = (data.shape, data.dtype.str)
        made = self._dcpls.get(key)
        if made is None:  # the first of its kind through h5py, which picks the chunk shape
            ds = h5py.Group(parent).create_dataset(name, data=data, chunks=True, maxshape=maxshape)
            dcpl = h5p.create(h5p.DATASET_CREATE)
            dcpl.set_chunk(ds.chunks)
            dcpl.set_obj_track_times(False)
            dcpl.set_attr_creation_order(0)
            self._dcpls[key] = (dcpl, ds.chunks == data.shape)
            return
        dcpl, whole = made
        ftype, _ = self._type(data.dtype)
        limits = tuple(h5s.UNLIMITED if m is None else m for m in maxshape)
        dsid = h5d.create(parent, name.encode("ascii"), ftype, self._space(data.shape, limits), dcpl=dcpl)
        if whole:
            dsid.write_direct_chunk((0,) * data.ndim, data.tobytes())
        else:
            dsid.write(h5s.ALL, h5s.ALL, data)

    def episode(self, root: Any, index: int, arrays: Mapping[str, Any]) -> int:
        """Episode group ``episode_<index>`` of ``arrays`` (:data:`EPISODE_ARRAYS` and ``infos``, a dict of
        arrays) with its ``id`` and ``total_steps`` attributes; returns its steps."""
        gid = self.group(root, f"episode_{index}")
        steps = len(arrays["rewards"])
        self.attr(gid, "id", index)
        self.attr(gid, "total_steps", steps)
        for key in EPISODE_ARRAYS:
            self.dataset(gid, key, arrays[key])
        infos = self.group(gid, "infos")
        for key, value in arrays["infos"].items():
            self.dataset(infos, key, value)
        return steps


def write_episodes(path: str | Path, episodes: Iterable[Mapping[str, Any]]) -> tuple[int, int]:
    """Minari's ``HDF5Storage.update_episodes`` of episode buffers ``0, 1, ...`` (no seeds, no options) into the
    (empty or new) file ``path``; returns ``(episodes, steps)`` for the dataset's metadata
    (``total_episodes``, ``total_steps``)."""
    writer = EpisodeWriter()
    n = steps = 0
    with h5py.File(path, "a", track_order=True) as f:
        for n, arrays in enumerate(episodes, start=1):
            steps += writer.episode(f.id, n - 1, arrays)
    return n, steps


def write_episode_attrs(path: str | Path, attrs: Iterable[Mapping[str, Any]]) -> None:
    """Minari's ``HDF5Storage.update_episode_metadata``: the attributes ``attrs[i]`` (in their order) added to
    episode ``i`` of the file ``path``."""
    writer = EpisodeWriter()
    with h5py.File(path, "a") as f:
        for i, meta in enumerate(attrs):
            gid = h5g.open(f.id, f"episode_{i}".encode("ascii"))
            for name, value in meta.items():
                writer.attr(gid, name, value)
