"""Output folders that never hold half-written results.

Everything is written into a hidden staging folder beside the target; only when
every file is complete is the folder renamed into place. An existing target is
refused unless ``force=True``, in which case it is replaced in one rename.
"""

from __future__ import annotations

import contextlib
import errno
import os
import re
import shutil
import tempfile
from pathlib import Path

from phantoms import SceneError
from phantoms.atomic import atomic_path, current_umask  # noqa: F401  (re-exported for sonofem writers)


def check_output_dir(outdir, *, overwrite: bool = False) -> None:
    """Refuse, before any work, an output folder that cannot be written.

    Creates (and removes) a trial folder where the staging folder will go, so the
    answer is the file system's, given with the folder it concerns.

    Raises
    ------
    SceneError
        ``outdir`` exists (without ``overwrite``), is a file, or its folder does not
        accept new folders (read-only, no permission, or a special file system such
        as ``/proc``).
    """
    outdir = Path(outdir)
    if outdir.exists() and not outdir.is_dir():
        raise SceneError(f"{outdir} is a file, not a folder: choose another -o folder", "-o")
    if outdir.exists() and not overwrite:
        raise SceneError(f"{outdir} exists: choose another -o folder or pass --overwrite", "-o")
    if outdir.exists():
        _check_replaceable(outdir)
    _check_creatable(outdir, "-o", "folder")


def check_output_file(path, *, overwrite: bool = False) -> None:
    """Refuse, before any work, an output file that cannot be written.

    As :func:`check_output_dir`: it exists (without ``overwrite``), is a folder, or its
    folder does not accept new files.

    Raises
    ------
    SceneError
    """
    path = Path(path)
    if path.is_dir():
        raise SceneError(f"{path} is a folder, not a file: choose another -o file", "-o")
    if path.exists() and not overwrite:
        raise SceneError(f"{path} exists: choose another -o file or pass --overwrite", "-o")
    _check_creatable(path, "-o", "file")


def _check_creatable(target: Path, field: str, what: str) -> None:
    """A trial folder where ``target``'s staging folder (or temporary file) will go."""
    parent = target.resolve().parent
    existing = parent
    while not existing.exists():
        existing = existing.parent
    if not existing.is_dir():
        raise SceneError(f"{existing} is a file: {field} {target} cannot be created under it",
                         field)
    try:
        trial = Path(tempfile.mkdtemp(prefix=f".{target.name}.check-", dir=existing))
    except OSError as exc:
        if _read_only(existing):
            why = "is on a read-only file system"
        elif os.access(existing, os.W_OK | os.X_OK):
            why = (f"refuses new folders ({exc.strerror}) although its permissions allow "
                   "them: it is not an ordinary disk (e.g. /proc, /sys)")
        else:
            why = f"is not writable ({exc.strerror})"
        raise SceneError(f"cannot create {field} {target}: {existing} {why}; choose an "
                         f"{field} {what} on a writable disk", field) from None
    trial.rmdir()


def _read_only(path: Path) -> bool:
    try:
        return bool(os.statvfs(path).f_flag & os.ST_RDONLY)
    except OSError:
        return False


def _is_mount_point(path: Path) -> bool:
    """True for a mount point, bind mounts included.

    ``os.path.ismount`` compares devices, which a bind mount of the same file system
    shares; /proc/self/mountinfo lists it.
    """
    if os.path.ismount(path):
        return True
    real = os.path.realpath(path)
    try:
        with open("/proc/self/mountinfo") as mounts:
            points = [line.split()[4] for line in mounts if len(line.split()) > 4]
    except OSError:  # not Linux
        return False
    decoded = (re.sub(r"\\([0-7]{3})", lambda m: chr(int(m.group(1), 8)), p) for p in points)
    return real in decoded


def _check_replaceable(outdir: Path) -> None:
    """``--overwrite`` renames the old folder away: refuse one that cannot be renamed."""
    if _is_mount_point(outdir):
        raise SceneError(f"{outdir} is a mount point: --overwrite replaces the folder by "
                         "renaming it, which a mount point cannot be; write into a folder "
                         f"inside it (e.g. -o {outdir / 'run'})", "-o")
    if _read_only(outdir) or not os.access(outdir, os.W_OK | os.X_OK):
        raise SceneError(f"{outdir} is not writable (read-only file system or permissions): "
                         "--overwrite cannot replace it; choose another -o folder", "-o")


