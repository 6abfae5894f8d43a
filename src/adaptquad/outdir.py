"""Output folders: one protocol for every command that writes results (simulate, tune, reproduce).

A folder made by adaptquad holds ``manifest.json``, naming the command that made it and its
state: ``"incomplete"`` is written when the command claims the folder, before its first result,
and ``"complete"`` is written as the command's very last write. A folder whose manifest says
``"incomplete"`` is the leftover of an interrupted or killed run. When a command opens a folder:

* a new or empty folder is claimed;
* a folder made by another command is refused (``--force`` replaces its content);
* a complete folder of the same command is refused unless ``--force`` is given, or the command
  can rerun on it (``tune`` with the same spec: the finished subregions are loaded);
* an incomplete folder of the same command is resumed where the command resumes (``tune``,
  ``reproduce``); otherwise (``simulate``) its content is replaced, so a rerun always works;
* ``--force`` deletes everything in the folder first: results are never merged with leftovers;
* a folder holding files that adaptquad did not write is refused, even with ``--force``.

Folders written before the manifest existed, or whose manifest cannot be read, are judged by
their files (``spec.json``: tune, resumed; ``REPORT.md``: a complete reproduction, ``figures``
or ``table2`` without it: one to resume; ``metrics.json``...: simulate, treated as complete).

While a command writes, it holds an advisory lock (``fcntl.flock`` on ``.adaptquad.lock`` in the
folder): a second run on the same folder gets :class:`~adaptquad.errors.FolderInUseError` at once
(exit status 2). The operating system releases the lock when the process ends, even on SIGKILL.
Claims nest within a process: a command that claims a folder can call library functions that
claim the same folder (no-op) or a sub-folder (``force`` then clears just that sub-folder).
"""

from __future__ import annotations

import contextlib
import os
import re
import shutil
import socket
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from .errors import ConfigError, FolderInUseError, ResultExistsError

try:  # POSIX
    import fcntl
except ImportError:  # pragma: no cover - no advisory locks on this platform
    fcntl = None

__all__ = ["MANIFEST", "LOCK_NAME", "OutputFolder", "open_output", "read_manifest",
           "folder_state"]

MANIFEST = "manifest.json"
LOCK_NAME = ".adaptquad.lock"
COMMANDS = ("simulate", "tune", "reproduce")  # the ones today; any lower-case name is accepted
_COMMAND = re.compile(r"[a-z][a-z0-9-]*")

# names adaptquad writes (used to recognise folders from before the manifest)
_FILES = {"scenario.toml", "metrics.json", "trajectory.csv", "trajectory.npz", "provenance.json",
          "result.json", "spec.json", "tuned.toml", "REPORT.md", MANIFEST, LOCK_NAME}
_FILE_PATTERN = re.compile(r"\d{4}\.(json|npz)|.+\.png|\..+\.tmp")

_claims: dict[str, OutputFolder] = {}  # real path -> the claim of this process


@dataclass
class OutputFolder:
    """A claimed output folder (see the module docstring)."""

    path: Path
    command: str
    resumed: bool = False  # earlier content was kept
    owner: bool = True  # this claim writes the manifest (False: nested in another claim)
    _begun: bool = field(default=False, repr=False)
    _started: str | None = field(default=None, repr=False)
    _outer: OutputFolder | None = field(default=None, repr=False)

    def begin(self) -> None:
        """Mark the folder incomplete (before the first write that changes its results)."""
        if self._outer is not None:
            self._outer.begin()
            return
        if self._begun:
            return
        self._begun = True
        if self.owner:
            from .results import now_iso

            self._started = now_iso()
            _write_manifest(self.path, {"command": self.command, "state": "incomplete",
                                        "started": self._started})

    def complete(self, **info: Any) -> None:
        """Mark the folder complete: the last write of the command."""
        if not self.owner:
            return
        from .results import now_iso

        self.begin()
        _write_manifest(self.path, {"command": self.command, "state": "complete",
                                    "started": self._started, "finished": now_iso(), **info})


def _write_manifest(path: Path, data: dict) -> None:
    from . import __version__
    from .fileio import write_json

    write_json(path / MANIFEST, {"adaptquad": __version__, **data, "pid": os.getpid(),
                                 "host": socket.gethostname()})


def read_manifest(path: str | os.PathLike[str]) -> dict | None:
    """The manifest of a folder, or None if absent or unreadable."""
    from .fileio import read_json

    p = Path(path) / MANIFEST
    if not p.is_file():
        return None
    try:
        data = read_json(p, "manifest", limit=1 << 20)
    except ConfigError:
        return None
    command = data.get("command") if isinstance(data, dict) else None
    if not (isinstance(command, str) and _COMMAND.fullmatch(command)
            and data.get("state") in ("incomplete", "complete")):
        return None
    return data


def _is_tmp(name: str) -> bool:
    """A temporary file of :func:`~adaptquad.fileio.write_atomic` (left by a killed run)."""
    return name.startswith(".") and name.endswith(".tmp")


def _entries(path: Path) -> list[os.DirEntry]:
    with os.scandir(path) as it:
        return [e for e in it if e.name != LOCK_NAME]


def _ours(path: Path, depth: int = 0) -> bool:
    """True when everything under ``path`` is a file adaptquad writes (or a folder of them)."""
    if depth > 4:
        return False
    try:
        entries = _entries(path)
    except OSError:
        return False
    for e in entries:
        if e.is_symlink():
            return False
        if e.is_dir():
            if not _ours(Path(e.path), depth + 1):
                return False
        elif e.name not in _FILES and not _FILE_PATTERN.fullmatch(e.name):
            return False
    return True


