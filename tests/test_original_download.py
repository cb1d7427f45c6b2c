"""Where the original VIN files are found: the shipped test files (package data), the lookup order
of the training files, and their download (against a local HTTP server on 127.0.0.1): checked,
cached, atomic, and a clear error offline or on a wrong file."""

from __future__ import annotations

import functools
import hashlib
import http.server
import os
import re
import shutil
import socket
import tempfile
import threading
import tomllib
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

from vin_jax.data import original as od
from vin_jax.data import original_files as of
from vin_jax.data.datasets import FIELDS

NAME = "gridworld_8.mat"


def _sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


@functools.cache
def _small_train_bytes() -> bytes:
    """A small 8x8 training file in the original format: the first 30 shipped 8x8 test paths."""
    ts = od.load_test(8, data_dir=of.PACKAGE_DATA_DIR)
    n = np.asarray(ts.demo_length)[:30]
    paths = [np.asarray(ts.demo_path)[i, : n[i] + 1] for i in range(30)]
    folder = Path(tempfile.mkdtemp())
    try:
        return od.write_train(folder / NAME, np.asarray(ts.obstacles)[:30], paths).read_bytes()
    finally:
        shutil.rmtree(folder)


@pytest.fixture
def isolated(tmp_path, monkeypatch) -> Path:
    """No local copy anywhere: no $VIN_JAX_TAMAR_DATA, no shared folder, an empty cache
    ``tmp_path / "cache"`` ($VIN_JAX_DATA_DIR), no $VIN_JAX_DATA_URL; proxies bypassed for
    127.0.0.1. Returns the cache folder."""
    monkeypatch.delenv(of.ENV_VAR, raising=False)
    monkeypatch.delenv(of.URL_ENV_VAR, raising=False)
    monkeypatch.setattr(of, "SHARED_DATA_DIR", tmp_path / "no-shared-folder")
    monkeypatch.setenv(of.CACHE_ENV_VAR, str(tmp_path / "cache"))
    for var in ("no_proxy", "NO_PROXY"):
        monkeypatch.setenv(var, "127.0.0.1,localhost")
    return tmp_path / "cache"


class _Server:
    """A static file server on 127.0.0.1 (a free port) over ``folder``, in a thread; ``requests``
    lists the paths asked for."""

    def __init__(self, folder: Path):
        self.folder, self.requests = folder, []
        requests = self.requests

        class Handler(http.server.SimpleHTTPRequestHandler):
            def __init__(self, *args, **kwargs):
                super().__init__(*args, directory=str(folder), **kwargs)

            def do_GET(self):
                requests.append(self.path)
                super().do_GET()

            def log_message(self, *args):  # quiet
                pass

        self.httpd = http.server.ThreadingHTTPServer(("127.0.0.1", 0), Handler)
        self.url = f"http://127.0.0.1:{self.httpd.server_address[1]}/data"
        self.thread = threading.Thread(target=self.httpd.serve_forever, args=(0.05,), daemon=True)
        self.thread.start()

    def close(self) -> None:
        self.httpd.shutdown()
        self.httpd.server_close()
        self.thread.join(5)


@pytest.fixture
def server(tmp_path, isolated, monkeypatch) -> Iterator[_Server]:
    """The server, its ``data/`` holding the small training file as ``gridworld_8.mat``, whose
    size and sha256 are patched into ``of.FILES``."""
    data = tmp_path / "served" / "data"
    data.mkdir(parents=True)
    (data / NAME).write_bytes(_small_train_bytes())
    digest = hashlib.sha256(_small_train_bytes()).hexdigest()
    monkeypatch.setitem(of.FILES, NAME, of.FileSpec(len(_small_train_bytes()), digest))
    s = _Server(tmp_path / "served")
    try:
        yield s
    finally:
        s.close()


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _leftovers(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir()) if folder.is_dir() else []


# ---------------------------------------------------------------- the shipped test files


