"""Where the commands write: never over anything they did not write, and each result all at once.

Every command that writes (``run``, ``sweep``, ``validate``, ``crossval``, ``calibrate``, ``check``,
``styled_check``, ``stress``, ``train``, ``pack``, ``benchmark``) checks its output paths with this module
before any work starts, and writes through it:

* ``--out .``, ``..`` or any other folder that contains the current folder, ``/``, the home folder (or one
  containing it), the repository root (the folder holding this project's ``pyproject.toml``) or a symbolic link
  are refused, as is a path that runs through a file or into a place where nothing can be created.
* An existing output folder is replaced only when it is the same command's earlier output and holds nothing
  else: it carries the hidden marker ``.sumo_rlcf.json`` naming the command and listing every file it wrote,
  and holds no file beyond that list. An empty folder may be used too. Anything else is refused, naming one
  foreign file.
* Folders written before the marker existed (an older ``metrics.json``-marked run output, say) count as the
  command's own only when they hold the file that identified them then (:class:`Legacy` ``required``) and
  nothing but files of the names that command writes (``Legacy.patterns``): a user's note among them makes the
  folder foreign, exactly as for a marked one.
* Results go into a hidden temporary folder beside the destination (``.NAME.tmp-PID-XXXX``, a sibling, never
  inside it), which is renamed into place only when everything is written; an earlier output is first renamed
  aside (``.NAME.old-PID-XXXX``) and removed only once the new one is in place. A failure or an interrupt
  removes the temporary folder (and any parent folders made for it) and leaves the earlier output as it was.
  Left-overs of a killed command are cleared by the next one writing there: a temporary folder is removed,
  an earlier output renamed aside is put back where its replacement never arrived.
* A single-file output (``pack --out MODEL.safetensors``, ``run``'s ``summary.json``) is refused where a file
  exists that the command's own test (``is_own``) does not recognise as its earlier output, and written to a
  temporary sibling file that is renamed over it.

Errors are :class:`OutputError` (a ``ValueError``), whose message is the one line the commands print after
``error:``. Standard library only: this module sits below the rest of the package.
"""

from __future__ import annotations

import contextlib
import fnmatch
import json
import os
import secrets
import shutil
import signal
import tempfile
import threading
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path

MARKER = ".sumo_rlcf.json"
"""The hidden file in every output folder: ``{"command": ..., "files": [relative paths]}``."""
_OWN_NAME_PARTS = (".tmp-", ".old-", ".partial-")
"""What the temporary siblings of a destination are called (``.partial-``: older versions' name)."""


class OutputError(ValueError):
    """A destination a command must not write; the message is the line printed after ``error:``."""


@dataclass(frozen=True)
class Legacy:
    """What a command's output folder held before it carried the marker.

    Accepted as the command's own only where a file matching ``required`` is there and every file and folder in
    it matches one of ``patterns`` (``fnmatch`` on the path relative to the folder, ``/``-separated)."""

    required: str
    patterns: tuple[str, ...]

    def allows(self, rel: str) -> bool:
        return any(fnmatch.fnmatchcase(rel, p) for p in self.patterns)


def _repo_root() -> Path | None:
    root = Path(__file__).resolve().parents[2]
    return root if (root / "pyproject.toml").is_file() else None


def _forms(path: Path) -> list[Path]:
    """The path as written, made absolute without following links, and resolved."""
    forms = [Path(os.path.abspath(path))]
    with contextlib.suppress(OSError, RuntimeError):
        forms.append(path.resolve())
    return forms


