"""Atomic writes: a file or a folder is complete at its final path, or absent, never half-written.

Every result is first built under a temporary name in the folder where it will live (so the final
move never crosses a file system), then moved into place with one ``os.replace``, which POSIX makes
atomic. Temporary names start with a dot and carry the writer's pid: ``.<name>.tmp-<pid>`` for what is
being written and ``.<name>.old-<pid>`` for a folder on its way out (:func:`cosim.outdir.clean_stale_tmp`
removes those a killed process left behind); a compiled file is built in a ``.build-*`` folder.

This is the one helper of its kind in cosim; it imports nothing from cosim, so any module may use it.
"""

from __future__ import annotations

import json
import os
import shutil
import tempfile
from pathlib import Path
from typing import Any, Callable


def tmp_name(target: Path, pid: int | None = None, kind: str = "tmp") -> Path:
    """The temporary sibling in which ``target`` is written before it is renamed into place (``kind``
    "tmp"), or to which the folder it replaces is moved before it is deleted ("old")."""
    target = Path(target)
    return target.parent / f".{target.name}.{kind}-{os.getpid() if pid is None else pid}"


def write_file(path: Path, writer: Callable[[Path], Any]) -> None:
    """Write ``path`` by ``writer(tmp)`` into its temporary sibling, then move it into place. On an
    error the temporary file is removed and ``path`` keeps what it held."""
    path = Path(path)
    tmp = tmp_name(path)
    try:
        writer(tmp)
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def write_json(path: Path, data: Any, *, fsync: bool = False, **dump_kwargs: Any) -> None:
    """``json.dump(data, fh, **dump_kwargs)`` into ``path`` atomically; ``fsync``: flush the file to disk
    before it is moved into place (a point file of a sweep survives a power cut)."""
    def writer(tmp: Path) -> None:
        with open(tmp, "w") as fh:
            json.dump(data, fh, **dump_kwargs)
            if fsync:
                fh.flush()
                os.fsync(fh.fileno())
    write_file(path, writer)


def replace_folder(tmp: Path, target: Path, old: Path | None = None) -> None:
    """Move the complete folder ``tmp`` to ``target``. A folder already at ``target`` is first moved
    aside to ``old`` (default ``.<target>.old-<pid>``), then deleted once ``tmp`` is in place; if that
    move fails, it is moved back."""
    tmp, target = Path(tmp), Path(target)
    old = tmp_name(target, kind="old") if old is None else Path(old)
    moved = False
    if target.exists():
        os.replace(target, old)
        moved = True
    try:
        os.replace(tmp, target)
    except BaseException:
        if moved:
            os.replace(old, target)
        raise
    if moved:
        shutil.rmtree(old, ignore_errors=True)


def build_file(target: Path, build: Callable[[Path], Path]) -> None:
    """``build(folder)`` makes a file inside a fresh ``.build-*`` folder beside ``target`` and returns
    its path; that file is moved to ``target`` and the folder removed (also on an error)."""
    target = Path(target)
    with tempfile.TemporaryDirectory(dir=target.parent, prefix=".build-") as tmp:
        os.replace(build(Path(tmp)), target)
