"""Files and folders written whole or not at all, default folders claimed, run folders read.

The one home of the program's filesystem rules (README, "Output contract"):

- :func:`write_atomic` and :func:`open_atomic`: a file is written beside its destination and
  renamed onto it, so a reader sees the old file or the new one, never half of one. The file
  gets the mode an ordinary ``open`` would give it (``0666`` less the umask: ``0644``
  typically), not the ``0600`` of :func:`tempfile.mkstemp`.
- :func:`publish_folder`: a folder is written into a temporary sibling and renamed into place
  at the end; an existing folder is replaced only if it is empty or its owner's check
  (``foreign``) says it is one this program wrote. A failed block leaves no folder behind, nor
  the parent folders made for it.
- :func:`claimed_folder`: a new folder name claimed atomically (``mkdir`` fails if the name
  exists: the next suffix is tried), so two runs started in the same second never share one.
- :func:`read_run`: the one reader of a run folder (``timeseries.csv`` as arrays,
  ``summary.json``, ``diagnosis.json``), with one line naming a missing or unreadable file.

No MuJoCo and no simulation here: campaign workers, the video and the examples use it as the
command does.
"""

from __future__ import annotations

import errno
import json
import os
import shutil
import sys
import tempfile
import warnings
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Callable, Iterable, Iterator

import numpy as np


class FolderError(ValueError):
    """An output file or folder cannot be used or written (one line for the user)."""


class RunFolderError(FolderError):
    """A run folder lacks a file, or a file cannot be read (one line for the user)."""


def current_umask() -> int:
    """The process's umask (reading it means setting it: set back at once)."""
    mask = os.umask(0)
    os.umask(mask)
    return mask


# ----------------------------------------------------------------------------------- files

def write_atomic(path: Path, write: Callable[[Path], None]) -> None:
    """Call ``write(tmp)`` on a fresh temporary file beside ``path``, then rename it onto
    ``path`` (the old file, if any, stays whole until then). On any failure, or an interrupt,
    the temporary file is removed and the exception propagates. The file's mode is that of an
    ordinary new file (``0o666 & ~umask``)."""
    path = Path(path)
    tmp = _temp_beside(path)
    try:
        write(tmp)
        os.chmod(tmp, 0o666 & ~current_umask())   # mkstemp's 0600 would hide the file
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def _temp_beside(path: Path) -> Path:
    fd, name = tempfile.mkstemp(prefix=f".{path.stem}.", suffix=path.suffix or ".tmp",
                                dir=path.parent if str(path.parent) else ".")
    os.close(fd)
    return Path(name)


@contextmanager
def open_atomic(path: Path, mode: str = "w", encoding: str | None = "utf-8",
                newline: str | None = None) -> Iterator[IO]:
    """``open(path, mode)`` whose content replaces ``path`` only when the block succeeds (as
    :func:`write_atomic`); ``mode`` is ``"w"`` or ``"wb"``."""
    if mode not in ("w", "wb"):
        raise ValueError(f"open_atomic writes a whole file: mode 'w' or 'wb', not {mode!r}")
    path = Path(path)
    tmp = _temp_beside(path)
    try:
        kw = {} if mode == "wb" else {"encoding": encoding, "newline": newline}
        with open(tmp, mode, **kw) as fh:
            yield fh
        os.chmod(tmp, 0o666 & ~current_umask())   # mkstemp's 0600 would hide the file
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


# --------------------------------------------------------------------------------- folders

#: ``foreign(folder)``: why the non-empty existing ``folder`` is not one this program wrote (so
#: it must not be replaced), or None if it is one.
Foreign = Callable[[Path], "str | None"]


def _refuse_all(folder: Path) -> str:
    return "it is not empty"


def _missing_parents(folder: Path) -> list[Path]:
    """The ancestors of ``folder`` that do not exist yet, nearest first."""
    missing = []
    p = folder.parent
    while not p.exists() and p != p.parent:
        missing.append(p)
        p = p.parent
    return missing


def _remove_empty(folders: Iterable[Path]) -> None:
    """Remove each folder if it is (still) empty, in the order given; never anything else."""
    for p in folders:
        try:
            p.rmdir()
        except OSError:
            return