def refuse_unsafe(path: str | Path, flag: str = "--out") -> Path:
    """Refuse the places no command may write as a whole (see the module's docstring); returns ``path``."""
    path = Path(path)
    shown = f"{flag} {path}"
    places: list[tuple[Path, str]] = [(Path(os.path.abspath(os.sep)), "the root folder")]
    with contextlib.suppress(OSError):
        cwd = Path.cwd()
        places += [(c, "the current folder") for c in _forms(cwd)]
    with contextlib.suppress(RuntimeError, KeyError, OSError):
        places += [(h, "the home folder") for h in _forms(Path.home())]
    root = _repo_root()
    if root is not None:
        places.append((root, "the repository's root folder"))
    for p in _forms(path):
        for place, name in places:
            if p == place:
                raise OutputError(f"{shown} is {name}: name a folder of its own for the results, such as runs/NAME")
            if place.is_relative_to(p):
                raise OutputError(f"{shown} contains {name}: name a folder of its own for the results, such as runs/NAME")
    if path.is_symlink():
        raise OutputError(f"{shown} is a symbolic link: name the folder or file itself")
    return path


def _probe(path: Path, shown: str) -> None:
    """Refuse a path that runs through a file or leads where nothing can be created (tried, not guessed)."""
    anc = Path(os.path.abspath(path)).parent
    while not anc.exists() and not anc.is_symlink() and anc != anc.parent:
        anc = anc.parent
    if not anc.is_dir():
        raise OutputError(f"{shown}: {anc} is a file, not a folder")
    try:
        os.rmdir(tempfile.mkdtemp(prefix=".sumo_rlcf-probe-", dir=anc))
    except OSError as exc:
        raise OutputError(f"{shown}: nothing can be created in {anc} ({exc.strerror or exc})") from None


def check_parent(path: str | Path, flag: str = "--out") -> Path:
    """For a folder a command writes several outputs into (``run`` with several scenarios): refuse the unsafe
    places, a file, and a place where nothing can be created; what it holds already is not checked."""
    path = refuse_unsafe(path, flag)
    if path.exists() and not path.is_dir():
        raise OutputError(f"{flag} {path} is a file, not a folder")
    _probe(path / "x", f"{flag} {path}")
    return path


def _walk(folder: Path) -> Iterator[tuple[str, bool]]:
    """``(relative path, is a folder)`` of everything below ``folder``, links not followed."""
    stack = [(folder, "")]
    while stack:
        d, prefix = stack.pop()
        with os.scandir(d) as it:
            for e in sorted(it, key=lambda e: e.name):
                rel = prefix + e.name
                is_dir = e.is_dir(follow_symlinks=False)
                yield rel, is_dir
                if is_dir:
                    stack.append((Path(e.path), rel + "/"))


def read_marker(folder: Path) -> dict | None:
    """The folder's marker, ``None`` where there is none; raises ``OutputError`` for an unreadable one."""
    path = folder / MARKER
    if not path.is_file():
        return None
    try:
        data = json.loads(path.read_text())
        if not isinstance(data.get("command"), str) or not isinstance(data.get("files"), list):
            raise ValueError("no command and files")
    except (OSError, ValueError, AttributeError) as exc:
        raise OutputError(f"{folder / MARKER} is not readable ({exc}): remove the folder or choose another") from None
    return data


def foreign_entry(folder: Path, command: str, legacy: Legacy | None = None) -> str | None:
    """Why ``folder`` (an existing folder) is not ``command``'s own output to replace, or ``None`` where it is
    (or is empty)."""
    marker = read_marker(folder)
    try:
        if marker is not None:
            if marker["command"] != command:
                return f"is the output of sumo_rlcf.{marker['command']}, not of sumo_rlcf.{command}"
            listed = {str(f) for f in marker["files"]}
            parents = {p for f in listed for p in _parents(f)}
            allowed = lambda rel, is_dir: rel == MARKER or (rel in parents if is_dir else rel in listed)  # noqa: E731
        else:
            top = sorted(e.name for e in os.scandir(folder))
            if not top:
                return None
            if legacy is None or not any(fnmatch.fnmatchcase(n, legacy.required) and (folder / n).is_file() for n in top):
                return f"holds files that are not an output of sumo_rlcf.{command} (such as {top[0]})"
            allowed = lambda rel, is_dir: legacy.allows(rel)  # noqa: E731
        for rel, is_dir in _walk(folder):  # stops at the first foreign entry
            if not allowed(rel, is_dir):
                return f"holds {rel}, which sumo_rlcf.{command} did not write"
    except OSError as exc:
        return f"cannot be read through ({exc.strerror or exc}), so it may hold files that are not its output"
    return None


