"""Where a gimbal's generated functions live; a user's file is derived on first use.

- A preset (``isp gimbals``) has its folder in the package's generated files,
  ``generated/gimbals/<preset>/``, written by ``make derive``.
- A gimbal file is derived the first time it is used, into the cache:
  ``isp_codegen.folders.cache_dir() / "gimbals" / <key>``, the key a hash of the
  file's bytes, the tool's version, the derivation's sources and the SymPy and
  CasADi versions (so a changed file or a new tool never reads a stale folder).
  The user is told once on stderr. The files are written into a temporary
  folder that is then renamed into place, so a concurrent first use never sees
  half a folder: whichever process renames first wins, the other uses its copy.

The derivation needs SymPy (a dependency of the package); it is imported only
when a file is derived.
"""
from __future__ import annotations

import hashlib
import importlib.metadata
import importlib.util
import os
import shutil
import sys
import tempfile
from collections.abc import Callable
from pathlib import Path

import casadi as ca

from .. import __version__
from ..errors import UserError
from ..folders import generated_dir, usable_cache_dir
from .gimbal_file import GimbalDescription, c_comment_safe, is_preset, load_gimbal


def preset_folder(name: str) -> Path:
    """The generated folder of a preset."""
    return generated_dir() / "gimbals" / name


def _derivation_sources_digest() -> str:
    spec = importlib.util.find_spec("isp_codegen.derive")
    digest = hashlib.sha256()
    for location in (spec.submodule_search_locations or []) if spec else []:
        root = Path(location)
        for path in sorted(root.rglob("*.py")):
            digest.update(path.relative_to(root).as_posix().encode() + b"\0" + path.read_bytes())
    return digest.hexdigest()


def _version(package: str) -> str:
    try:
        return importlib.metadata.version(package)
    except importlib.metadata.PackageNotFoundError:
        return "absent"


def cache_key(gimbal: GimbalDescription) -> str:
    """Hash of the file's content and of everything that turns it into functions."""
    parts = [f"isp_codegen {__version__}", f"sympy {_version('sympy')}",
             f"casadi {ca.__version__}", _derivation_sources_digest(), gimbal.content_hash]
    if gimbal.for_c() != gimbal.to_dict():  # a name made safe for C: derived anew since
        parts.append("c-comment-safe")
    return hashlib.sha256("\0".join(parts).encode()).hexdigest()[:24]


def cache_folder(gimbal: GimbalDescription) -> Path:
    """Where a gimbal file's derivation is cached.

    The project's one cache folder; when it cannot be written, the temporary one the
    compile cache falls back to for this process (it warns once).
    """
    return usable_cache_dir() / "gimbals" / cache_key(gimbal)


def tell(message: str) -> None:
    """One ``isp: ...`` line on stderr, at once (a first use's derivation says so)."""
    sys.stderr.write(f"isp: {message}\n")
    sys.stderr.flush()


def derive_into_cache(gimbal: GimbalDescription,
                      notify: Callable[[str], None] | None = tell) -> Path:
    """The cached folder of ``gimbal``, derived now if it is not there yet.

    ``notify`` hears one message before a derivation (not when the folder is cached).
    """
    def write(staging: Path) -> None:
        try:
            from ..derive.gimbal.export import write_files
        except ImportError as exc:  # pragma: no cover - SymPy is a dependency
            raise UserError(f"deriving a gimbal file needs SymPy ({exc}): "
                            "pip install sympy==1.14.0") from None
        write_files(gimbal.for_c(), staging,
                    source=c_comment_safe(f"{Path(gimbal.source).name} "
                                          f"(sha256 {gimbal.content_hash[:16]})"),
                    regenerate=c_comment_safe(f"isp derive --gimbal {gimbal.source}"))

    folder = cache_folder(gimbal)
    return derived_folder(folder, "functions.json", write, notify,
                          f"deriving the gimbal {gimbal.name!r} of {gimbal.source} (first use, "
                          f"a few seconds); cached in {folder}")


def derived_folder(folder: Path, marker: str, write: Callable[[Path], None],
                   notify: Callable[[str], None] | None, message: str) -> Path:
    """``folder``, derived by ``write(staging)`` unless its ``marker`` file is there.

    ``notify`` hears ``message`` before a derivation. The files are written into a
    temporary folder beside ``folder`` and renamed into place (:func:`publish`), so a
    failed or concurrent derivation never leaves half a folder.
    """
    if (folder / marker).is_file():
        return folder
    if notify is not None:
        notify(message)
    folder.parent.mkdir(parents=True, exist_ok=True)
    staging = Path(tempfile.mkdtemp(dir=folder.parent, prefix=f".{folder.name}-"))
    try:
        write(staging)
        publish(staging, folder, marker)
    finally:
        shutil.rmtree(staging, ignore_errors=True)
    return folder


def publish(staging: Path, folder: Path, marker: str = "functions.json") -> None:
    """Rename a complete ``staging`` folder to ``folder``, unless another process did first.

    Two first uses of one file derive the same files; the rename is atomic, so the
    loser's copy is simply dropped (the caller removes ``staging``), once ``folder``
    holds its ``marker`` file.
    """
    try:
        os.rename(staging, folder)
    except OSError:
        if not (folder / marker).is_file():
            raise


def gimbal_folder(gimbal: str | os.PathLike[str]) -> Path:
    """The folder of generated functions for a preset name or a gimbal file."""
    if is_preset(gimbal):
        return preset_folder(str(gimbal))
    return derive_into_cache(load_gimbal(gimbal))
