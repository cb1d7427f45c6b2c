"""Where the original VIN grid-world files are, and fetching them (avivt/VIN ``data/*.mat``).

:func:`locate` finds ``gridworld_{n}[_test].mat`` (all from avivt/VIN ``data/`` at commit
:data:`ORIGINAL_COMMIT`):

- the three test files ship with the package (``vin_jax/data/vin_original/``, with the original
  license), so they are always found;
- a training file is looked for in ``$VIN_JAX_TAMAR_DATA``, then the shared data folder
  ``<repo root>/../shared/data/vin_tamar``, then the user cache ``$VIN_JAX_DATA_DIR`` (default
  ``~/.cache/vin_jax/vin_original``); found nowhere, it is downloaded once into the cache from
  ``$VIN_JAX_DATA_URL`` (default: the original repository's raw URLs), checked against the size
  and sha256 in :data:`FILES`, and written atomically;
- an explicit ``data_dir`` argument is the only folder looked in (no download).

Reading them is :mod:`vin_jax.data.original`.
"""

from __future__ import annotations

import hashlib
import http.client
import os
import urllib.error
import urllib.request
from pathlib import Path
from typing import NamedTuple

from vin_jax.core import checks
from vin_jax.integrity import atomic_open, remove_stale_temporaries

ENV_VAR: str = "VIN_JAX_TAMAR_DATA"  # a folder of the files, looked in first
CACHE_ENV_VAR: str = "VIN_JAX_DATA_DIR"  # the download cache
URL_ENV_VAR: str = "VIN_JAX_DATA_URL"  # the base URL of the downloads
SHARED_DATA_DIR: Path = Path(__file__).resolve().parents[2].parent / "shared" / "data" / "vin_tamar"
DEFAULT_DATA_DIR: Path = SHARED_DATA_DIR  # its former name
PACKAGE_DATA_DIR: Path = Path(__file__).resolve().parent / "vin_original"
DEFAULT_CACHE_DIR: str = "~/.cache/vin_jax/vin_original"
ORIGINAL_REPOSITORY: str = "avivt/VIN"
ORIGINAL_COMMIT: str = "fe11bb1ae8ad9bcb3a02e2cc5e21b9499ccf0db4"
DEFAULT_BASE_URL: str = (
    f"https://raw.githubusercontent.com/{ORIGINAL_REPOSITORY}/{ORIGINAL_COMMIT}/data"
)
DOWNLOAD_TIMEOUT_S: float = 60.0


class FileSpec(NamedTuple):
    """The published copy of one file: its size in bytes and sha256 (hex), or, for a file whose
    bytes we have not seen, only its git blob id at :data:`ORIGINAL_COMMIT` (the SHA-1 of
    ``b"blob <size>\\0" + bytes``, which pins the bytes as well)."""

    size: int | None
    sha256: str | None
    git_blob: str | None = None


MAX_BLOB_BYTES: int = 256 << 20  # a file checked by its git blob id is read into memory


FILES: dict[str, FileSpec] = {
    "gridworld_8.mat": FileSpec(
        405779, "6736edfa439dd8b0b407bda6989569174df1f0763055edd7dbfafa470fd15019"
    ),
    "gridworld_16.mat": FileSpec(
        2188597, "a87a7f334aa96f90ccae94c8f2b638cc8c91971739d5b27a40505c9e5df2fb06"
    ),
    "gridworld_8_test.mat": FileSpec(
        13097, "bba694c00d7ae57c8402c2218b96498df2882c61ce1e71a2917dc4aaffb22160"
    ),
    "gridworld_16_test.mat": FileSpec(
        43073, "f7ca49bdce3dbdaf8cae9e316bb8822fdbd273ad34b8f64eb63039c6ddadc074"
    ),
    "gridworld_28_test.mat": FileSpec(
        117515, "19bfde1204ce8651ebad0a4b39e871ad1707adf597a4c599c31bc78db68c5643"
    ),
    # Its bytes were not available to us: checked by the blob id of avivt/VIN@fe11bb1's tree.
    "gridworld_28.mat": FileSpec(None, None, "5bc9e6bd80b4b0c3bac84afadb3e2e142210b0b0"),
}
SHIPPED_FILES: tuple[str, ...] = (
    "gridworld_8_test.mat",
    "gridworld_16_test.mat",
    "gridworld_28_test.mat",
)