def _parents(rel: str) -> list[str]:
    parts = rel.split("/")
    return ["/".join(parts[:i]) for i in range(1, len(parts))]


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except (PermissionError, OverflowError, ValueError):
        return True
    return True


def _stale_siblings(final: Path) -> None:
    """Clear what a killed command left beside ``final``: temporary folders and files go, an earlier output
    renamed aside comes back where its replacement never arrived."""
    parent = final.parent
    if not parent.is_dir():
        return
    for p in parent.glob(f".{glob_escape(final.name)}.*-*"):
        rest = p.name[len(final.name) + 1 :]
        kind = next((k for k in _OWN_NAME_PARTS if rest.startswith(k)), None)
        if kind is None:
            continue
        try:
            pid = int(rest[len(kind) :].split("-")[0])
        except ValueError:
            continue
        if pid == os.getpid() or _alive(pid):
            continue
        if kind == ".old-" and not final.exists() and not final.is_symlink():
            os.rename(p, final)
        elif p.is_dir() and not p.is_symlink():
            shutil.rmtree(p, ignore_errors=True)
        else:
            with contextlib.suppress(OSError):
                p.unlink()


def glob_escape(name: str) -> str:
    return "".join(f"[{c}]" if c in "*?[" else c for c in name)


@contextlib.contextmanager
def _signals_held() -> Iterator[None]:
    """Ctrl-C and SIGTERM wait until the renames are done (they run after)."""
    held = threading.current_thread() is threading.main_thread() and hasattr(signal, "pthread_sigmask")
    if held:
        old = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT, signal.SIGTERM})
    try:
        yield
    finally:
        if held:
            signal.pthread_sigmask(signal.SIG_SETMASK, old)


class _Staged:
    """What the two kinds of output share: the parents made for the temporary sibling, removed on failure."""

    def __init__(self, path: str | Path, command: str, flag: str) -> None:
        self.path = Path(path)
        self.command = command
        self.flag = flag
        self.tmp: Path | None = None
        self.existed = False
        """The destination existed when checked (an earlier output, or an empty folder)."""
        self.committed = False
        """The new output is in place."""
        self._made: list[Path] = []

    @property
    def shown(self) -> str:
        return f"{self.flag} {self.path}"

    def _sibling(self, kind: str) -> Path:
        """A fresh hidden name beside the destination: ``.NAME.KIND-PID-TOKEN``."""
        return self.path.parent / f".{self.path.name}.{kind}-{os.getpid()}-{secrets.token_hex(4)}"

    def _make_parents(self) -> None:
        missing = []
        p = self.path.parent
        while not p.exists():
            missing.append(p)
            p = p.parent
        for d in reversed(missing):
            d.mkdir(exist_ok=True)
            self._made.append(d)

    def _remove_made_parents(self) -> None:
        for d in reversed(self._made):
            with contextlib.suppress(OSError):
                d.rmdir()  # only where still empty
        self._made = []

    def kept(self) -> str:
        """What an interrupted or failed command left at the destination, in words."""
        if self.committed:
            return f"written: {self.path}"
        if self.path.exists():
            return f"{self.path} kept as it was"
        return f"nothing written to {self.path}"

    @contextlib.contextmanager
    def writing(self) -> Iterator[Path]:
        """``stage()``, yield the temporary path, ``commit()``; on any exception ``discard()`` and re-raise."""
        tmp = self.stage()
        try:
            yield tmp
        except BaseException:
            self.discard()
            raise
        self.commit()

    def stage(self) -> Path:
        raise NotImplementedError

    def commit(self) -> Path:
        raise NotImplementedError

    def discard(self) -> None:
        raise NotImplementedError


