"""The one rule for which folders cosim may write into or replace (never lose a user's files).

cosim replaces a folder only if it wrote that folder itself: a run folder whose ``manifest.json`` was
written by cosim and which holds nothing but the entries that manifest lists (plus the derived
``energy/`` and ``export/`` folders). It never replaces or writes into ``.``, a parent of the working
directory, a home folder or ``/``, and never into a folder holding files it did not write. A refusal
is a :class:`~cosim.settings.config.ScenarioError` naming the folder and the reason (the CLI prints one line,
exit 2) and nothing is touched.

Temporary folders are siblings named ``.<target>.tmp-<pid>`` (and ``.<target>.old-<pid>``; see
:func:`cosim.atomic.tmp_name`); :func:`clean_stale_tmp` removes those
of ``target`` whose pid is no longer alive (left behind by SIGKILL).
"""

from __future__ import annotations

import errno
import os
import re
import shutil
from pathlib import Path
from typing import Callable, Iterable

from cosim.settings.config import ScenarioError

MANIFEST = "manifest.json"
# Folders cosim adds to a run folder after the run (energy stage, `cosim replay`'s default export).
RUN_DERIVED = ("energy", "export")
ENERGY_TMP = ".energy-"          # the energy stage's temporary folder inside a run folder
_TMP_RE = re.compile(r"^\.(?P<name>.+)\.(?:tmp|old)-(?P<pid>\d+)$")


def _protected(path: Path) -> str | None:
    """Why ``path`` (resolved) must never be replaced or written into as an output folder, or None."""
    cwd = Path.cwd().resolve()
    home = Path.home().resolve()
    if "," in str(path):
        # netconvert and sumo split their file options at commas (a run's net and routes would not load)
        return "its path holds a ',', which SUMO reads as a list separator in its file options"
    if path == Path(path.anchor):
        return "it is the file-system root"
    if path == cwd:
        return "it is the working directory"
    if path in cwd.parents:
        return "it is a parent of the working directory"
    if path == home or path in home.parents:
        return "it is a home folder or one of its parents"
    if path.parent == Path("/home") or path.parent == Path("/Users"):
        return "it is a home folder"
    return None


def pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def clean_stale_tmp(target: Path) -> list[Path]:
    """Remove ``target``'s temporary siblings whose writing process is gone; return what was removed."""
    target = Path(target)
    removed = []
    try:
        entries = list(target.parent.iterdir())
    except OSError:
        return removed
    for p in entries:
        m = _TMP_RE.match(p.name)
        if m and m["name"] == target.name and int(m["pid"]) != os.getpid() and not pid_alive(int(m["pid"])):
            shutil.rmtree(p, ignore_errors=True)
            removed.append(p)
    return removed


def read_manifest(folder: Path) -> dict | None:
    """The cosim manifest of ``folder``, or None when there is none written by cosim."""
    import json

    try:
        m = json.loads((Path(folder) / MANIFEST).read_text())
    except (OSError, ValueError):
        return None
    if not isinstance(m, dict) or not ("input_hash" in m and "code_hash" in m and "scenario" in m):
        return None
    return m


def run_folder_entries(manifest: dict) -> set[str]:
    """Top-level names a run folder written by cosim may hold (its manifest's ``files`` lists every file
    it wrote, as relative paths, and each top-level name)."""
    files = [f for f in manifest.get("files") or () if "/" not in f] or None
    if files is None:     # manifests written before the list existed: the fixed layout of a run folder
        files = ["fcd.xml", "tripinfo.xml", "steps.parquet", "vehicles.csv", "summary.json", "sumo",
                 "timing.json", "crossings.csv", "signals.csv", MANIFEST]
    return set(files) | {MANIFEST, *RUN_DERIVED}


def _relative_files(folder: Path) -> list[str]:
    return [p.relative_to(folder).as_posix() for p in Path(folder).rglob("*") if not p.is_dir()]


def run_files(folder: Path) -> list[str]:
    """Every file below ``folder`` as a relative path, and each top-level name: a manifest's ``files``."""
    folder = Path(folder)
    return sorted(set(_relative_files(folder)) | {p.name for p in folder.iterdir()})


