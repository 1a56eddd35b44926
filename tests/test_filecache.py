"""The shared cache folder and the per-file-version memo."""
import hashlib
import os

from wzbench.filecache import cache_dir, file_sha256, per_file_version


def test_cache_dir_follows_the_environment(monkeypatch, tmp_path):
    monkeypatch.setenv("WZBENCH_CACHE", str(tmp_path))
    assert cache_dir() == tmp_path and cache_dir("onnx") == tmp_path / "onnx"
    monkeypatch.delenv("WZBENCH_CACHE")
    assert str(cache_dir("native")).endswith(os.path.join(".cache", "wzbench", "native"))


def test_a_file_is_read_once_per_version(tmp_path):
    calls = []

    @per_file_version
    def length(path):
        calls.append(path)
        return len(path.read_bytes())

    f = tmp_path / "w.bin"
    f.write_bytes(b"abc")
    assert length(f) == 3 and length(str(f)) == 3 and len(calls) == 1  # same file version: remembered
    f.write_bytes(b"abcdef")
    assert length(f) == 6 and len(calls) == 2  # a new version is read again
    assert file_sha256(f) == hashlib.sha256(b"abcdef").hexdigest()
