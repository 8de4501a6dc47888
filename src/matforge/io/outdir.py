"""Result folders that are written atomically, never overwritten without ``--force``, and used by one run at a time.

A capture writes into ``<out>.partial/`` (where a long job also keeps its resumable checkpoint) and
renames it to ``<out>`` only when everything is written, so a result folder is always complete.

While a run builds ``<out>`` it holds ``<out>.lock`` (created exclusively, holding its process id and
host): a second run into the same folder gets a one-line error instead of moving the first one's
staging folder away under it. A lock whose process is gone (killed, crashed) is taken over with a
warning; the lock is removed when the result is committed or the process exits.
"""

from __future__ import annotations

import atexit
import json
import os
import shutil
import socket
import sys
from pathlib import Path

from matforge.errors import UserError

#: The file that describes a result folder (written by :mod:`matforge.export.manifest`).
MANIFEST_NAME = "manifest.json"

#: Locks this process holds (removed at exit, whatever happened).
_HELD: set[Path] = set()


def lock_path(out: Path) -> Path:
    return out.with_name(out.name + ".lock")


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True  # someone else's process
    return True


def acquire(out: Path) -> Path:
    """Take ``out``'s lock, or raise :class:`UserError` when another live run holds it."""
    lock = lock_path(out)
    lock.parent.mkdir(parents=True, exist_ok=True)
    me = {"pid": os.getpid(), "host": socket.gethostname()}
    for attempt in range(2):
        try:
            fd = os.open(lock, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644)
        except FileExistsError:
            try:
                holder = json.loads(lock.read_text())
                pid, host = int(holder["pid"]), str(holder["host"])
            except (OSError, ValueError, KeyError, TypeError):
                pid, host = -1, me["host"]  # unreadable: half-written by a run that died
            if pid == me["pid"] and host == me["host"]:
                break  # this process's own earlier run into the same folder
            if host != me["host"] or (pid > 0 and _alive(pid)):
                where = f"process {pid}" + ("" if host == me["host"] else f" on {host}")
                raise UserError(f"output folder {out} is in use by another matforge run ({where}); wait for it to "
                                f"finish or choose another -o (delete {lock.name} if that run is gone)") from None
            if attempt:  # taken over once already and re-created meanwhile: another run got there first
                raise UserError(f"output folder {out} is in use by another matforge run; choose another -o") from None
            print(f"warning: taking over {lock}, left by a run that is gone (process {pid})", file=sys.stderr)
            lock.unlink(missing_ok=True)
            continue
        with os.fdopen(fd, "w") as f:
            json.dump(me, f)
        break
    _HELD.add(lock)
    return lock


def release(out: Path) -> None:
    """Drop ``out``'s lock if this process holds it."""
    lock = lock_path(out)
    if lock in _HELD:
        _HELD.discard(lock)
        lock.unlink(missing_ok=True)


@atexit.register
def _release_all() -> None:
    for lock in list(_HELD):
        lock.unlink(missing_ok=True)
    _HELD.clear()


def staging_dir(out: Path) -> Path:
    """The folder a result is built in before it becomes ``out``."""
    return out.with_name(out.name + ".partial")


def check_target(out: Path, force: bool) -> None:
    """Refuse to replace an existing, non-empty result unless ``force``."""
    if out.exists() and not out.is_dir():
        raise UserError(f"output path {out} is a file; choose a folder with -o")
    if out.is_dir() and any(out.iterdir()) and not force:
        raise UserError(f"output folder {out} already holds results; pass --force to replace them or choose another -o")


def begin(out: Path, force: bool, resume: bool = False) -> Path:
    """Lock ``out``, check it and return a fresh (or, with ``resume``, the existing) staging folder."""
    acquire(out)
    try:
        check_target(out, force)
    except UserError:
        release(out)
        raise
    stage = staging_dir(out)
    if stage.exists() and not resume:
        shutil.rmtree(stage)
    stage.mkdir(parents=True, exist_ok=True)
    return stage


def commit(stage: Path, out: Path) -> Path:
    """Move the finished staging folder into place (replacing ``out`` only after it is complete)."""
    if out.exists():
        trash = out.with_name(out.name + ".old")
        if trash.exists():
            shutil.rmtree(trash)
        out.rename(trash)
        stage.rename(out)
        shutil.rmtree(trash)
    else:
        stage.rename(out)
    release(out)
    return out
