"""Atomic file output, output-path checks and the input readers shared by the CLI commands.

Output is written to a temporary file in the destination folder and renamed
over the target, so an interrupted or failed run never leaves a half-written
file behind. :func:`check_output_file` rejects an unusable output path before
anything slow (a recording, a simulation) runs; :func:`claim_folder` is the one
rule by which ``gen-firmware`` and ``reproduce`` write into a folder: a new or
empty folder, or one holding their own manifest, never someone else's files.

Every input file (``design.json``, ``plant.json``, ``wncs.toml``, a board file)
is read by :func:`read_text`, :func:`read_json` or :func:`read_toml`, which
turn a missing file, a folder, a binary file (invalid UTF-8) and a syntax error
into one :class:`~wncs.errors.WncsError` line.
"""

from __future__ import annotations

import io
import json
import os
import tempfile
import tomllib
from pathlib import Path
from typing import Any

from wncs.errors import WncsError

__all__ = [
    "atomic_write_bytes",
    "atomic_write_text",
    "atomic_write_json",
    "atomic_savefig",
    "check_output_file",
    "claim_folder",
    "check_writable_tree",
    "write_manifest",
    "read_text",
    "read_json",
    "read_toml",
    "MAX_INPUT_BYTES",
    "MAX_NESTING",
]


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def atomic_write_bytes(path: str | os.PathLike, data: bytes, mode: int | None = None) -> bool:
    """Write ``data`` to ``path`` atomically, with permission bits ``mode`` (default: a new file's usual
    mode under the umask; a secret gets 0o600, set before the file takes its name).

    Returns
    -------
    bool
        True if the file was (re)written, False if it already held exactly
        ``data`` (it is then left untouched, so its mtime does not change).
    """
    path = Path(path)
    if path.exists() and not path.is_file():
        raise WncsError(f"cannot write {path}: it exists and is not a regular file; choose another output path")
    if path.is_file():
        try:
            if path.read_bytes() == data and (mode is None or (path.stat().st_mode & 0o777) == mode):
                return False
        except OSError:
            pass
    parent = path.parent if str(path.parent) else Path(".")
    try:
        parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=parent)
    except OSError as exc:
        raise WncsError(f"cannot write {path}: {exc.strerror}; choose a writable output path") from None
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
        os.chmod(tmp, (0o666 & ~_umask()) if mode is None else mode)  # mkstemp makes 0600
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        raise
    return True


def atomic_write_text(path: str | os.PathLike, text: str, mode: int | None = None) -> bool:
    """Write ``text`` (UTF-8, ``\\n`` line ends) to ``path`` atomically (``mode``: see :func:`atomic_write_bytes`)."""
    return atomic_write_bytes(path, text.encode("utf-8"), mode)


def atomic_write_json(path: str | os.PathLike, obj: Any) -> bool:
    """Write ``obj`` as indented, key-sorted JSON to ``path`` atomically."""
    return atomic_write_text(path, json.dumps(obj, indent=2, sort_keys=True) + "\n")


def atomic_savefig(fig, path: str | os.PathLike, dpi: int = 100) -> bool:
    """Render a matplotlib figure to PNG in memory, then write it atomically."""
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi)
    return atomic_write_bytes(path, buf.getvalue())


def check_output_file(path: str | os.PathLike, flag: str = "-o", example: str = "out.csv") -> Path:
    """Check, before any work, that ``path`` can be written as a file.

    Rejects an empty name, an existing folder or other non-regular file, and
    a folder that cannot be created or written into (tested by creating and
    removing a temporary file there). Nothing is left behind.

    Returns
    -------
    Path
    """
    text = os.fspath(path)
    if not str(text).strip():
        raise WncsError(f"{flag} needs a file name, such as {example}")
    p = Path(path)
    if p.is_dir():
        raise WncsError(f"{flag} {p} is a folder; give a file name such as {p / example}")
    if p.exists() and not p.is_file():
        raise WncsError(f"{flag} {p} exists and is not a regular file; give a file name such as {example}")
    parent = p.parent if str(p.parent) else Path(".")
    if parent.exists() and not parent.is_dir():
        raise WncsError(f"{flag} {p}: {parent} is not a folder; give a writable file path")
    probe_dir = parent
    while not probe_dir.exists():  # the folders atomic_write_* would create: probe the nearest existing one
        probe_dir = probe_dir.parent
    if not probe_dir.is_dir():
        raise WncsError(f"{flag} {p}: {probe_dir} is not a folder; give a writable file path")
    try:
        fd, tmp = tempfile.mkstemp(prefix=".wncs-probe-", dir=probe_dir)
    except OSError as exc:
        raise WncsError(f"{flag} {p}: cannot write in {probe_dir} ({exc.strerror}); give a writable file path") from None
    os.close(fd)
    os.unlink(tmp)
    return p


