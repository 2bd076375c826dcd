"""The dataset's compressed chunks are made in threads and stored raw (analysis/response_file.py).

Reference: the same float32 columns written by HDF5 itself (h5py, the same chunks, shuffle and
deflate level). The stored chunks must inflate to the very bytes HDF5 compresses (the shuffled
samples, the last chunk padded as HDF5 pads it), and with the standard library's deflate be those
very bytes; the values read back are the values given, with the columns outside the mask left
missing (no chunk stored). The ISA-L deflate (``isal``, used when installed) writes other
compressed bytes for the same data: any zlib inflate must read them back exactly.
"""

from __future__ import annotations

import zlib

import h5py
import numpy as np
import pytest

from tbmdyn import api
from tbmdyn.analysis import response_file


@pytest.fixture(scope="module")
def res():
    return api.simulate(api.load_machine(), duration=0.02, output_every=1)  # 201 samples


def _written(res, path, monkeypatch):
    monkeypatch.setattr(response_file, "CHUNK_ROWS", 37)  # several chunks per column, a padded last one
    res.to_netcdf(path)
    mask = np.array([not lb.endswith(("rx", "ry", "rz")) for lb in res.dofs])
    ref = path.with_suffix(".ref.h5")
    want = res.displacement.astype(np.float32)
    with h5py.File(ref, "w") as g:
        e = g.create_dataset("t", shape=want.shape, dtype=np.float32, chunks=(37, 1), fillvalue=np.float32(np.nan),
                             compression="gzip", compression_opts=response_file.COMPRESSION["compression_opts"],
                             shuffle=True)
        for j in np.flatnonzero(mask):
            e[:, j] = want[:, j]
    return mask, want, ref


def _chunks(path, name):
    with h5py.File(path, "r") as f:
        d = f[name]
        return {d.id.get_chunk_info(k).chunk_offset: d.id.read_direct_chunk(d.id.get_chunk_info(k).chunk_offset)
                for k in range(d.id.get_num_chunks())}


def test_chunks_inflate_to_the_bytes_hdf5_compresses(res, tmp_path, monkeypatch):
    path = tmp_path / "run.nc"
    mask, want, ref = _written(res, path, monkeypatch)
    with h5py.File(path, "r") as f:
        d = f["translation"]
        assert d.chunks == (37, 1) and d.compression == "gzip" and d.shuffle
        got = d[...]
        np.testing.assert_array_equal(got[:, mask], want[:, mask])
        assert np.all(np.isnan(got[:, ~mask]))
    ours, hdf5 = _chunks(path, "translation"), _chunks(ref, "t")
    assert len(ours) == len(hdf5) == mask.sum() * 6  # ceil(201 / 37) per column
    for offset, (filters, raw) in hdf5.items():
        assert ours[offset][0] == filters == 0  # every filter applied
        assert zlib.decompress(ours[offset][1]) == zlib.decompress(raw), offset


def test_with_the_standard_deflate_the_chunks_are_hdf5s_bytes(res, tmp_path, monkeypatch):
    monkeypatch.setattr(response_file, "deflate_function", lambda: zlib.compress)
    path = tmp_path / "run.nc"
    _, _, ref = _written(res, path, monkeypatch)
    ours, hdf5 = _chunks(path, "translation"), _chunks(ref, "t")
    assert ours == hdf5


def test_isal_deflate_is_read_back_exactly_by_zlib():
    isal_zlib = pytest.importorskip("isal.isal_zlib")
    assert response_file.deflate_function() is isal_zlib.compress
    rng = np.random.default_rng(4)
    part = np.cumsum(rng.normal(size=16384)).astype(np.float32)  # a smooth signal with noisy low bits
    shuffled = part.view(np.uint8).reshape(-1, 4).T.tobytes()
    packed = response_file.deflate_function()(shuffled, response_file.COMPRESSION["compression_opts"])
    assert zlib.decompress(packed) == shuffled
    assert len(packed) < 0.95 * len(shuffled)  # the shuffled exponent bytes do compress