def test_shipped_test_files_and_license():
    names = sorted(p.name for p in of.PACKAGE_DATA_DIR.iterdir() if p.name != "__pycache__")
    assert names == sorted([*of.SHIPPED_FILES, "LICENSE-original-VIN.md", "README.md"])
    for name in of.SHIPPED_FILES:
        path = of.PACKAGE_DATA_DIR / name
        spec = of.FILES[name]
        assert (path.stat().st_size, _sha256(path)) == (spec.size, spec.sha256), name
    assert sum((of.PACKAGE_DATA_DIR / n).stat().st_size for n in of.SHIPPED_FILES) < 180_000
    license_text = (of.PACKAGE_DATA_DIR / "LICENSE-original-VIN.md").read_text()
    assert "Redistribution and use in source and binary forms" in license_text
    readme = (of.PACKAGE_DATA_DIR / "README.md").read_text()
    assert of.ORIGINAL_COMMIT in readme
    for name in of.SHIPPED_FILES:
        assert of.FILES[name].sha256 in readme, name


def test_the_package_data_covers_the_shipped_files():
    """pyproject's setuptools package-data globs take every file of the folder into the wheel."""
    repo = Path(od.__file__).resolve().parents[2]
    config = tomllib.loads((repo / "pyproject.toml").read_text())["tool"]["setuptools"]
    globs = config["package-data"]["vin_jax.data"]
    base = repo / "vin_jax" / "data"
    covered = {p for g in globs for p in base.glob(g)}
    assert covered == {p for p in of.PACKAGE_DATA_DIR.iterdir() if p.is_file()}


def test_test_files_are_always_found(isolated, monkeypatch):
    monkeypatch.setenv(of.ENV_VAR, str(isolated.parent / "elsewhere"))
    for n in (8, 16, 28):
        assert of.locate(n, "test", download=False) == of.PACKAGE_DATA_DIR / of.file_name(n, "test")
    assert od.load_test(8).num_instances == 1000


# ---------------------------------------------------------------- the lookup order


def test_training_file_lookup_order(tmp_path, isolated, monkeypatch):
    """$VIN_JAX_TAMAR_DATA, then the shared folder, then the cache; a data_dir alone."""
    env, shared = tmp_path / "env", tmp_path / "shared"
    monkeypatch.setattr(of, "SHARED_DATA_DIR", shared)
    monkeypatch.setenv(of.ENV_VAR, str(env))
    assert of.search_path("train") == [env, shared, isolated]
    assert of.search_path("test") == [env, of.PACKAGE_DATA_DIR, isolated]
    assert of.search_path("train", tmp_path / "x") == [tmp_path / "x"]
    # Nothing anywhere: file_path names where the download would go.
    assert of.file_path(8) == isolated / NAME
    for folder in (isolated, shared, env):  # each one found before those added earlier
        folder.mkdir()
        (folder / NAME).write_bytes(_small_train_bytes())
        assert of.file_path(8) == of.locate(8, download=False) == folder / NAME
    assert od.load_train(8).num_pairs == 30
    monkeypatch.delenv(of.ENV_VAR)
    assert of.file_path(8) == shared / NAME and of.resolve_data_dir() == shared
    with pytest.raises(FileNotFoundError, match=r"gridworld_8\.mat: not found in .*data_dir"):
        of.locate(8, data_dir=tmp_path / "x")


def test_defaults_cache_and_url(monkeypatch, tmp_path):
    monkeypatch.delenv(of.CACHE_ENV_VAR, raising=False)
    monkeypatch.delenv(of.URL_ENV_VAR, raising=False)
    monkeypatch.setenv("HOME", str(tmp_path))
    assert of.cache_dir() == tmp_path / ".cache" / "vin_jax" / "vin_original"
    assert (
        of.base_url()
        == of.DEFAULT_BASE_URL
        == (
            "https://raw.githubusercontent.com/avivt/VIN/fe11bb1ae8ad9bcb3a02e2cc5e21b9499ccf0db4/data"
        )
    )
    monkeypatch.setenv(of.URL_ENV_VAR, "http://mirror.example/vin/")
    assert of.base_url() == "http://mirror.example/vin"
    assert of.base_url("http://other/") == "http://other"  # the argument first
    monkeypatch.setenv(of.CACHE_ENV_VAR, str(tmp_path / "c"))
    assert of.cache_dir() == tmp_path / "c"
    assert set(of.FILES) == {
        "gridworld_8.mat", "gridworld_16.mat", "gridworld_28.mat", *of.SHIPPED_FILES
    }  # fmt: skip
    for name, spec in of.FILES.items():
        if (
            name == "gridworld_28.mat"
        ):  # bytes not seen by us: pinned by the upstream tree's blob id
            assert spec.sha256 is None and re.fullmatch("[0-9a-f]{40}", spec.git_blob)
        else:
            assert re.fullmatch("[0-9a-f]{64}", spec.sha256) and spec.size > 0