def _check_replaceable(out: Path, given: str, foreign: Foreign) -> None:
    """Raise :class:`FolderError` unless ``out`` (absolute) may be replaced by a new one."""
    if out.is_symlink():
        raise FolderError(f"--out {given!r} is a link; give the folder itself")
    if not out.is_dir():
        raise FolderError(f"--out {given!r} exists and is not a folder")
    try:
        cwd = Path.cwd().resolve()
    except OSError:                        # the current folder was deleted: nothing to protect
        cwd = None
    real = out.resolve()
    if cwd is not None and (real == cwd or real in cwd.parents):
        raise FolderError(f"--out {given!r} is the current folder or holds it; choose a new folder")
    if any(out.iterdir()):
        why = foreign(out)
        if why is not None:
            raise FolderError(f"--out {given!r} exists and is not an earlier output folder "
                              f"({why}); choose another")


@contextmanager
def publish_folder(out: Path, foreign: Foreign | None = None) -> Iterator[Path]:
    """Yield a temporary folder beside ``out``; when the block succeeds it replaces ``out``.

    An existing ``out`` is replaced only if it is empty or ``foreign(out)`` is None (an output
    folder this program wrote and nothing else; default: only an empty one): checked before
    the block and again, after moving it aside, at the end (a file added meanwhile is not
    deleted: the results are then left in the temporary folder, named in the error). The
    current folder and its ancestors are refused. An empty ``out`` (a folder claimed by
    :func:`claimed_folder`) is replaced in one rename. Filesystem errors are
    :class:`FolderError` too, and leave an existing ``out`` as it was. When the block fails (or
    is interrupted), the temporary folder and the parent folders made for it are removed.
    """
    foreign = foreign or _refuse_all
    given = str(out)
    out = Path(out).absolute()            # '..' kept as given: the OS resolves it, links and all
    if out.name in ("", ".", ".."):
        raise FolderError(f"--out {given!r} must name a folder")
    made: list[Path] = []
    try:
        if out.exists() or out.is_symlink():
            _check_replaceable(out, given, foreign)
        parent = out.parent
        made = _missing_parents(out)
        parent.mkdir(parents=True, exist_ok=True)
        tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.", dir=parent))
        os.chmod(tmp, 0o777 & ~current_umask())   # mkdtemp's 0700 would hide the results
    except OSError as e:
        _remove_empty(made)
        raise FolderError(f"cannot use the output folder {given!r}: {e.strerror}") from None
    try:
        yield tmp
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        _remove_empty(made)
        raise
    try:
        _commit(tmp, out, given, foreign)
    except BaseException:
        _remove_empty(made)
        raise


def _empty_folder(p: Path) -> bool:
    try:
        return p.is_dir() and not p.is_symlink() and not any(p.iterdir())
    except OSError:
        return False


def _commit(tmp: Path, out: Path, given: str, foreign: Foreign) -> None:
    """Put ``tmp`` in the place of ``out``: in one rename onto a missing or empty ``out``, else
    move ``out`` aside, check it again, rename, delete the old one."""
    if not os.path.lexists(out) or _empty_folder(out):
        try:
            os.replace(tmp, out)          # atomic: no moment without a folder at ``out``
            return
        except OSError as e:
            if e.errno not in (errno.ENOTEMPTY, errno.EEXIST):   # else: filled meanwhile
                shutil.rmtree(tmp, ignore_errors=True)
                raise FolderError(f"cannot make the output folder {given!r}: {e.strerror}") from None
    aside = None
    try:
        # a short fresh name beside ``out``, whatever the length of its name
        aside = Path(tempfile.mkdtemp(prefix=".", dir=out.parent))
        aside.rmdir()
        os.rename(out, aside)          # fails, moving nothing, on a mount point for one
    except OSError as e:
        shutil.rmtree(tmp, ignore_errors=True)
        raise FolderError(f"cannot replace the output folder {given!r}: {e.strerror}; it was "
                          "left as it is") from None
    try:
        why = _changed(aside, foreign)
        if why is None:
            os.replace(tmp, out)
    except BaseException as e:             # an OSError, or an interrupt: put the old one back
        _restore(aside, out, tmp)
        shutil.rmtree(tmp, ignore_errors=True)
        if isinstance(e, OSError):
            raise FolderError(f"cannot replace the output folder {given!r}: {e.strerror}; it "
                              "was left as it is") from None
        raise
    if why is not None:
        _restore(aside, out, tmp)
        raise FolderError(f"--out {given!r} changed during the run ({why}); it was left as it "
                          f"is, and the results are in {str(tmp)!r}")
    shutil.rmtree(aside, ignore_errors=True)
    if os.path.lexists(aside):
        print(f"mujoco-rover: warning: the replaced folder could not be deleted whole; what "
              f"is left of it is in {str(aside)!r}", file=sys.stderr)


