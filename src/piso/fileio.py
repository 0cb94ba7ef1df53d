"""Files that never clobber what a user made and never leave half-written state.

* :func:`write_files` writes atomically and, without ``force``, by exclusive create
  (a second writer of the same path fails cleanly); several files are written all
  or none: a run killed between two of them is completed by the next write there.
* Temporary files are named ``.NAME.PID-TOKEN.piso-tmp`` beside their target and
  hold an ``flock`` while alive; the next write of that target removes any left by
  a killed run (:func:`clean_stale`).
* :func:`lock` is an advisory lock for long-running writers (``flock`` on an
  ``O_CREAT`` file: a killed run never leaves a stale lock).
* :func:`check_fits` and :func:`verify_gzip` tell a truncated or corrupt file from
  a good one before it is trusted.
"""

import contextlib
import errno
import fcntl
import gzip
import json
import math
import os
import secrets
import time
import zlib
from pathlib import Path

import astropy.units as u
import numpy as np

from .errors import PisoError

__all__ = ["check_fits", "check_targets", "clean_stale", "lock", "read_json", "to_plain",
           "verify_gzip", "write_files"]

TMP_SUFFIX = ".piso-tmp"
NEW_SUFFIX = ".piso-new"
TXN_SUFFIX = ".piso-txn"


# ------------------------------------------------------------------ temporary files


def _try_lock(fd):
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        return True
    except OSError as exc:
        if exc.errno in (errno.EWOULDBLOCK, errno.EAGAIN, errno.EACCES):
            return False
        raise


def _owner_gone(path):
    """Whether nobody holds ``path``'s lock (its writer finished or was killed)."""
    try:
        fd = os.open(path, os.O_RDONLY)
    except FileNotFoundError:
        return False
    try:
        return _try_lock(fd)
    finally:
        os.close(fd)


def _recover(txn):
    """Finish the multi-file write recorded in ``txn`` by a killed run.

    The record is written only once every temporary file is complete, so the write
    is rolled forward: each file still waiting is put in place (without ``force``,
    only where no other file has appeared meanwhile).
    """
    try:
        doc = json.loads(Path(txn).read_text())
        pairs, force = doc["files"], bool(doc.get("force"))
    except (OSError, ValueError, KeyError, TypeError):
        pairs, force = [], False  # killed while writing the record: nothing was moved yet
    for p, t in pairs:
        path, tmp = Path(p), Path(t)
        if not tmp.exists():
            continue
        if force:
            os.replace(tmp, path)
        elif not path.exists():
            with contextlib.suppress(OSError):
                os.link(tmp, path)
        tmp.unlink(missing_ok=True)
    Path(txn).unlink(missing_ok=True)


def clean_stale(path):
    """Remove what killed runs left in the folder of target ``path``.

    Only piso's own files count: unfinished multi-file writes (``.NAME.piso-txn``,
    undone or completed) and temporary files (``*.piso-tmp``) whose writer is gone
    (their lock is free). Returns the number of leftovers removed.
    """
    path = Path(path)
    folder = path.parent if path.parent != Path("") else Path(".")
    if not folder.is_dir():
        return 0
    n = 0
    for txn in folder.glob(f".*{TXN_SUFFIX}"):
        if _owner_gone(txn):
            _recover(txn)
            n += 1
    for tmp in folder.glob(f".*{TMP_SUFFIX}"):
        if _owner_gone(tmp):
            tmp.unlink(missing_ok=True)
            n += 1
    for new in folder.glob(f".*{NEW_SUFFIX}"):  # killed between create and lock: its pid is gone
        with contextlib.suppress(OSError, ValueError):
            if not _alive(int(new.name.rsplit(".", 2)[-2].split("-")[0])) or time.time() - new.stat().st_mtime > 600:
                new.unlink()
                n += 1
    return n


def _alive(pid):
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def check_targets(paths, *, force=False):
    """Refuse before the work, not after: every path's folder exists, no path exists without ``force``.

    Leftovers of killed earlier writes in these folders are dealt with first (a
    ``--method both`` killed between its two files is completed, then refused
    without ``force`` like any finished output).
    """
    paths = [Path(p) for p in paths]
    for path in paths:
        clean_stale(path)
    for path in paths:
        if path.is_dir():
            raise PisoError(f"{path} is a folder; give a file name")
        if path.exists() and not force:
            raise PisoError(f"{path} exists; use --force to overwrite")
        if not path.parent.is_dir():
            raise PisoError(f"folder {path.parent} does not exist (for {path})")
    return paths


