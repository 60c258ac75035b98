"""Pytree checkpoints: msgpack (``flax.serialization``), never pickle, always atomic.

A checkpoint stores the leaves of a pytree by position together with their ``keystr`` paths
(for humans and for a structure check on load) and a free-form ``extra`` dict of plain values
and numpy arrays (chunk counters, metrics so far). Restoring needs a *template* of the same
structure, e.g. ``jax.eval_shape(init, ...)``: the pytree definition (dataclasses, optax
states) is code, not data, which is exactly why no pickle is needed.

Writes go to a temporary file ``.NAME.tmpPID`` in the same directory, are flushed and
fsync'ed, then ``os.replace``'d over the target (and the directory fsync'ed, so the rename
survives a power cut): a process killed at any instant (SIGKILL included) leaves either the
previous file or the new one, never a torn file, plus at most a stale temporary file, which
:func:`remove_stale_tmp` deletes. A file that is torn anyway (a full disk, a copy cut short)
fails to load with a :class:`CheckpointError` naming it, never a bare msgpack error. Every
file carries the CRC-32 of its payload (format 2), checked on every read: a file damaged in a
way that still parses (a flipped bit in a metric, a counter or a weight) is refused the same
way. Format-1 files (no checksum) are still read.

The run directory's file operations go through :func:`atomic_write_bytes`,
:func:`replace_file` and :func:`remove_file`, so a fault-injection test can stop the process
at each of them (``tests/test_crash_safety.py``).
"""

from __future__ import annotations

import os
import re
import zlib
from pathlib import Path
from typing import Any

import jax
import numpy as np
from flax import serialization

from homing_jax.errors import UserError

FORMAT_VERSION = 2  # 2: the payload travels with its CRC-32; 1 (no checksum) is still read
_TMP = re.compile(r"^\..+\.tmp(\d+)$")  # the temporary files of atomic_write_bytes


class CheckpointError(UserError):
    """A checkpoint file that cannot be read: truncated, corrupt or not a checkpoint.

    Attributes:
        path: the file.
        reason: what is wrong with it.
    """

    def __init__(self, path: str | os.PathLike, reason: str):
        self.path, self.reason = Path(path), reason
        super().__init__(f"{self.path}: {reason}")


def _is_key_array(x: Any) -> bool:
    dtype = getattr(x, "dtype", None)
    return dtype is not None and jax.dtypes.issubdtype(dtype, jax.dtypes.prng_key)


def _to_host(x: Any) -> np.ndarray:
    # Typed PRNG keys have no numpy dtype: store their raw uint32 words instead.
    if _is_key_array(x):
        x = jax.random.key_data(x)
    return np.asarray(jax.device_get(x))