def _contained(out: Path, rel: str, manifest: Path) -> str:
    """``rel``, a manifest entry, checked: a relative, normalised path inside ``out`` with no symlinked folder on
    the way; else one line naming the entry (and nothing is touched)."""
    fix = f"delete {manifest} (and the files you want gone) or choose another -o"
    pure = Path(rel)
    if (not rel or "\0" in rel or "\\" in rel or pure.is_absolute() or pure.as_posix() != rel
            or any(part in ("", ".", "..") for part in rel.split("/"))):
        raise WncsError(f"{manifest} lists {rel[:80]!r}, which is not a plain relative path inside the folder; {fix}")
    _check_no_symlinked_folder(out, rel, f"{manifest} lists {rel[:80]!r}")
    return rel


def _check_no_symlinked_folder(out: Path, rel: str, what: str) -> None:
    """Refuse a path ``out/rel`` that runs through a symlinked folder (it would write or delete elsewhere)."""
    cur = out
    for part in Path(rel).parts[:-1]:
        cur = cur / part
        if cur.is_symlink():
            raise WncsError(f"{what}: {cur} is a symbolic link; a tool's output folder holds no linked folders "
                            "(remove the link or choose another -o)")


def claim_folder(out: str | os.PathLike, manifest: str, tool: str, ignore: tuple = ()) -> set[str]:
    """Check that ``tool`` may write into folder ``out``; return the files its last run wrote there.

    The rule of ``gen-firmware`` and ``reproduce``: the folder is new, empty
    (apart from the names in ``ignore``), or holds ``manifest`` (written by
    :func:`write_manifest` on an earlier run of the same tool). A folder of
    someone else's files is refused, so nothing there is overwritten. Every
    manifest entry must be a plain relative path inside the folder, reached
    through no symbolic link: a planted ``../victim`` or ``/etc/x`` stops the
    tool with one line, before it writes or deletes anything.

    Returns
    -------
    set of str
        The relative paths listed in the manifest (empty for a new folder).
    """
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise WncsError(f"output {out} exists and is not a folder; choose another -o")
    if not out.exists():
        return set()
    man = out / manifest
    if man.is_symlink():
        raise WncsError(f"{man} is a symbolic link; delete it or choose another -o")
    if man.is_file():
        try:
            entries = man.read_text(encoding="utf-8").splitlines()
        except (OSError, UnicodeDecodeError):
            raise WncsError(f"cannot read {man}; delete it or choose another -o") from None
        return {_contained(out, e, man) for e in entries if e}
    try:
        foreign = sorted(p.name for p in out.iterdir() if p.name not in ignore)
    except OSError as exc:
        raise WncsError(f"cannot list output folder {out}: {exc.strerror}; choose another -o") from None
    if foreign:
        shown = ", ".join(foreign[:3]) + (", ..." if len(foreign) > 3 else "")
        raise WncsError(f"output folder {out} is not empty and was not written by {tool} (it holds {shown}); "
                        "choose an empty or new folder")
    return set()


def check_writable_tree(out: str | os.PathLike, files) -> None:
    """Refuse to write the relative paths ``files`` under ``out`` if any runs through a symlinked folder."""
    out = Path(out)
    for rel in files:
        _check_no_symlinked_folder(out, rel, f"cannot write {rel}")


def write_manifest(out: str | os.PathLike, manifest: str, files) -> None:
    """Record the relative paths ``files`` that a tool wrote into ``out`` (see :func:`claim_folder`)."""
    atomic_write_text(Path(out) / manifest, "".join(f"{f}\n" for f in sorted(files)))