def resolve_data_dir(data_dir: str | os.PathLike | None = None) -> Path:
    """The first folder looked in: ``data_dir``, else ``$VIN_JAX_TAMAR_DATA``, else the shared one.

    The shared data folder is :data:`SHARED_DATA_DIR`; see :func:`search_path` for all the folders.

    Args:
      data_dir: a folder; None: the environment variable's, or the shared folder.

    Returns:
      The :class:`pathlib.Path` of the folder (it need not exist).
    """
    if data_dir is not None:
        return Path(data_dir)
    env = os.environ.get(ENV_VAR)
    return Path(env) if env else SHARED_DATA_DIR


def cache_dir() -> Path:
    """The download cache: ``$VIN_JAX_DATA_DIR``, else ``~/.cache/vin_jax/vin_original``.

    Returns:
      The :class:`pathlib.Path` of the folder, ``~`` expanded (it need not exist).
    """
    return Path(os.environ.get(CACHE_ENV_VAR) or DEFAULT_CACHE_DIR).expanduser()


def base_url(url: str | None = None) -> str:
    """The folder URL the files are downloaded from.

    Args:
      url: the URL; None (or empty): ``$VIN_JAX_DATA_URL``, else :data:`DEFAULT_BASE_URL`.

    Returns:
      str, the URL without a trailing slash.
    """
    return (url or os.environ.get(URL_ENV_VAR) or DEFAULT_BASE_URL).rstrip("/")


def file_name(size: int, split: str = "train") -> str:
    """``gridworld_{size}.mat`` (split "train") or ``gridworld_{size}_test.mat`` (split "test").

    Args:
      size: int >= 3, the grid size ``n``.
      split: ``"train"`` or ``"test"``.

    Returns:
      str, the file's name.
    """
    if split not in ("train", "test"):
        raise ValueError(f"split: expected 'train' or 'test', got {split!r}")
    suffix = "" if split == "train" else "_test"
    return f"gridworld_{_check_size(size)}{suffix}.mat"


def search_path(split: str = "train", data_dir: str | os.PathLike | None = None) -> list[Path]:
    """The folders looked in, in order.

    ``[data_dir]`` alone if given; else ``$VIN_JAX_TAMAR_DATA`` (if set), then the package data
    (split "test") or the shared folder ("train"), then the cache.

    Args:
      split: ``"train"`` or ``"test"``.
      data_dir: the only folder to look in; None: the default folders above.

    Returns:
      list of :class:`pathlib.Path`, the folders in search order.
    """
    if split not in ("train", "test"):
        raise ValueError(f"split: expected 'train' or 'test', got {split!r}")
    if data_dir is not None:
        return [Path(data_dir)]
    env = os.environ.get(ENV_VAR)
    folders = [Path(env)] if env else []
    return [*folders, PACKAGE_DATA_DIR if split == "test" else SHARED_DATA_DIR, cache_dir()]


def file_path(size: int, split: str = "train", data_dir: str | os.PathLike | None = None) -> Path:
    """Where ``gridworld_{size}[_test].mat`` is; never downloads.

    The first folder of :func:`search_path` holding it, else where :func:`locate` would put it
    (``data_dir``, or the cache).

    Args:
      size: int >= 3, the grid size.
      split: ``"train"`` or ``"test"``.
      data_dir: the only folder to look in; None: the default folders.

    Returns:
      The :class:`pathlib.Path` of the file (it need not exist).
    """
    name, folders = file_name(size, split), search_path(split, data_dir)
    for folder in folders:
        if (folder / name).is_file():
            return folder / name
    return (folders[0] if data_dir is not None else cache_dir()) / name


def locate(
    size: int,
    split: str = "train",
    data_dir: str | os.PathLike | None = None,
    *,
    url: str | None = None,
    download: bool = True,
) -> Path:
    """The path of ``gridworld_{size}[_test].mat``, downloaded into the cache if need be.

    :func:`file_path` if the file is there, else (no ``data_dir``, ``download`` True, a file of
    :data:`FILES`) :func:`download_file` it into the cache. Raises FileNotFoundError, in one line,
    naming the folders looked in and what to do.

    Args:
      size: int >= 3, the grid size.
      split: ``"train"`` or ``"test"``.
      data_dir: the only folder to look in (no download); None: the default folders.
      url: the base URL of a download; None: :func:`base_url`'s default.
      download: allow the download; False raises instead.

    Returns:
      The :class:`pathlib.Path` of an existing file.
    """
    path = file_path(size, split, data_dir)
    if path.is_file():
        return path
    name, folders = path.name, search_path(split, data_dir)
    looked = ", ".join(str(f) for f in folders)
    if data_dir is None and download and name in FILES:
        return download_file(name, url=url, looked=looked)
    if data_dir is not None:
        raise FileNotFoundError(
            f"{name}: not found in {looked} (data_dir was given, so nothing else is tried): put "
            "the file there, or leave data_dir out to search the default folders and download."
        )
    why = "downloads are off" if name in FILES else f"{ORIGINAL_REPOSITORY} has no checksummed copy"
    raise FileNotFoundError(
        f"{name}: not found in {looked} ({why}). Put the file (the original VIN data, "
        f"{ORIGINAL_REPOSITORY} data/) in one of these folders, or set {ENV_VAR} to a folder "
        "holding it."
    )


