"""One writer per results folder, also across the hosts of a shared filesystem.

The lock is the file :data:`LOCK` in the folder, a JSON object
``{"host", "pid", "heartbeat", "started"}``: the host id (:func:`host_id`),
the owner's pid, and the wall-clock time (s since the epoch) its owner last
wrote it.  It is created with its content in one step (written under a
temporary name, then hard-linked to :data:`LOCK`, which fails if the lock is
there: the classic lock of NFS), and while the command runs a thread
rewrites the heartbeat every :data:`HEARTBEAT_SECONDS`.

A command that finds the lock:

- of this host: refuses while the owner's pid is alive, else takes it over
  (the owner was killed);
- of another host: refuses while its heartbeat is fresh, younger than
  :data:`STALE_SECONDS` (a pid of another host cannot be tested from
  here), and takes it over with a warning once it is older (that host or
  its command is gone; the bound leaves room for clocks that differ by
  minutes);
- unreadable (not JSON; a bare pid, as older versions wrote it, is this
  host's): as a lock of this host with that pid, or taken over if there is
  none.

Taking a lock over removes it only if it is still the one judged stale,
re-read under a guard file (:func:`remove_stale`): two commands that judge
one lock stale at once never both hold the folder.
"""

from __future__ import annotations

import json
import logging
import os
import socket
import threading
import time
from contextlib import contextmanager
from pathlib import Path

from dynamics.errors import ServoreduceError

logger = logging.getLogger(__name__)

#: The lock file of a results folder.
LOCK = ".servoreduce.lock"
#: Seconds between two heartbeats of the lock's owner.
HEARTBEAT_SECONDS = 30.0
#: A lock of another host whose heartbeat is older than this (s) is stale: taken over with a warning.
STALE_SECONDS = 600.0
#: Seconds a takeover waits for another command's takeover guard; a guard older than this many s is stale.
GUARD_WAIT_SECONDS, GUARD_STALE_SECONDS = 5.0, 60.0
#: Environment variable naming this host in the lock instead of its hostname (containers sharing one name).
HOST_VARIABLE = "SERVOREDUCE_HOST"


class FolderBusy(ServoreduceError):
    """Another live command writes this results folder."""


def host_id():
    """The host name the lock records: ``$SERVOREDUCE_HOST`` if set, else :func:`socket.gethostname`."""
    return os.environ.get(HOST_VARIABLE) or socket.gethostname()


@contextmanager
def folder_lock(root, create=True):
    """Hold ``root``'s lock while a command writes it: one writer per results folder (see the module text).

    Parameters
    ----------
    root : path-like
        The results folder.
    create : bool
        Make the folder if it is not there (else there is nothing to lock).

    Raises
    ------
    FolderBusy
        Naming the host and pid of a live owner.
    """
    root = Path(root)
    if not create and not root.is_dir():  # nothing there to protect (the command says what is missing)
        yield
        return
    root.mkdir(parents=True, exist_ok=True)
    path = root / LOCK
    mine = {"host": host_id(), "pid": os.getpid(), "started": time.time()}
    for _ in range(3):
        if _create(path, mine):
            break
        _refuse_or_take_over(root, path, read_lock(path))
    else:
        raise FolderBusy(f"{root}: could not take the lock {path}")
    stop = threading.Event()
    beat = threading.Thread(target=_heartbeat, args=(path, mine, stop), daemon=True, name="servoreduce-lock")
    beat.start()
    try:
        yield
    finally:
        stop.set()
        beat.join(timeout=5.0)
        if _owns(read_lock(path), mine):
            path.unlink(missing_ok=True)


def read_lock(path):
    """The lock's ``{"host", "pid", "heartbeat"}`` (a bare pid: this host's, no heartbeat); None if unreadable."""
    try:
        text = Path(path).read_text().strip()
    except OSError:
        return None
    try:
        data = json.loads(text)
    except ValueError:
        return None
    if isinstance(data, int) and data > 0:  # the lock of an older version: a pid of this host
        return {"host": host_id(), "pid": data, "heartbeat": None}
    if not isinstance(data, dict) or not isinstance(data.get("pid"), int) or not isinstance(data.get("host"), str):
        return None
    return data