#: The largest input file wncs reads, by kind (bytes): a design, plant or project file is a few kB; a CSV of
#: identification data at 50 Hz is about 30 B a sample, so 16 MiB holds over two hours of it.
MAX_INPUT_BYTES = {"text": 16 << 20, "json": 8 << 20, "toml": 1 << 20}
#: The deepest nesting a JSON or TOML input may have (a design is 4 levels deep).
MAX_NESTING = 32


def read_text(path: str | os.PathLike, what: str = "file", max_bytes: int | None = None) -> str:
    """Read a UTF-8 text file, turning every failure into one :class:`WncsError` line.

    A missing file, a folder, an unreadable file, a binary file (bytes that are not UTF-8, or NUL bytes) and a
    file larger than ``max_bytes`` (default ``MAX_INPUT_BYTES["text"]``; checked before it is read) are each
    named as such.
    """
    path = Path(path)
    limit = MAX_INPUT_BYTES["text"] if max_bytes is None else int(max_bytes)
    try:
        size = path.stat().st_size
    except FileNotFoundError:
        raise WncsError(f"{what} {path} does not exist; check the path") from None
    except OSError as exc:
        raise WncsError(f"cannot read {what} {path}: {exc.strerror}") from None
    if path.is_file() and size > limit:
        raise WncsError(f"{what} {path} is {size / 2**20:.1f} MiB, more than the {limit / 2**20:g} MiB wncs reads "
                        "from such a file; give a smaller file (split a long recording)")
    try:
        with path.open("rb") as fh:
            data = fh.read(limit + 1)
    except FileNotFoundError:
        raise WncsError(f"{what} {path} does not exist; check the path") from None
    except IsADirectoryError:
        raise WncsError(f"{what} {path} is a folder; give a file") from None
    except OSError as exc:
        raise WncsError(f"cannot read {what} {path}: {exc.strerror}") from None
    if len(data) > limit:  # a file that grew, or a device
        raise WncsError(f"{what} {path} is more than the {limit / 2**20:g} MiB wncs reads from such a file; give a "
                        "smaller file")
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise WncsError(f"{what} {path} is not a text file (it is not UTF-8 text: invalid UTF-8 at byte {exc.start}); "
                        "give the text file itself, not a binary or a file in another encoding") from None
    if "\x00" in text:
        raise WncsError(f"{what} {path} is not a text file (it contains NUL bytes); give the text file itself")
    return text.removeprefix("\ufeff")


def _depth(obj, limit: int) -> int:
    """The nesting depth of a parsed JSON/TOML value, stopping past ``limit`` (iterative: no recursion)."""
    stack, deepest = [(obj, 1)], 0
    while stack:
        v, d = stack.pop()
        if isinstance(v, (dict, list)):
            deepest = max(deepest, d)
            if deepest > limit:
                return deepest
            stack.extend((x, d + 1) for x in (v.values() if isinstance(v, dict) else v))
    return deepest


def _check_nesting(obj, what: str, path) -> None:
    if _depth(obj, MAX_NESTING) > MAX_NESTING:
        raise WncsError(f"{what} {path} is nested deeper than {MAX_NESTING} levels, which no wncs file "
                        "is; check that it is the right file")


def read_toml(path: str | os.PathLike, what: str = "file") -> dict:
    """Read a TOML file (:func:`read_text`, then :mod:`tomllib`); a syntax error, an oversized or too deeply
    nested file is one line."""
    text = read_text(path, what, MAX_INPUT_BYTES["toml"])
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise WncsError(f"{what} {path} is not valid TOML ({exc})") from None
    except RecursionError:
        raise WncsError(f"{what} {path} is nested deeper than {MAX_NESTING} levels, which no wncs file "
                        "is; check that it is the right file") from None
    _check_nesting(data, what, path)
    return data


def read_json(path: str | os.PathLike, what: str = "file") -> Any:
    """Read a JSON file (:func:`read_text`, then :func:`json.loads`); every failure is one line."""
    text = read_text(path, what, MAX_INPUT_BYTES["json"])
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise WncsError(f"{what} {path} is not valid JSON (line {exc.lineno}, column {exc.colno}: {exc.msg})") from None
    except RecursionError:
        raise WncsError(f"{what} {path} is nested deeper than {MAX_NESTING} levels, which no wncs file "
                        "is; check that it is the right file") from None
    _check_nesting(data, what, path)
    return data
