import zipfile

import numpy as np
import pytest

from rtctl import data, datastats, splits
from rtctl.errors import DataError
from tests.conftest import REFERENCE


def tiny(n=5, seed=0):
    rng = np.random.default_rng(seed)
    lengths = rng.integers(40, 80, n)
    ee = np.zeros((lengths.sum(), 7), np.float32)
    ee[:, :3] = rng.normal(size=(lengths.sum(), 3))
    ee[:, 6] = 1.0
    off = np.concatenate(([0], np.cumsum(lengths))).astype(np.int64)
    return data.TrajectorySet(ee, off, rng.normal(size=(n, 3)).astype(np.float32), 20)


def test_roundtrip_is_byte_reproducible(tmp_path):
    ts = tiny()
    h1 = data.write_npz(tmp_path / "a.npz", ts)
    h2 = data.write_npz(tmp_path / "b.npz", ts)
    assert h1 == h2 == data.sha256_file(tmp_path / "a.npz")
    back = data.read_npz(tmp_path / "a.npz")
    np.testing.assert_array_equal(back.ee, ts.ee)
    np.testing.assert_array_equal(back.offsets, ts.offsets)
    assert back.frequency_hz == 20


@pytest.mark.skipif(not REFERENCE.is_file(), reason="data/authors_generator_200.npz not placed")
def test_reads_the_authors_reference():
    ts = data.load(REFERENCE)
    s = datastats.statistics(ts)
    assert s["count"] == 200 and s["frequency_hz"] == 20
    assert s["length"]["min"] == 60 and s["length"]["max"] == 189
    assert s["speed_10hz"]["p50"] == pytest.approx(0.10, abs=0.01)
    assert s["speed_10hz"]["p95"] == pytest.approx(0.30, abs=0.01)


def test_missing_file(tmp_path):
    with pytest.raises(DataError, match="no such file"):
        data.load(tmp_path / "nope.npz")


def test_truncated_file(tmp_path):
    data.write_npz(tmp_path / "a.npz", tiny())
    raw = (tmp_path / "a.npz").read_bytes()
    (tmp_path / "t.npz").write_bytes(raw[: len(raw) // 2])
    with pytest.raises(DataError, match=r"t\.npz.*truncated"):
        data.load(tmp_path / "t.npz")


@pytest.mark.parametrize(
    ("mutate", "message"),
    [
        (lambda a: a.pop("offsets"), "missing field 'offsets'"),
        (lambda a: a.update(ee=a["ee"][:, :3]), r"field 'ee' has shape \(\d+, 3\), expected"),
        (lambda a: a.update(offsets=a["offsets"][:-1]), "field 'offsets' must rise"),
        (lambda a: a.update(target=a["target"][:2]), r"field 'target' has shape \(2, 3\)"),
        (lambda a: a.update(frequency_hz=np.array([20, 20])), "field 'frequency_hz'"),
    ],
)
def test_wrong_schema_names_the_field(tmp_path, mutate, message):
    arrays = tiny().arrays()
    mutate(arrays)
    np.savez(tmp_path / "bad.npz", **arrays)
    with pytest.raises(DataError, match=message) as exc:
        data.load(tmp_path / "bad.npz")
    assert "bad.npz" in str(exc.value)


def test_directory_checks_hashes(tmp_path):
    ts = tiny()
    sha = data.write_npz(tmp_path / "s.npz", ts)
    manifest = {
        "format": data.FORMAT_NAME,
        "format_version": data.FORMAT_VERSION,
        "complete": True,
        "shards": [{"file": "s.npz", "sha256": sha}],
    }
    import json

    (tmp_path / "manifest.json").write_text(json.dumps(manifest))
    assert len(data.load(tmp_path)) == len(ts)
    with zipfile.ZipFile(tmp_path / "s.npz", "a") as z:
        z.writestr("extra.txt", "x")
    with pytest.raises(DataError, match="sha256"):
        data.load(tmp_path)
    (tmp_path / "manifest.json").write_text('{"format": "other"}')
    with pytest.raises(DataError, match="field 'format'"):
        data.load(tmp_path)


def test_split_is_fixed_disjoint_and_complete():
    a = splits.split_indices(1000, seed=42)
    b = splits.split_indices(1000, seed=42)
    for k in a:
        np.testing.assert_array_equal(a[k], b[k])
    assert len(a["test"]) == 100 and len(a["val"]) == 45 and len(a["train"]) == 855
    allidx = np.concatenate(list(a.values()))
    assert np.array_equal(np.sort(allidx), np.arange(1000))
    c = splits.split_indices(1000, seed=1)
    assert not np.array_equal(a["test"], c["test"])


def test_subset_and_concatenate():
    ts = tiny(6)
    sub = ts.subset(np.array([4, 1]))
    np.testing.assert_array_equal(sub.positions(0), ts.positions(4))
    np.testing.assert_array_equal(sub.positions(1), ts.positions(1))
    both = data.concatenate([ts.subset(np.arange(3)), ts.subset(np.arange(3, 6))])
    np.testing.assert_array_equal(both.ee, ts.ee)
    np.testing.assert_array_equal(both.offsets, ts.offsets)