def foreign_entries(folder: Path, allowed: Callable[[Path], bool]) -> list[str]:
    return sorted(p.name for p in Path(folder).iterdir() if not allowed(p))


def _refuse(folder: Path, why: str) -> ScenarioError:
    return ScenarioError(f"{folder}: refusing to write there: {why}; nothing was touched")


def check_run_dir(out_dir: Path) -> None:
    """Raise unless cosim may (re)place a run folder at ``out_dir``: absent, empty, or a run folder that
    cosim wrote and that holds only what it wrote."""
    out_dir = Path(out_dir)
    why = _protected(out_dir.resolve())
    if why:
        raise _refuse(out_dir, why)
    if not out_dir.exists() and not out_dir.is_symlink():
        return
    if out_dir.is_symlink() or not out_dir.is_dir():
        raise _refuse(out_dir, "it exists and is not a folder")
    entries = list(out_dir.iterdir())
    if not entries:
        return
    m = read_manifest(out_dir)
    if m is None:
        raise _refuse(out_dir, "it is not empty and not a run folder written by cosim (no cosim manifest.json)")
    allowed = run_folder_entries(m)
    foreign = sorted(p.name for p in entries if p.name not in allowed and not p.name.startswith(ENERGY_TMP))
    if not foreign and any("/" in f for f in m.get("files", ())):
        # manifests that list every file: nothing of the user's may hide in a subfolder either
        listed = set(m["files"])
        foreign = sorted(rel for rel in _relative_files(out_dir)
                         if rel not in listed and rel.split("/")[0] not in RUN_DERIVED
                         and not rel.startswith(ENERGY_TMP))
    if foreign:
        raise _refuse(out_dir, f"it holds files cosim did not write ({', '.join(foreign[:3])}"
                               f"{', ...' if len(foreign) > 3 else ''})")


def check_output_folder(folder: Path, allowed: Callable[[Path], bool], what: str) -> None:
    """Raise unless cosim may write ``what`` into ``folder``: not protected, and absent, empty or
    holding only entries for which ``allowed(path)`` is true (what that command writes)."""
    folder = Path(folder)
    why = _protected(folder.resolve())
    if why:
        raise _refuse(folder, why)
    if not folder.exists() and not folder.is_symlink():
        return
    if not folder.is_dir():
        raise _refuse(folder, "it exists and is not a folder")
    foreign = foreign_entries(folder, allowed)
    if foreign:
        raise _refuse(folder, f"it holds files that are not {what} ({', '.join(foreign[:3])}"
                              f"{', ...' if len(foreign) > 3 else ''})")


def is_run_folder(p: Path) -> bool:
    return p.is_dir() and read_manifest(p) is not None


def is_tmp(p: Path) -> bool:
    return _TMP_RE.match(p.name) is not None


def allow_names(names: Iterable[str], also: Callable[[Path], bool] | None = None) -> Callable[[Path], bool]:
    names = set(names)
    return lambda p: p.name in names or is_tmp(p) or bool(also and also(p))


def make_dirs(folder: Path, target: Path | None = None) -> None:
    """``mkdir -p folder`` with one-line errors naming ``target`` (default ``folder``): read-only file
    system, a path under a file, no permission."""
    target = folder if target is None else target
    try:
        Path(folder).mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise unwritable(target, exc) from None
    if not os.access(folder, os.W_OK | os.X_OK):
        raise ScenarioError(f"{target}: cannot write there: permission denied")


def unwritable(target: Path, exc: OSError) -> ScenarioError:
    reason = {errno.EROFS: "read-only file system", errno.ENOTDIR: "a part of the path is a file",
              errno.EACCES: "permission denied", errno.EPERM: "operation not permitted",
              errno.ENOSPC: "no space left on the device", errno.EEXIST: "a part of the path is a file"}
    why = reason.get(exc.errno, exc.strerror or str(exc))
    where = f" ({exc.filename})" if exc.filename and str(exc.filename) != str(target) else ""
    return ScenarioError(f"{target}: cannot write there: {why}{where}")