def _changed(folder: Path, foreign: Foreign) -> str | None:
    """None if ``folder`` may still be replaced, else why not."""
    try:
        if folder.is_symlink() or not folder.is_dir():
            return "it is no longer a folder"
        return foreign(folder) if any(folder.iterdir()) else None
    except OSError as e:
        return e.strerror


def _restore(aside: Path, out: Path, tmp: Path) -> None:
    """Put the old folder back; if that fails, say where both folders are."""
    try:
        os.rename(aside, out)
    except OSError as e:
        raise FolderError(f"could not move the old folder back from {str(aside)!r} to "
                          f"{str(out)!r} ({e.strerror}): move it yourself; the results are in "
                          f"{str(tmp)!r}") from None


def claim_folder(base: Path) -> Path:
    """Make and return a new empty folder: ``base``, or ``base-1``, ``base-2``, ... if that name
    is taken. The claim is atomic (``mkdir`` fails if the name exists), so concurrent callers
    each get their own folder; parents are made as needed. :class:`FolderError` if none can
    be made."""
    base = Path(base)
    try:
        base.parent.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise FolderError(f"cannot make the folder {str(base.parent)!r}: {e.strerror}") from None
    for i in range(10_000):
        p = base if i == 0 else base.with_name(f"{base.name}-{i}")
        try:
            p.mkdir()
            return p
        except FileExistsError:
            continue
        except OSError as e:
            raise FolderError(f"cannot make the folder {str(p)!r}: {e.strerror}") from None
    raise FolderError(f"cannot claim a new folder named {base.name!r}[-N] in "
                      f"{str(base.parent)!r}: 10000 are taken")


@contextmanager
def claimed_folder(base: Path) -> Iterator[Path]:
    """:func:`claim_folder` for the block; when the block fails the claimed folder is removed if
    it is still empty, and so are the parents made for it (nothing is left behind)."""
    base = Path(base)
    made = _missing_parents(base)
    out = claim_folder(base)
    try:
        yield out
    except BaseException:
        _remove_empty([out, *made])
        raise


# ---------------------------------------------------------------------------- run folders

#: The files of a run folder :func:`read_run` reads.
TIMESERIES, SUMMARY, DIAGNOSIS = "timeseries.csv", "summary.json", "diagnosis.json"


@dataclass(frozen=True)
class RunFolder:
    """A run folder as read by :func:`read_run`.

    ``columns`` maps each ``timeseries.csv`` column read to its values (float, one per tick,
    header order); ``summary`` and ``diagnosis`` are the JSON objects, None for a file that is
    absent and was not required."""

    path: Path
    columns: dict[str, np.ndarray] = field(default_factory=dict)
    summary: dict | None = None
    diagnosis: dict | None = None

    @property
    def t(self) -> np.ndarray:
        return self.columns["t"]

    @property
    def ticks(self) -> int:
        return len(next(iter(self.columns.values()))) if self.columns else 0


def read_json(path: Path) -> dict:
    """A JSON object from ``path`` (:class:`RunFolderError`, one line, if it cannot be read or is
    not an object)."""
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, ValueError, RecursionError) as e:
        why = getattr(e, "strerror", None) or (str(e).splitlines() or [type(e).__name__])[0]
        raise RunFolderError(f"cannot read {str(path)!r}: {why}") from None
    if not isinstance(doc, dict):
        raise RunFolderError(f"{str(path)!r} is not a JSON object")
    return doc