def _write_tmp(path, data):
    """A locked temporary file beside ``path`` holding ``data``; returns (name, fd)."""
    name = f".{path.name}.{os.getpid()}-{secrets.token_hex(4)}"
    new, tmp = path.with_name(name + NEW_SUFFIX), path.with_name(name + TMP_SUFFIX)
    fd = os.open(new, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)  # the umask applies
    try:
        fcntl.flock(fd, fcntl.LOCK_EX)
        os.rename(new, tmp)  # only a locked file carries the name the sweep looks for
        data = data if isinstance(data, (bytes, bytearray)) else str(data).encode("utf-8")
        view = memoryview(data)
        while view:
            view = view[os.write(fd, view):]
        os.fsync(fd)
    except BaseException:
        os.close(fd)
        tmp.unlink(missing_ok=True)
        new.unlink(missing_ok=True)
        raise
    return tmp, fd


def write_files(texts, *, force=False):
    """Write ``{path: text or bytes}`` atomically, all or none.

    Without ``force`` a file is created only if it does not exist at that moment
    (``os.link`` of a complete temporary file: a second writer gets a clean error,
    never a silent replacement). With several files, a run killed between two of
    them is finished by the next write in that folder (:func:`clean_stale`).

    Returns
    -------
    list of `~pathlib.Path`
        The files written, in the order given.

    Raises
    ------
    PisoError
        If a file exists and ``force`` is false, or its folder does not exist.
    """
    paths = check_targets(list(texts), force=force)
    tmps, txn, txn_fd = [], None, None
    done = []
    try:
        for path, data in zip(paths, texts.values()):
            tmps.append(_write_tmp(path, data))
        if len(paths) > 1:  # every file is complete: record them, so a kill from here is finished later
            txn = paths[0].with_name(f".{paths[0].name}{TXN_SUFFIX}")
            txn_fd = os.open(txn, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o666)
            fcntl.flock(txn_fd, fcntl.LOCK_EX)
            record = json.dumps({"files": [[str(p), str(t)] for p, (t, _) in zip(paths, tmps)], "force": force})
            os.write(txn_fd, record.encode())
            os.fsync(txn_fd)
        for path, (tmp, _) in zip(paths, tmps):
            if force:
                os.replace(tmp, path)
            else:
                _link(tmp, path)
            done.append(path)
    except BaseException:
        if not force:
            for path, (tmp, _) in zip(done, tmps):
                if path.exists() and tmp.exists() and os.path.samefile(path, tmp):
                    path.unlink()
        raise
    finally:
        for tmp, fd in tmps:
            Path(tmp).unlink(missing_ok=True)
            os.close(fd)
        if txn is not None:
            txn.unlink(missing_ok=True)
            os.close(txn_fd)
    return paths


def _link(tmp, path):
    try:
        os.link(tmp, path)
    except FileExistsError:
        raise PisoError(f"{path} exists (another run wrote it meanwhile); use --force to overwrite") from None
    except OSError as exc:  # a filesystem without hard links: best effort
        if exc.errno not in (errno.EPERM, errno.EOPNOTSUPP, errno.EXDEV, errno.EMLINK):
            raise
        if path.exists():
            raise PisoError(f"{path} exists; use --force to overwrite") from None
        os.replace(tmp, path)
        os.link(path, tmp)  # keep the name so that the clean-up below finds it


# ------------------------------------------------------------------ locks