def git_blob_id(data: bytes) -> str:
    """The git blob id (SHA-1 hex) of ``data``, as ``git hash-object`` computes it.

    Args:
      data: the file's bytes.

    Returns:
      str, 40 hex digits.
    """
    return hashlib.sha1(b"blob %d\0" % len(data) + data).hexdigest()


def _checksum(spec: FileSpec) -> str:
    return f"sha256 {spec.sha256}" if spec.sha256 else f"git blob {spec.git_blob}"


def download_file(
    name: str,
    folder: str | os.PathLike | None = None,
    *,
    url: str | None = None,
    timeout: float = DOWNLOAD_TIMEOUT_S,
    looked: str | None = None,
) -> Path:
    """Download ``name`` (a key of :data:`FILES`) from :func:`base_url` into ``folder``.

    The bytes must match the size and sha256 in :data:`FILES`, or its git blob id (else ValueError,
    and nothing is kept); the file is written atomically. A failed download raises
    FileNotFoundError saying what to do.

    Args:
      name: the file's name, a key of :data:`FILES` (else ValueError).
      folder: where to write it; None: :func:`cache_dir`.
      url: the base URL; None: :func:`base_url`'s default.
      timeout: seconds, the connection's timeout.
      looked: the folders already searched, for the error message; None: not mentioned.

    Returns:
      The :class:`pathlib.Path` of the file written.
    """
    spec = FILES.get(name)
    if spec is None:
        raise ValueError(f"{name}: no published copy is known; expected one of {sorted(FILES)}")
    folder = Path(folder) if folder is not None else cache_dir()
    source, target = f"{base_url(url)}/{name}", folder / name
    limit = spec.size if spec.size is not None else MAX_BLOB_BYTES
    h, count, data = hashlib.sha256(), 0, []
    try:
        folder.mkdir(parents=True, exist_ok=True)
        remove_stale_temporaries(target)
        with (
            atomic_open(target, "wb") as out,
            urllib.request.urlopen(source, timeout=timeout) as response,
        ):
            while count <= limit and (chunk := response.read(1 << 16)):
                count += len(chunk)
                h.update(chunk)
                out.write(chunk)
                if spec.git_blob is not None:
                    data.append(chunk)
            if spec.git_blob is not None:
                blob = git_blob_id(b"".join(data)) if count <= limit else "not computed"
                if blob != spec.git_blob:
                    raise ValueError(
                        f"{name}: the download from {source} is not the published file ({count} "
                        f"bytes, git blob {blob}; expected git blob {spec.git_blob} of "
                        f"{ORIGINAL_REPOSITORY}@{ORIGINAL_COMMIT[:7]}); it was not kept. Check "
                        f"{URL_ENV_VAR}, or put the right file in {folder}."
                    )
            elif count != spec.size or h.hexdigest() != spec.sha256:
                got = (
                    f"{count} bytes, sha256 {h.hexdigest()}"
                    if count <= spec.size
                    else f"over {spec.size} bytes; its first {count}: sha256 {h.hexdigest()}"
                )
                raise ValueError(
                    f"{name}: the download from {source} is not the published file ({got}; "
                    f"expected {spec.size} bytes, sha256 {spec.sha256}); it was not kept. "
                    f"Check {URL_ENV_VAR}, or put the right file in {folder}."
                )
    except (OSError, http.client.HTTPException) as e:  # URLError and HTTPError are OSErrors
        if isinstance(e, urllib.error.HTTPError):
            reason = f"HTTP {e.code} {e.reason}"
        else:
            reason = str(getattr(e, "reason", "") or e) or type(e).__name__
        where = f"not found in {looked}, and " if looked else ""
        raise FileNotFoundError(
            f"{name}: {where}downloading {source} into {folder} failed ({reason}). Offline? Set "
            f"{ENV_VAR} to a folder holding {name}, or put it in {folder} ({_checksum(spec)}); "
            f"{URL_ENV_VAR} sets another download URL."
        ) from e
    return target


def _check_size(size) -> int:
    checks.check_int(size, "size", 3)
    return size
