"""A run's root on a local disk or an object store (``s3://bucket/prefix``, any filesystem pyarrow.fs knows).

A URI root is worked in a local staging copy on each node (open episode files,
the SFT start as it trains, the MLflow sqlite file) and written through to the
store at the points where a run's state becomes durable: a sealed replay shard
(by the replay actor, ``Mirror``), the run record, the progress clocks, the
final policy and summary (by the driver, ``RunRoot.sync``). The learner's Ray
Train checkpoints go to the store directly (``RunRoot.train_storage``). A node
lost with its disk costs at most the episodes it had not sealed yet.

``RunRoot.check`` runs before any work: an unreachable endpoint, a missing
bucket, absent credentials or a store that refuses a write each fail within
seconds, naming the fix, and nothing has been written locally.

The S3 endpoint comes from ``AWS_ENDPOINT_URL_S3`` or ``AWS_ENDPOINT_URL`` (boto3's
own variables: MinIO, a local server), credentials from the usual chain
(environment, shared files, instance role): never from a file of the repo.
"""

from __future__ import annotations

import os
import shutil
import sqlite3
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

import pyarrow.fs as pafs

#: Where a URI root's local copy lives on every node (one folder per store path). Overridden by this variable.
STAGING_ENV = "RAPOLICY_STAGING"
#: Seconds an S3 request may take before the store counts as unreachable (the checks must answer in seconds).
CONNECT_TIMEOUT_S, REQUEST_TIMEOUT_S = 3.0, 10.0


class StorageError(ValueError):
    """A run root that cannot be used: the message names the problem and the fix."""


def is_uri(where) -> bool:
    return "://" in str(where) and not str(where).startswith("file://")


def s3_endpoint() -> str | None:
    return os.environ.get("AWS_ENDPOINT_URL_S3") or os.environ.get("AWS_ENDPOINT_URL") or None


def open_filesystem(uri: str, region: str | None = None) -> tuple[pafs.FileSystem, str]:
    """(filesystem, path inside it) for a URI; S3 with short timeouts, the environment's endpoint and region."""
    if uri.startswith("s3://"):
        path = uri[len("s3://"):].strip("/")
        fs = pafs.S3FileSystem(endpoint_override=s3_endpoint(), region=region or _env_region(),
                               connect_timeout=CONNECT_TIMEOUT_S, request_timeout=REQUEST_TIMEOUT_S,
                               retry_strategy=pafs.AwsStandardS3RetryStrategy(max_attempts=2))
        return fs, path
    try:
        return pafs.FileSystem.from_uri(uri)
    except (ValueError, OSError, NotImplementedError) as e:  # pyarrow's ArrowInvalid is a ValueError
        raise StorageError(f"{uri}: not a run root pyarrow.fs can open ({e}); use a local path or s3://BUCKET/PREFIX")


def _env_region() -> str | None:
    return os.environ.get("AWS_REGION") or os.environ.get("AWS_DEFAULT_REGION") or None


@dataclass
class Mirror:
    """One folder of a run root on the store (picklable: the replay actor on another node gets its own)."""

    fs: pafs.FileSystem
    path: str

    def put(self, local: Path) -> None:
        """Copy one local file into ``path`` (whole, then visible: an object store writes an object at close)."""
        dest = f"{self.path}/{Path(local).name}"
        try:
            pafs.copy_files(str(local), dest, source_filesystem=pafs.LocalFileSystem(), destination_filesystem=self.fs)
        except OSError as e:
            raise StorageError(f"could not write {dest} to the run root's store ({e}); the local copy {local} is kept"
                               ) from e

    def names(self, pattern_prefix: str = "") -> list[str]:
        """The file names directly under ``path`` (optionally those starting with ``pattern_prefix``)."""
        infos = self.fs.get_file_info(pafs.FileSelector(self.path, allow_not_found=True))
        return sorted(i.base_name for i in infos if i.type == pafs.FileType.File
                      and i.base_name.startswith(pattern_prefix))

    def pull_missing(self, local_dir: Path, pattern_prefix: str = "") -> int:
        """Download the files the local folder lacks (a fresh node's replay); returns how many."""
        local_dir.mkdir(parents=True, exist_ok=True)
        n = 0
        for name in self.names(pattern_prefix):
            if not (local_dir / name).exists():
                _download(self.fs, f"{self.path}/{name}", local_dir / name)
                n += 1
        return n