def test_git_blob_ids_are_those_of_the_original_repository_tree():
    """``git ls-tree`` of avivt/VIN@fe11bb1 lists these blob ids for the files we ship."""
    upstream = {
        "gridworld_8_test.mat": "31f3fe2cdc7871ec485af62d0d7d80c74e272109",
        "gridworld_16_test.mat": "e19d04af22ae9ccc0b1a662857590ac2fa732f25",
        "gridworld_28_test.mat": "04a2c54d5347f85b3c6efafcc68b669b3e34f6e9",
    }
    for name, blob in upstream.items():
        assert of.git_blob_id((of.PACKAGE_DATA_DIR / name).read_bytes()) == blob, name
    assert of.git_blob_id(b"") == "e69de29bb2d1d6434b8b29ae775ad8c2e48c5391"  # git's empty blob


def test_no_download_for_an_unpublished_file_or_when_off(isolated):
    with pytest.raises(
        FileNotFoundError, match=r"gridworld_12\.mat: not found .*no checksummed copy"
    ):
        od.load_train(12)
    with pytest.raises(FileNotFoundError, match=r"gridworld_8\.mat: not found .*downloads are off"):
        of.locate(8, download=False)
    with pytest.raises(ValueError, match="no published copy"):
        of.download_file("gridworld_12.mat")
    assert _leftovers(isolated) == []


def test_a_file_pinned_by_its_git_blob_id_is_checked_by_it(server, isolated, monkeypatch):
    """The 28x28 training file: no sha256 known, its bytes checked against the blob id."""
    monkeypatch.setenv(of.URL_ENV_VAR, server.url)
    name, payload = "gridworld_28.mat", b"the 28x28 training file, as published"
    (server.folder / "data" / name).write_bytes(payload)
    monkeypatch.setitem(of.FILES, name, of.FileSpec(None, None, of.git_blob_id(payload + b"!")))
    with pytest.raises(
        ValueError, match=r"gridworld_28\.mat: .* not the published file .*git blob"
    ):
        of.download_file(name)
    assert _leftovers(isolated) == []  # nothing kept
    monkeypatch.setitem(of.FILES, name, of.FileSpec(None, None, of.git_blob_id(payload)))
    path = of.download_file(name)
    assert path == isolated / name and path.read_bytes() == payload
    assert of.locate(28) == path  # found in the cache now, no second request
    assert server.requests.count(f"/data/{name}") == 2


# ---------------------------------------------------------------- downloads from 127.0.0.1


def test_download_then_the_cache(server, isolated, monkeypatch):
    monkeypatch.setenv(of.URL_ENV_VAR, server.url)
    ds = od.load_train(8)
    assert server.requests == [f"/data/{NAME}"]
    assert (isolated / NAME).read_bytes() == _small_train_bytes()
    assert _leftovers(isolated) == [NAME]  # no temporary left
    assert of.file_path(8) == isolated / NAME
    again = od.load_train(8)  # from the cache: no request
    assert server.requests == [f"/data/{NAME}"]
    for name in FIELDS:
        np.testing.assert_array_equal(getattr(ds, name), getattr(again, name), err_msg=name)
    assert ds.num_pairs == 30