def atomic_write_bytes(path: str | os.PathLike, data: bytes) -> Path:
    """Write ``data`` to ``path`` atomically (tmp file + fsync + ``os.replace``).

    Args:
        path: destination; its directory is created when missing.
        data: the bytes to write.

    Returns:
        The destination path.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp{os.getpid()}")
    try:
        with open(tmp, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except OSError as e:  # a full disk, a directory in the way: no temp file stays
        tmp.unlink(missing_ok=True)
        if e.filename is None:  # a failed write() names no file: name the one being written
            raise OSError(e.errno, e.strerror or str(e), str(path)) from e
        raise
    except BaseException:  # Ctrl-C, SIGTERM's second signal: no temp file stays
        tmp.unlink(missing_ok=True)
        raise
    _fsync_dir(path.parent)
    return path


def savefig_atomic(fig: Any, path: str | os.PathLike, **kw: Any) -> Path:
    """``fig.savefig`` into memory, then :func:`atomic_write_bytes` (format from the suffix)."""
    import io

    buf = io.BytesIO()
    fig.savefig(buf, format=Path(path).suffix.lstrip(".") or "png", **kw)
    return atomic_write_bytes(path, buf.getvalue())


def savez_atomic(path: str | os.PathLike, **arrays: Any) -> Path:
    """``np.savez`` into memory, then :func:`atomic_write_bytes`."""
    import io

    buf = io.BytesIO()
    np.savez(buf, **arrays)
    return atomic_write_bytes(path, buf.getvalue())


def _fsync_dir(directory: Path) -> None:
    # A rename is durable only once its directory is synced; some platforms and file systems
    # cannot open or sync a directory, where this is skipped (the rename is still atomic).
    try:
        fd = os.open(directory, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def replace_file(src: str | os.PathLike, dst: str | os.PathLike) -> None:
    """Rename ``src`` over ``dst`` atomically (``os.replace``) and sync the directory."""
    os.replace(src, dst)
    _fsync_dir(Path(dst).parent)


def remove_file(path: str | os.PathLike) -> None:
    """Delete ``path`` if it exists."""
    Path(path).unlink(missing_ok=True)


def _pid_alive(pid: int) -> bool:
    if pid == os.getpid():
        return False  # ours from an earlier process of the same pid: that one is gone
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except OSError:  # exists, owned by someone else
        return True
    return True


def remove_stale_tmp(root: str | os.PathLike) -> list[Path]:
    """Delete the temporary files that killed writers left under ``root``.

    Only files whose writer's pid is no live process on this machine are removed: one
    launcher writes a run directory at a time, so a live pid is another process that reused
    the number, and keeping its file is harmless, while deleting a live writer's file would
    make its ``os.replace`` fail.

    Returns:
        The removed paths.
    """
    removed = []
    for path in Path(root).rglob(".*.tmp*"):
        m = _TMP.match(path.name)
        if m and path.is_file() and not _pid_alive(int(m.group(1))):
            remove_file(path)
            removed.append(path)
    return removed


def file_record(path: Path, data: bytes, root: Path) -> dict[str, Any]:
    """What a commit record keeps of a file it depends on: its name (relative to ``root``),
    size and CRC-32 (cheap next to the write; it catches torn and damaged files, which is all
    that is asked of it: nobody forges a checkpoint)."""
    return {
        "file": path.relative_to(root).as_posix(),
        "bytes": len(data),
        "crc32": zlib.crc32(data),
    }


def check_record(root: Path, record: dict[str, Any], data: bytes | None = None) -> str | None:
    """Why the file of ``record`` is not the one recorded (None when it is).

    Args:
        root: the directory the record's name is relative to.
        record: a :func:`file_record`.
        data: the file's bytes when already read (then the CRC is checked too; else only the
            size, which costs no read of a file of GBs).
    """
    path = root / record["file"]
    if not path.is_file():
        return "missing"
    size = len(data) if data is not None else path.stat().st_size
    if size != record["bytes"]:
        return f"truncated or overwritten ({size} bytes, {record['bytes']} recorded)"
    if data is not None and zlib.crc32(data) != record["crc32"]:
        return "corrupt (checksum differs from the recorded one)"
    return None


def tree_to_bytes(tree: Any, extra: dict[str, Any] | None = None) -> bytes:
    """Serialise a pytree (plus ``extra``) to msgpack bytes.

    The payload (leaves, paths, ``extra``) is stored as one msgpack ``bin`` next to its
    CRC-32, so that a damaged file that still parses (one flipped bit in a metric, a counter
    or a weight) is refused on read instead of being taken for data.
    """
    leaves_with_paths, _ = jax.tree_util.tree_flatten_with_path(tree)
    payload = {
        "paths": [jax.tree_util.keystr(p) for p, _ in leaves_with_paths],
        "leaves": {str(i): _to_host(x) for i, (_, x) in enumerate(leaves_with_paths)},
        "extra": extra or {},
    }
    body = serialization.msgpack_serialize(payload)
    return serialization.msgpack_serialize(
        {"format": FORMAT_VERSION, "crc32": zlib.crc32(body), "body": body}
    )


def tree_from_bytes(template: Any, data: bytes) -> tuple[Any, dict[str, Any]]:
    """Inverse of :func:`tree_to_bytes`.

    Args:
        template: a pytree of the stored structure (arrays or ``ShapeDtypeStruct`` leaves).
        data: bytes written by :func:`tree_to_bytes`.

    Returns:
        ``(tree, extra)`` with numpy leaves (typed PRNG keys re-wrapped as keys).

    Raises:
        ValueError: the stored structure differs from the template's.
    """
    payload = _unpack(data)
    t_leaves, treedef = jax.tree_util.tree_flatten_with_path(template)
    paths = [jax.tree_util.keystr(p) for p, _ in t_leaves]
    if list(payload["paths"]) != paths:
        raise ValueError("checkpoint structure does not match the template (code changed?)")
    leaves = []
    for i, (_, t) in enumerate(t_leaves):
        x = np.asarray(payload["leaves"][str(i)])
        want = tuple(getattr(t, "shape", x.shape))
        if _is_key_array(t):
            # Default implementation: the trainers here create keys with jax.random.key.
            x = jax.random.wrap_key_data(x)
        elif x.shape != want:
            raise ValueError(f"checkpoint leaf {paths[i]} has shape {x.shape}, expected {want}")
        leaves.append(x)
    tree = jax.tree_util.tree_unflatten(treedef, leaves)
    return tree, dict(payload.get("extra", {}))


class _Corrupt(Exception):
    pass


def _unpack(data: bytes) -> dict[str, Any]:
    # msgpack reports a torn file as "Unpack failed: incomplete input" (a ValueError) and
    # garbage as one of several exception types; the callers add the file's name.
    try:
        payload = serialization.msgpack_restore(data)
        if isinstance(payload, dict) and "body" in payload:  # format 2: checksummed payload
            body, crc = payload["body"], payload.get("crc32")
            if not isinstance(body, bytes) or zlib.crc32(body) != crc:
                raise _Corrupt
            payload = serialization.msgpack_restore(body)
    except _Corrupt:
        raise ValueError("corrupt (its payload's checksum differs from the stored one)") from None
    except Exception as e:
        raise ValueError(f"truncated or corrupt ({e})") from None
    if not isinstance(payload, dict) or "leaves" not in payload or "extra" not in payload:
        raise ValueError("not a checkpoint (no leaves/extra)")
    return payload


def save_tree(path: str | os.PathLike, tree: Any, extra: dict[str, Any] | None = None) -> Path:
    """Atomically write ``tree`` (and ``extra``) as a msgpack checkpoint at ``path``."""
    return atomic_write_bytes(path, tree_to_bytes(tree, extra))


def read_bytes(path: str | os.PathLike) -> bytes:
    """The bytes of checkpoint ``path``.

    Raises:
        CheckpointError: it is missing or unreadable.
    """
    try:
        return Path(path).read_bytes()
    except OSError as e:
        raise CheckpointError(path, f"cannot be read ({e.strerror or e})") from None


def load_tree(
    path: str | os.PathLike, template: Any, data: bytes | None = None
) -> tuple[Any, dict[str, Any]]:
    """Read a checkpoint written by :func:`save_tree`; see :func:`tree_from_bytes`.

    Args:
        path: the file.
        template: a pytree of the stored structure.
        data: the file's bytes when already read.

    Raises:
        CheckpointError: the file is missing, truncated, corrupt or of another structure.
    """
    try:
        return tree_from_bytes(template, read_bytes(path) if data is None else data)
    except CheckpointError:
        raise
    except ValueError as e:
        raise CheckpointError(path, str(e)) from None


def load_extra(path: str | os.PathLike, data: bytes | None = None) -> dict[str, Any]:
    """Only the ``extra`` dict of a checkpoint (no template needed).

    Raises:
        CheckpointError: the file is missing, truncated or corrupt.
    """
    try:
        return dict(_unpack(read_bytes(path) if data is None else data)["extra"])
    except CheckpointError:
        raise
    except ValueError as e:
        raise CheckpointError(path, str(e)) from None