@contextlib.contextmanager
def lock(path, what):
    """Hold an exclusive lock on ``path`` (created) for a long-running writer.

    The lock is released when the process ends, however it ends. A second writer
    gets a PisoError naming the folder and the holder's pid.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o666)
    try:
        if not _try_lock(fd):
            holder = os.pread(fd, 32, 0).decode(errors="replace").strip() or "?"
            raise PisoError(f"{path.parent}: another piso {what} is writing here (pid {holder}, "
                            f"lock {path.name}); wait for it to finish or use another folder")
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
        yield path
    finally:
        os.close(fd)


# ------------------------------------------------------------------ checks


def read_json(path, what="file"):
    """The JSON document in ``path``; a PisoError naming the file if it is empty or corrupt."""
    path = Path(path)
    try:
        text = path.read_text()
    except UnicodeDecodeError:
        raise PisoError(f"{path}: corrupt {what} (not text)") from None
    if not text.strip():
        raise PisoError(f"{path}: empty {what}")
    try:
        return json.loads(text)
    except ValueError as exc:
        raise PisoError(f"{path}: corrupt {what} ({exc})") from None


def verify_gzip(path):
    """Read a gzip file to its end, checking its CRC and length; a PisoError if it is truncated or corrupt."""
    try:
        with gzip.open(path, "rb") as f:
            while f.read(1 << 22):
                pass
    except (EOFError, OSError, zlib.error) as exc:
        raise PisoError(f"{path}: truncated or corrupt gzip file ({' '.join(str(exc).split())})") from None


_BLOCK = 2880


def _header_size(cards):
    """Data size in bytes (padded) declared by one FITS header."""
    def num(key, default=0):
        value = cards.get(key, default)
        try:
            return int(float(value))
        except (TypeError, ValueError):
            return default

    naxis = num("NAXIS")
    if naxis == 0:
        return 0
    size = 1
    for k in range(1, naxis + 1):
        size *= num(f"NAXIS{k}")
    gcount = num("GCOUNT", 1)
    if "XTENSION" in cards and str(cards["XTENSION"]).strip("' ") in ("BINTABLE", "A3DTABLE", "IMAGE", "TABLE"):
        size = (size + num("PCOUNT")) * max(gcount, 1)
    nbytes = abs(num("BITPIX", 8)) // 8 * size
    return -(-nbytes // _BLOCK) * _BLOCK


def check_fits(path):
    """Walk a FITS file's headers and check that every declared data block is there.

    For a gzipped file the declared size is compared with the length in the gzip
    trailer; only when they differ is it decompressed to the end (CRC checked). Returns a short summary
    dict (``hdus``: number of HDUs; ``tables``: number of table extensions;
    ``primary_data``: whether the primary HDU holds data); raises a
    PisoError "truncated or corrupt FITS file" if the file ends early. A file that does
    not start like FITS is left to the FITS reader to report (``hdus`` = 0).
    """
    path = Path(path)
    with open(path, "rb") as raw:
        gz = raw.read(2) == b"\x1f\x8b"
    opener = gzip.open if gz else open
    isize = None  # a gzip member ends with its length mod 2**32: a cheap check without inflating it all
    if gz and path.stat().st_size > 18:
        with open(path, "rb") as raw:
            raw.seek(-4, os.SEEK_END)
            isize = int.from_bytes(raw.read(4), "little")
    hdus = tables = 0
    primary_data = False
    try:
        with opener(path, "rb") as f:
            first = True
            while True:
                cards, ended, got = {}, False, 0
                while not ended:
                    block = f.read(_BLOCK)
                    if not block and got == 0 and not first:
                        return {"hdus": hdus, "tables": tables, "primary_data": primary_data}  # clean end after the last HDU
                    if first and got == 0 and not block.startswith(b"SIMPLE  ="):
                        return {"hdus": 0, "tables": 0, "primary_data": False}
                    if len(block) < _BLOCK:
                        raise PisoError(f"{path}: truncated or corrupt FITS file (a header ends early)")
                    got += 1
                    for k in range(0, _BLOCK, 80):
                        card = block[k:k + 80].decode("ascii", errors="replace")
                        key = card[:8].strip()
                        if key == "END":
                            ended = True
                            break
                        if card[8:10] == "= ":
                            cards[key] = card[10:].split("/")[0].strip()
                    if not ended and not first and got > 10000:
                        raise PisoError(f"{path}: truncated or corrupt FITS file (no END card)")
                if first:
                    primary_data = _header_size(cards) > 0
                first = False
                hdus += 1
                if "XTENSION" in cards and "TABLE" in str(cards["XTENSION"]):
                    tables += 1
                need = _header_size(cards)
                if isize is not None and f.tell() + need == isize:
                    return {"hdus": hdus, "tables": tables, "primary_data": primary_data}  # the gzip trailer says this is the end
                while need:
                    chunk = f.read(min(need, 1 << 22))
                    if not chunk:
                        raise PisoError(f"{path}: truncated or corrupt FITS file (HDU {hdus} is "
                                        "missing data)")
                    need -= len(chunk)
    except (EOFError, zlib.error, gzip.BadGzipFile) as exc:
        raise PisoError(f"{path}: truncated or corrupt FITS file (gzip: {' '.join(str(exc).split())})") from None


# ------------------------------------------------------------------ values


def to_plain(value):
    """A JSON-ready Python value."""
    if isinstance(value, np.ma.core.MaskedConstant) or value is None:
        return None
    if isinstance(value, (bytes, np.bytes_)):
        return value.decode()
    if isinstance(value, u.Quantity):
        return to_plain(value.value)
    if isinstance(value, np.ndarray):
        return [to_plain(v) for v in value.tolist()]
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {str(k): to_plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [to_plain(v) for v in value]
    if isinstance(value, (str, int, float, bool)):
        return value
    return str(value)
