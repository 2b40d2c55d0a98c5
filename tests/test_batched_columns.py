"""The recording's columns (sim.batched.columns): np.empty's arrays, mapped up front."""

from __future__ import annotations

import mmap

import numpy as np

from sim.batched import columns


def test_a_large_column_is_a_writable_mapping_that_keeps_what_is_written():
    shape = (1200, 200, 3)  # 5.8 MB: mapped
    a = columns.empty(shape)
    assert a.shape == shape and a.dtype == np.float64
    assert a.flags.c_contiguous and a.flags.writeable
    assert isinstance(a.base.base.obj, mmap.mmap)  # the anonymous mapping, kept by views
    a[...] = np.arange(a.size, dtype=float).reshape(shape)
    view = a[:, 7]  # as a Trajectory's field is a view of its episode's column
    del a
    assert view[5, 2] == 5 * 600 + 7 * 3 + 2


def test_a_small_column_or_a_failed_mapping_is_np_empty(monkeypatch):
    small = columns.empty((10, 4, 3))
    assert small.shape == (10, 4, 3) and small.base is None  # np.empty's own memory

    def refuse(*args, **kwargs):
        raise OSError(12, "Cannot allocate memory")

    monkeypatch.setattr(mmap, "mmap", refuse)
    big = columns.empty((2000, 200, 3))
    assert big.shape == (2000, 200, 3) and big.base is None