def _refuse_or_take_over(root, path, owner):
    """Raise :class:`FolderBusy` for a live owner; else remove the stale lock (a warning if of another host)."""
    if owner is not None:
        host, pid = owner["host"], owner["pid"]
        if host == host_id():
            if pid != os.getpid() and _alive(pid):
                raise FolderBusy(
                    f"{root}: another servoreduce command (pid {pid}) is writing this folder; wait for it, or "
                    f"remove {path} if no such process is running"
                )
        else:
            age = _age(owner)
            if age <= STALE_SECONDS:
                raise FolderBusy(
                    f"{root}: another servoreduce command (host {host}, pid {pid}) is writing this folder "
                    f"(heartbeat {age:.0f} s ago); wait for it, or remove {path} if it is not running"
                )
            logger.warning(
                f"warning: {path}: the lock of host {host}, pid {pid} has not been renewed for {age:.0f} s "
                f"(more than {STALE_SECONDS:g} s): taken over"
            )
    remove_stale(path, owner)


def remove_stale(path, owner):
    """Remove the lock ``owner`` (as read from ``path``, judged stale), unless another command took it meanwhile.

    Two commands may judge one lock stale at once; the first removes it and
    creates its own, and the second must then not remove that one.  So the
    removal re-reads the lock under a guard file (created exclusively; one
    older than :data:`GUARD_STALE_SECONDS` is a crashed guard and removed)
    and removes it only if it is still ``owner``.  Whoever then creates the
    lock first (:func:`_create` is atomic) holds it; the other finds it and
    refuses.
    """
    guard = path.with_name(path.name + ".takeover")
    deadline = time.monotonic() + GUARD_WAIT_SECONDS
    while not _create_guard(guard):
        if time.monotonic() > deadline:
            return  # another command is taking the lock over: the next create decides
        time.sleep(0.05)
    try:
        if read_lock(path) == owner:
            path.unlink(missing_ok=True)
    finally:
        guard.unlink(missing_ok=True)


def _create_guard(guard):
    """Create the takeover guard exclusively; False while another command holds a fresh one."""
    try:
        os.close(os.open(guard, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644))
        return True
    except FileExistsError:
        try:
            if time.time() - guard.stat().st_mtime > GUARD_STALE_SECONDS:
                guard.unlink(missing_ok=True)  # its command died between create and remove
        except OSError:
            pass
        return False


def _age(owner):
    """Seconds since the owner's last heartbeat (infinite if it recorded none)."""
    beat = owner.get("heartbeat")
    return time.time() - beat if isinstance(beat, int | float) else float("inf")


def _create(path, mine):
    """Create the lock with its content in one step; False if it is there."""
    tmp = path.with_name(f"{path.name}.{mine['host']}.{mine['pid']}.tmp")
    text = json.dumps({**mine, "heartbeat": time.time()})
    try:
        tmp.write_text(text)
        os.link(tmp, path)
        return True
    except FileExistsError:
        return False
    except OSError:  # a filesystem without hard links: an exclusive create, then the content
        try:
            fd = os.open(path, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644)
        except FileExistsError:
            return False
        with os.fdopen(fd, "w") as f:
            f.write(text)
        return True
    finally:
        tmp.unlink(missing_ok=True)


def _heartbeat(path, mine, stop):
    """Rewrite the lock's heartbeat every :data:`HEARTBEAT_SECONDS` while ``mine`` owns it, until ``stop``."""
    tmp = path.with_name(f"{path.name}.{mine['host']}.{mine['pid']}.beat")
    while not stop.wait(HEARTBEAT_SECONDS):
        if not _owns(read_lock(path), mine):
            return  # taken over (or removed by hand): not ours to renew
        try:
            tmp.write_text(json.dumps({**mine, "heartbeat": time.time()}))
            os.replace(tmp, path)
        except OSError:
            tmp.unlink(missing_ok=True)  # a full disk: the next beat tries again


def _owns(owner, mine):
    return owner is not None and owner["host"] == mine["host"] and owner["pid"] == mine["pid"]


def _alive(pid):
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True