def write_failed(outdir: Path, exc: OSError) -> SceneError:
    """The one-line error for a write of ``outdir`` (a folder or file) that failed."""
    what = exc.strerror or str(exc) or type(exc).__name__
    if exc.errno in (errno.ENOSPC, errno.EDQUOT):
        what += " (the disk or quota is full: free space or choose another -o)"
    elif exc.errno == errno.EROFS:
        what += " (read-only file system: choose another -o)"
    return SceneError(f"writing {outdir} failed: {what}; nothing was written under "
                      f"{outdir.name}", "-o")


@contextlib.contextmanager
def staged_directory(outdir, *, force: bool = False):
    """Yield a staging folder that becomes ``outdir`` when the block succeeds.

    Parameters
    ----------
    outdir : str or Path
        Final output folder.
    force : bool
        Replace an existing ``outdir``.

    Yields
    ------
    Path
        The staging folder to write into. On any exception (including Ctrl-C)
        it is removed and ``outdir`` is left as it was.

    Raises
    ------
    SceneError
        ``outdir`` exists and ``force`` is false, or its parent is not writable.
    """
    outdir = Path(outdir)
    if outdir.exists() and not force:
        raise SceneError(f"{outdir} exists: choose another -o folder or pass --overwrite", "-o")
    parent = outdir.resolve().parent
    try:
        parent.mkdir(parents=True, exist_ok=True)
        stage = Path(tempfile.mkdtemp(prefix=f".{outdir.name}.partial-", dir=parent))
        os.chmod(stage, 0o777 & ~current_umask())  # mkdtemp makes 0700 folders
    except OSError as exc:
        raise SceneError(f"cannot write into {parent}: {exc.strerror}", "-o") from None
    try:
        try:
            yield stage
            _replace(stage, outdir, parent)
        except OSError as exc:
            raise write_failed(outdir, exc) from None
    except BaseException:
        shutil.rmtree(stage, ignore_errors=True)
        raise


def _replace(stage: Path, outdir: Path, parent: Path) -> None:
    """Rename ``stage`` onto ``outdir``.

    An old ``outdir`` goes to a trash folder first and comes back if the second rename
    fails; no trash folder is left on failure.
    """
    if not outdir.exists():
        os.replace(stage, outdir)
        return
    trash = Path(tempfile.mkdtemp(prefix=f".{outdir.name}.old-", dir=parent))
    try:
        os.replace(outdir, trash / outdir.name)
    except OSError:
        trash.rmdir()
        raise
    try:
        os.replace(stage, outdir)
    except OSError:
        os.replace(trash / outdir.name, outdir)
        trash.rmdir()
        raise
    shutil.rmtree(trash, ignore_errors=True)


@contextlib.contextmanager
def shared_staged_directory(outdir, *, force: bool = False, comm=None):
    """:func:`staged_directory` for every rank of ``comm``: rank 0 owns it, all may write.

    Rank 0 creates the staging folder and broadcasts its path, so collective
    writers (dolfinx's XDMF) can write into it from every rank; the folder is
    renamed into place by rank 0 only when every rank finished its block.

    Parameters
    ----------
    outdir : str or Path
    force : bool
    comm : mpi4py communicator or None
        None or a single rank: plain :func:`staged_directory`.
    """
    if comm is None or comm.size == 1:
        with staged_directory(outdir, force=force) as stage:
            yield stage
        return
    with contextlib.ExitStack() as stack:
        stage = None
        if comm.rank == 0:
            try:
                stage = stack.enter_context(staged_directory(outdir, force=force))
            except SceneError as exc:
                stage = exc
        stage = comm.bcast(stage, root=0)
        if isinstance(stage, Exception):
            raise stage
        failed = None
        try:
            yield stage
        except BaseException as exc:
            failed = exc
        if any(comm.allgather(failed is not None)):
            raise failed or RuntimeError("another MPI rank failed while writing its outputs")