def folder_state(path: str | os.PathLike[str]) -> tuple[str, str | None, bool]:
    """``(kind, command, complete)``: kind is "absent", "empty", "adaptquad" or "foreign"."""
    p = Path(path)
    if not p.is_dir():
        return "absent", None, False
    entries = [e for e in _entries(p) if not _is_tmp(e.name)]
    if not entries:
        return "empty", None, False
    m = read_manifest(p)
    if m is not None:
        return "adaptquad", m["command"], m["state"] == "complete"
    names = {e.name for e in entries}
    if MANIFEST in names or _ours(p):  # an unreadable manifest, or a folder from before it:
        if "spec.json" in names:  # judged by the files (tuning checkpoints verify themselves)
            return "adaptquad", "tune", "result.json" in names
        if "REPORT.md" in names or "table2" in names or "figures" in names:
            return "adaptquad", "reproduce", "REPORT.md" in names
        return "adaptquad", "simulate", True
    return "foreign", None, False


def clear_folder(path: Path) -> None:
    """Delete everything in ``path`` except the lock file."""
    for e in _entries(path):
        if e.is_dir(follow_symlinks=False):
            shutil.rmtree(e.path)
        else:
            os.unlink(e.path)


def _enclosing(key: str) -> OutputFolder | None:
    for k, claim in _claims.items():
        if key == k or key.startswith(k.rstrip(os.sep) + os.sep):
            return claim
    return None


def _lock(path: Path, command: str) -> int | None:
    if fcntl is None:  # pragma: no cover
        return None
    lock = path / LOCK_NAME
    try:
        fd = os.open(lock, os.O_RDWR | os.O_CREAT | os.O_CLOEXEC | getattr(os, "O_NOFOLLOW", 0),
                     0o666)
    except OSError as exc:
        raise ConfigError("output folder", str(path),
                          f"cannot be written ({exc.strerror or exc})") from None
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        try:
            holder = os.pread(fd, 200, 0).decode("utf-8", "replace").strip()
        except OSError:
            holder = ""
        os.close(fd)
        who = f" ({holder})" if holder else ""
        raise FolderInUseError(f"output folder {path} is in use by another adaptquad run{who}; "
                               "wait for it to finish or choose another folder with --out"
                               ) from None
    os.ftruncate(fd, 0)
    os.pwrite(fd, f"pid {os.getpid()} on {socket.gethostname()}: adaptquad {command}\n"
              .encode(), 0)
    return fd


def _unlock(fd: int | None) -> None:
    if fd is None:
        return
    try:
        fcntl.flock(fd, fcntl.LOCK_UN)  # also for children that inherited the descriptor
    finally:
        os.close(fd)


@contextlib.contextmanager
def open_output(path: str | os.PathLike[str], command: str, *, force: bool = False,
                resume: bool = False, rerun_complete: bool = False) -> Iterator[OutputFolder]:
    """Claim ``path`` for ``command`` (see the module docstring) while the block runs.

    ``resume``: keep the content of an incomplete folder of the same command (else it is
    replaced). ``rerun_complete``: a complete folder of the same command may be reopened
    without ``force``. The manifest says "incomplete" from :meth:`OutputFolder.begin` on
    (called here, unless a complete folder was reopened) until :meth:`OutputFolder.complete`.

    Raises :class:`ResultExistsError` (the folder is another command's, complete, or not
    adaptquad's), :class:`FolderInUseError` (another run holds it) or :class:`ConfigError`
    (the path cannot be used).
    """
    if not isinstance(command, str) or not _COMMAND.fullmatch(command):
        raise ValueError(f"not a command name: {command!r}")
    if not str(path).strip():
        raise ConfigError("output folder", str(path), "must be a folder path")
    p = Path(path)
    try:
        if p.exists() and not p.is_dir():
            raise ResultExistsError(f"output path {p} exists and is not a folder")
        key = os.path.realpath(p)
    except (OSError, ValueError) as exc:
        raise ConfigError("output folder", str(p), f"cannot be used ({exc})") from None
    outer = _enclosing(key)
    if outer is not None:  # nested in a claim of this process
        if os.path.realpath(outer.path) == key:
            yield OutputFolder(p, command, resumed=outer.resumed, owner=False, _outer=outer)
            return
        if force and p.is_dir():
            clear_folder(p)
        yield OutputFolder(p, command, resumed=not force, owner=False, _begun=True)
        return
    try:
        p.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ConfigError("output folder", str(p),
                          f"cannot be created ({exc.strerror or exc})") from None
    fd = _lock(p, command)
    try:
        kind, made_by, complete = folder_state(p)
        keep = False
        if kind == "foreign":
            raise ResultExistsError(
                f"output folder {p} holds files that adaptquad did not write; choose a new or "
                "empty folder with --out (--force never deletes them)")
        if kind == "adaptquad":
            if force:
                clear_folder(p)
            elif made_by != command:
                what = f"'adaptquad {made_by}'" if made_by else "another adaptquad run"
                raise ResultExistsError(
                    f"output folder {p} holds the results of {what}; choose another folder with "
                    "--out, or pass --force to replace them")
            elif complete and not rerun_complete:
                raise ResultExistsError(
                    f"output folder {p} already holds results; pass --force to overwrite them "
                    "or choose another folder with --out")
            elif not complete and not resume:
                clear_folder(p)  # leftovers of an interrupted run: replaced, never merged
            else:
                keep = True
        folder = OutputFolder(p, command, resumed=keep)
        if not (keep and complete):
            folder.begin()
        _claims[key] = folder
        try:
            yield folder
        finally:
            del _claims[key]
    finally:
        _unlock(fd)