class OutputDir(_Staged):
    """A command's output folder: checked when made, written by ``writing()`` (or ``stage`` / ``commit``)."""

    def __init__(self, path: str | Path, command: str, legacy: Legacy | None = None, flag: str = "--out") -> None:
        super().__init__(path, command, flag)
        self.legacy = legacy
        self.check()

    def check(self) -> None:
        """Raise :class:`OutputError` unless the folder may be written (see the module's docstring)."""
        refuse_unsafe(self.path, self.flag)
        if self.path.exists():
            if not self.path.is_dir():
                raise OutputError(f"{self.shown} is a file, not a folder")
            why = foreign_entry(self.path, self.command, self.legacy)
            if why is not None:
                raise OutputError(f"{self.shown} {why}: choose another folder (nothing was replaced)")
            self.existed = True
        _probe(self.path, self.shown)

    def stage(self) -> Path:
        """Make the hidden temporary folder beside the destination, and return it."""
        _stale_siblings(self.path)
        self._make_parents()
        self.tmp = self._sibling("tmp")
        self.tmp.mkdir()
        return self.tmp

    def commit(self) -> Path:
        """Mark the temporary folder as this command's and rename it into place; the earlier output goes only
        once the new one is there. A destination that became foreign meanwhile keeps the results in the
        temporary folder (named in the error)."""
        tmp = self.tmp
        assert tmp is not None, "stage() first"
        files = sorted(rel for rel, is_dir in _walk(tmp) if not is_dir and rel != MARKER)
        (tmp / MARKER).write_text(json.dumps({"command": self.command, "files": files}, indent=1) + "\n")
        try:
            self.check()
        except OutputError as exc:
            raise OutputError(f"{exc}; the results are in {tmp}") from None
        with _signals_held():
            aside = None
            if self.path.exists():
                aside = self._sibling("old")
                os.rename(self.path, aside)
            try:
                os.rename(tmp, self.path)
            except OSError:
                if aside is not None:
                    os.rename(aside, self.path)
                raise
            self.tmp = None
        self.committed = True
        if aside is not None:
            shutil.rmtree(aside, ignore_errors=True)
        self._made = []
        return self.path

    def discard(self) -> None:
        """Remove the temporary folder and the parent folders made for it; the destination is untouched."""
        if self.tmp is not None:
            shutil.rmtree(self.tmp, ignore_errors=True)
            self.tmp = None
        self._remove_made_parents()


class OutputFile(_Staged):
    """A command's single output file: an existing file is replaced only where ``is_own(path)`` says the command
    wrote it."""

    def __init__(self, path: str | Path, command: str, is_own: Callable[[Path], bool] | None = None,
                 flag: str = "--out", what: str = "") -> None:
        super().__init__(path, command, flag)
        self.is_own = is_own
        self.what = what or f"an output of sumo_rlcf.{command}"
        self.check()

    def check(self) -> None:
        refuse_unsafe(self.path, self.flag)
        if self.path.is_dir():
            raise OutputError(f"{self.shown} is a folder: name the file to write")
        if self.path.exists():
            if self.is_own is None or not self.is_own(self.path):
                raise OutputError(f"{self.shown} exists and is not {self.what}: choose another name (nothing was replaced)")
            self.existed = True
        _probe(self.path, self.shown)

    def stage(self) -> Path:
        """The temporary file's path beside the destination (not created)."""
        _stale_siblings(self.path)
        self._make_parents()
        self.tmp = self._sibling("tmp")
        return self.tmp

    def commit(self) -> Path:
        tmp = self.tmp
        assert tmp is not None, "stage() first"
        try:
            self.check()
        except OutputError as exc:
            raise OutputError(f"{exc}; the result is in {tmp}") from None
        with _signals_held():
            os.replace(tmp, self.path)
            self.tmp = None
        self.committed = True
        self._made = []
        return self.path

    def discard(self) -> None:
        if self.tmp is not None:
            with contextlib.suppress(OSError):
                self.tmp.unlink()
            self.tmp = None
        self._remove_made_parents()