def test_url_argument_and_download_file(server, isolated, tmp_path, monkeypatch):
    monkeypatch.setenv(of.URL_ENV_VAR, f"http://127.0.0.1:{_free_port()}")  # never asked
    assert od.load_train(8, url=server.url + "/").num_pairs == 30
    # A shipped file, with its real checksum, into another folder.
    shutil.copy(of.PACKAGE_DATA_DIR / "gridworld_8_test.mat", server.folder / "data")
    path = of.download_file("gridworld_8_test.mat", tmp_path / "other", url=server.url)
    assert _sha256(path) == of.FILES["gridworld_8_test.mat"].sha256
    assert server.requests == [f"/data/{NAME}", "/data/gridworld_8_test.mat"]


@pytest.mark.parametrize("change", ["flip", "longer", "shorter"])
def test_a_wrong_download_is_an_error_and_not_kept(server, isolated, monkeypatch, change):
    monkeypatch.setenv(of.URL_ENV_VAR, server.url)
    good = _small_train_bytes()
    bad = {
        "flip": good[:100] + bytes([good[100] ^ 1]) + good[101:],
        "longer": good + b"\0" * 70_000,
        "shorter": good[:-1],
    }[change]
    (server.folder / "data" / NAME).write_bytes(bad)
    want = hashlib.sha256(good).hexdigest()
    with pytest.raises(ValueError) as e:
        od.load_train(8)
    msg = str(e.value)
    assert NAME in msg and f"{server.url}/{NAME}" in msg and want in msg and "not kept" in msg
    assert "\n" not in msg
    if change != "longer":  # both digests (a too long file is cut off and says so)
        assert hashlib.sha256(bad).hexdigest() in msg
    else:
        assert f"over {len(good)} bytes" in msg
    assert _leftovers(isolated) == []  # neither the file nor a temporary
    (server.folder / "data" / NAME).write_bytes(good)  # the right file now: downloaded
    assert od.load_train(8).num_pairs == 30 and _leftovers(isolated) == [NAME]


def test_server_unreachable_is_a_clear_error(isolated, monkeypatch):
    url = f"http://127.0.0.1:{_free_port()}/data"
    monkeypatch.setenv(of.URL_ENV_VAR, url)
    with pytest.raises(FileNotFoundError) as e:
        od.load_train(8)
    msg = str(e.value)
    assert "\n" not in msg
    assert msg.startswith(f"{NAME}: not found in ")
    for part in (f"{url}/{NAME}", str(isolated), of.ENV_VAR, of.URL_ENV_VAR, "refused"):
        assert part in msg, part
    assert of.FILES[NAME].sha256 in msg
    assert _leftovers(isolated) == []


def test_missing_on_the_server_is_a_clear_error(server, isolated, monkeypatch):
    monkeypatch.setenv(of.URL_ENV_VAR, server.url + "/nowhere")
    with pytest.raises(FileNotFoundError, match=rf"{NAME}: .*HTTP 404.*{of.ENV_VAR}"):
        od.load_train(8)
    assert server.requests == [f"/data/nowhere/{NAME}"] and _leftovers(isolated) == []


def test_a_stale_temporary_is_cleaned_and_a_fresh_one_kept(server, isolated, monkeypatch):
    monkeypatch.setenv(of.URL_ENV_VAR, server.url)
    isolated.mkdir()
    stale, fresh = isolated / f".{NAME}.old.tmp", isolated / f".{NAME}.new.tmp"
    stale.write_bytes(b"x")
    fresh.write_bytes(b"x")
    os.utime(stale, (0, 0))  # killed long ago; ``fresh`` may be another process's download
    od.load_train(8)
    assert _leftovers(isolated) == sorted([fresh.name, NAME])


def test_a_missing_shipped_file_is_downloaded_into_the_cache(server, isolated, monkeypatch):
    """A shipped copy removed (e.g. a stripped install) is fetched once, with its real sha256."""
    monkeypatch.setattr(of, "PACKAGE_DATA_DIR", isolated.parent / "stripped")
    shipped = Path(od.__file__).parent / "vin_original" / "gridworld_8_test.mat"
    shutil.copy(shipped, server.folder / "data")
    assert od.load_test(8, url=server.url).num_instances == 1000
    assert of.file_path(8, "test") == isolated / "gridworld_8_test.mat"
    assert od.load_test(8).num_instances == 1000  # from the cache: one request
    assert server.requests == ["/data/gridworld_8_test.mat"]