def _files(fs: pafs.FileSystem, path: str):
    """(path relative to ``path``, FileInfo) of every file under ``path`` on the store."""
    for info in fs.get_file_info(pafs.FileSelector(path, allow_not_found=True, recursive=True)):
        if info.type == pafs.FileType.File:
            yield info.path[len(path) + 1:], info


def _download(fs: pafs.FileSystem, src: str, dest: Path) -> None:
    dest.parent.mkdir(parents=True, exist_ok=True)
    tmp = dest.with_name(dest.name + ".part")
    with fs.open_input_stream(src) as f, open(tmp, "wb") as out:
        shutil.copyfileobj(f, out, 1 << 20)
    os.replace(tmp, dest)


@dataclass
class RunRoot:
    """A run's root: ``local`` is where this node works; ``fs``/``path`` the store (None for a local root)."""

    uri: str
    local: Path
    fs: pafs.FileSystem | None = None
    path: str = ""
    #: rel path -> (size, mtime_ns) of what this process last wrote to (or read from) the store.
    _synced: dict = field(default_factory=dict, repr=False)

    @classmethod
    def of(cls, where, staging: Path | None = None) -> "RunRoot":
        if not is_uri(where):
            local = Path(str(where).removeprefix("file://")).resolve()
            return cls(str(local), local)
        uri = str(where).rstrip("/")
        fs, path = open_filesystem(uri)
        base = staging or Path(os.environ.get(STAGING_ENV) or Path.home() / ".cache" / "rapolicy" / "staging")
        return cls(uri, (base / uri.split("://", 1)[0] / path).resolve(), fs, path)

    @property
    def remote(self) -> bool:
        return self.fs is not None

    def mirror(self, rel: str) -> Mirror | None:
        return Mirror(self.fs, f"{self.path}/{rel}") if self.remote else None

    def train_storage(self) -> tuple[str, pafs.FileSystem | None]:
        """Ray Train's ``RunConfig(storage_path, storage_filesystem)`` for the learner's checkpoints."""
        if not self.remote:
            return str(self.local / "ray_results"), None
        return f"{self.path}/ray_results", self.fs

    def check(self) -> None:
        """Reach the store, find its bucket, write and delete a probe: a clear error within seconds, or nothing."""
        if not self.remote:
            return
        bucket = self.path.split("/", 1)[0]
        if self.uri.startswith("s3://"):
            _check_credentials(self.uri)
            if not (_env_region() or s3_endpoint()):  # AWS itself: sign for the bucket's own region
                self.fs = open_filesystem(self.uri, _bucket_region(self.uri, bucket))[0]
        try:
            found = self.fs.get_file_info(bucket).type
        except OSError as e:
            raise StorageError(f"{self.uri}: the store does not answer ({_first_line(e)}); check the endpoint "
                               f"(AWS_ENDPOINT_URL is {s3_endpoint() or 'unset: AWS itself'}) and the network") from None
        if found == pafs.FileType.NotFound:
            raise StorageError(f"{self.uri}: bucket {bucket!r} does not exist; create it or name another") from None
        probe = f"{self.path}/.rapolicy-probe"
        try:
            with self.fs.open_output_stream(probe) as out:
                out.write(b"rapolicy")
            self.fs.delete_file(probe)
        except OSError as e:
            raise StorageError(f"{self.uri}: the store refuses a write ({_first_line(e)}); check the credentials' "
                               "permissions on the bucket") from None

    def has_files(self, rel: str, suffix: str) -> bool:
        """Whether the store holds any ``*suffix`` file under ``rel`` (a run's sealed replay, say)."""
        if not self.remote:
            return any((self.local / rel).glob(f"**/*{suffix}"))
        sel = pafs.FileSelector(f"{self.path}/{rel}", allow_not_found=True, recursive=True)
        return any(i.path.endswith(suffix) for i in self.fs.get_file_info(sel))

    def sync(self, skip: tuple[str, ...] = ("replay", "ray_results")) -> int:
        """Write what changed in the local copy since the last sync to the store; returns how many files.

        ``skip``: folders others write (the replay actor its shards, Ray Train its checkpoints). An sqlite file
        is copied through sqlite's backup (a consistent snapshot while MLflow may be writing)."""
        if not self.remote:
            return 0
        n = 0
        for f in sorted(p for p in self.local.rglob("*") if p.is_file()):
            rel = f.relative_to(self.local).as_posix()
            if rel.split("/", 1)[0] in skip or f.name.endswith((".tmp", ".part")):
                continue
            st = f.stat()
            if self._synced.get(rel) == (st.st_size, st.st_mtime_ns):
                continue
            self._put(f, rel)
            self._synced[rel] = (st.st_size, st.st_mtime_ns)
            n += 1
        return n

    def _put(self, f: Path, rel: str) -> None:
        parent = f"{self.path}/{rel}".rsplit("/", 1)[0]
        if f.suffix != ".db":
            Mirror(self.fs, parent).put(f)
            return
        with tempfile.TemporaryDirectory() as d:
            snap = Path(d) / f.name
            with sqlite3.connect(f) as src, sqlite3.connect(snap) as dst:
                src.backup(dst)
            Mirror(self.fs, parent).put(snap)

    def ensure_local(self, path) -> Path:
        """``path`` of this run (a checkpoint folder), fetched from the store first when this node lacks it."""
        path = Path(path)
        if not self.remote or path.exists():
            return path
        try:
            rel = path.resolve().relative_to(self.local).as_posix()
        except ValueError:
            return path  # not the run's: the caller's error names it
        for sub, info in _files(self.fs, f"{self.path}/{rel}"):
            _download(self.fs, info.path, path / sub)
        return path

    def pull(self, skip: tuple[str, ...] = ("ray_results",)) -> int:
        """Copy the store's run into the local copy (a fresh node resuming); returns how many files."""
        if not self.remote:
            return 0
        n = 0
        for rel, info in _files(self.fs, self.path):
            if rel.split("/", 1)[0] in skip:
                continue
            dest = self.local / rel
            if not dest.exists() or dest.stat().st_size != info.size:
                _download(self.fs, info.path, dest)
                n += 1
            st = dest.stat()
            self._synced[rel] = (st.st_size, st.st_mtime_ns)
        return n