def read_timeseries(path: Path, columns: Iterable[str] | None = None,
                    optional: Iterable[str] = ()) -> dict[str, np.ndarray]:
    """The columns of a ``timeseries.csv`` as float arrays: ``columns`` (each required; None:
    every column) and those of ``optional`` the file has. :class:`RunFolderError`, one line,
    for a missing, unreadable or malformed file or a missing column."""
    path = Path(path)
    try:
        with open(path, encoding="utf-8", newline="") as fh:
            header = fh.readline().rstrip("\r\n").split(",")
            if header == [""]:
                raise RunFolderError(f"{str(path)!r} is empty (no header row)")
            if len(set(header)) != len(header):
                raise RunFolderError(f"{str(path)!r}: its header names a column twice")
            want = list(header) if columns is None else list(columns)
            missing = [c for c in want if c not in header]
            if missing:
                raise RunFolderError(f"{str(path)!r} lacks the column(s) {', '.join(missing)}")
            want += [c for c in optional if c in header and c not in want]
            idx = [header.index(c) for c in want]
            with warnings.catch_warnings():   # a header without rows is no rows, not a warning
                warnings.simplefilter("ignore", UserWarning)
                table = np.loadtxt(fh, delimiter=",", ndmin=2, dtype=float, usecols=idx or None)
    except FileNotFoundError:
        raise RunFolderError(f"{str(path)!r} is missing (not a mujoco-rover run folder?)") from None
    except (OSError, UnicodeDecodeError) as e:
        why = getattr(e, "strerror", None) or str(e).splitlines()[0]
        raise RunFolderError(f"cannot read {str(path)!r}: {why}") from None
    except ValueError as e:
        raise RunFolderError(f"{str(path)!r} is malformed: "
                             f"{(str(e).splitlines() or ['bad row'])[0]}") from None
    if table.size == 0:
        table = np.empty((0, len(want)))
    return {c: table[:, i].copy() for i, c in enumerate(want)}


def read_run(folder: Path, columns: Iterable[str] | None = None, optional: Iterable[str] = (),
             require: Iterable[str] = (TIMESERIES, SUMMARY)) -> RunFolder:
    """Read a run folder that ``mujoco-rover run`` (or ``campaign --keep-runs``) wrote.

    Parameters
    ----------
    folder : Path
    columns : iterable of str, optional
        The ``timeseries.csv`` columns needed (default: all of them).
    optional : iterable of str
        Further columns, read where the file has them.
    require : iterable of str
        The files that must be there (default ``timeseries.csv`` and ``summary.json``);
        ``diagnosis.json`` is read when present. An absent file not required is None (or no
        columns, for ``timeseries.csv``).

    Raises
    ------
    RunFolderError
        One line: the folder or a required file is missing, a file cannot be read or parsed,
        a needed column is absent, or the row count is not the summary's ``ticks``.
    """
    folder = Path(folder)
    if not folder.exists():
        raise RunFolderError(f"run folder {str(folder)!r} does not exist")
    if not folder.is_dir():
        raise RunFolderError(f"run folder {str(folder)!r} is not a folder")
    require = set(require)
    for name in sorted(require):
        if not (folder / name).is_file():
            raise RunFolderError(f"{str(folder / name)!r} is missing (not a mujoco-rover run "
                                 "folder?)")
    summary = read_json(folder / SUMMARY) if (folder / SUMMARY).is_file() else None
    diagnosis = read_json(folder / DIAGNOSIS) if (folder / DIAGNOSIS).is_file() else None
    cols: dict[str, np.ndarray] = {}
    if (folder / TIMESERIES).is_file():
        cols = read_timeseries(folder / TIMESERIES, columns, optional)
        ticks = summary.get("ticks") if summary is not None else None
        n = len(next(iter(cols.values()))) if cols else 0
        if isinstance(ticks, int) and not isinstance(ticks, bool) and cols and n != ticks:
            raise RunFolderError(f"{str(folder / TIMESERIES)!r} has {n} rows but summary.json "
                                 f"says {ticks} ticks")
    return RunFolder(folder, cols, summary, diagnosis)