def fetch_tree(uri: str, dest: Path) -> Path:
    """Copy the folder at ``uri`` (a checkpoint on a store) to ``dest``, whole or not at all; returns ``dest``."""
    fs, path = open_filesystem(uri)
    try:
        files = list(_files(fs, path))
    except OSError as e:
        raise StorageError(f"{uri}: the store does not answer ({_first_line(e)})") from None
    if not files:
        raise StorageError(f"{uri}: no files there; give the folder a run saved its policy in (RUN/sft/policy)")
    part = dest.with_name(dest.name + ".part")
    shutil.rmtree(part, ignore_errors=True)
    for rel, info in files:
        _download(fs, info.path, part / rel)
    shutil.rmtree(dest, ignore_errors=True)
    os.replace(part, dest)
    return dest


def _bucket_region(uri: str, bucket: str) -> str:
    try:
        return pafs.resolve_s3_region(bucket)
    except OSError as e:
        raise StorageError(f"{uri}: cannot find bucket {bucket!r}'s region ({_first_line(e)}); check that it exists "
                           "and the network, or set AWS_REGION") from None


def _check_credentials(uri: str) -> None:
    """boto3's credential chain (environment, shared files, instance role) finds some, or a clear error."""
    import boto3

    if boto3.Session().get_credentials() is None:
        raise StorageError(f"{uri}: no AWS credentials found; set AWS_ACCESS_KEY_ID and AWS_SECRET_ACCESS_KEY, "
                           "AWS_PROFILE, or run on a node with an instance role (never in a file of the repo)")


def _first_line(e: BaseException) -> str:
    return str(e).splitlines()[0][:300]
