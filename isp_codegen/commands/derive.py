"""`isp derive`: regenerate generated/ from the SymPy derivation (needs SymPy).

Without ``--gimbal`` it writes the paper's files into generated/ and every preset's
folder into generated/gimbals/<preset>/ (what `make derive` runs). With
``--gimbal NAME|FILE.toml`` it derives that one gimbal: into ``--out DIR``, else a
preset into generated/gimbals/<preset>/ and a file into the cache, where
``model.load(..., gimbal=FILE)`` finds it.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

from ..errors import UserError
from ..files import ensure_folder
from ..gimbal.gimbal_file import GimbalDescription, is_preset, load_gimbal, preset_names, read_preset


def add_parser(subparsers) -> None:
    p = subparsers.add_parser("derive", help="regenerate generated/ from derive/ (needs SymPy)")
    p.add_argument("--out", type=Path, default=None,
                   help="folder to write into (default: the package's generated/)")
    p.add_argument("--gimbal", default=None, metavar="NAME|FILE.toml",
                   help="derive one gimbal, a preset or a gimbal file (default: the paper's "
                        "generated/ and every preset)")
    group = p.add_mutually_exclusive_group()
    group.add_argument("--check", action="store_true",
                       help="regenerate into a temporary folder and diff; exit 1 when stale")
    group.add_argument("--if-stale", action="store_true",
                       help="regenerate only when derive/ or the tool versions changed")
    p.set_defaults(run=run)


def _preset_source(gimbal: GimbalDescription) -> str:
    return f"isp_codegen/gimbals/{gimbal.name}.toml"


def run(args: argparse.Namespace) -> int:
    if args.out is not None and args.out.exists() and not args.out.is_dir():
        raise UserError(f"{args.out}: --out must be a folder")
    if args.gimbal is not None:
        return _run_gimbal(args)
    try:
        # Build time only: the derivation needs SymPy, run time never does.
        from ..derive import export
        from ..derive.gimbal import export as gimbal_export
    except ImportError as exc:
        raise UserError(f"`isp derive` needs SymPy ({exc}); install with "
                        f"`pip install sympy==1.14.0`") from None
    from ..derive import embedded as embedded_export
    from ..model import generated_dir

    folder = ensure_folder(args.out) if args.out is not None else generated_dir()
    presets = [(read_preset(name), folder / "gimbals" / name) for name in preset_names()]
    if args.check:
        diff = export.diff_generated(folder)
        for gimbal, target in presets:
            diff += gimbal_export.diff_gimbal(gimbal.to_dict(), target, _preset_source(gimbal))
        for desc, defaults, target in _embedded_presets(presets):
            diff += embedded_export.diff_gimbal_embedded(desc, defaults, target,
                                                         _preset_source_of(desc))
        if diff:
            sys.stdout.write(diff)
            sys.stderr.write(f"isp: {folder} is stale; run `make derive`\n")
            return 1
        print(f"{folder} is fresh")
        return 0
    if args.if_stale and export.is_fresh(folder) and all(
            gimbal_export.is_fresh(g.to_dict(), target) for g, target in presets) and all(
            embedded_export.is_fresh_gimbal_embedded(desc, defaults, target)
            for desc, defaults, target in _embedded_presets(presets)):
        print(f"{folder} is up to date (stamp {export.source_stamp()[:12]})")
        return 0
    for path in export.write_generated(folder):
        print(path)
    for gimbal, target in presets:
        for path in gimbal_export.write_gimbal(gimbal.to_dict(), target, _preset_source(gimbal)):
            print(path)
    # After the presets' functions: their default gains come from them.
    for desc, defaults, target in _embedded_presets(presets):
        for path in embedded_export.write_gimbal_embedded(desc, defaults, target,
                                                          _preset_source_of(desc)):
            print(path)
    return 0


def _preset_source_of(description: dict) -> str:
    return f"isp_codegen/gimbals/{description['name']}.toml"


def _embedded_presets(presets: list[tuple[GimbalDescription, Path]]) -> list[tuple[dict, dict, Path]]:
    """(description, default gains, folder) of each preset's embedded controllers.

    The default gains are the run time's (``GimbalModel.law_defaults()``), from the
    presets' functions in the package's generated folder.
    """
    from ..board.embedded import EMBEDDED_DIR, law_defaults_fields
    from ..gimbal.gimbal_model import gimbal_model

    return [(gimbal.to_dict(), law_defaults_fields(gimbal_model(gimbal.name)), target / EMBEDDED_DIR)
            for gimbal, target in presets]


def _run_gimbal(args: argparse.Namespace) -> int:
    gimbal = load_gimbal(args.gimbal)  # bad files stop here, before anything is written
    from ..derive.gimbal import export as gimbal_export
    from ..gimbal.gimbal_functions import cache_folder, derive_into_cache, preset_folder

    preset = is_preset(args.gimbal)
    if preset:
        source, regenerate = _preset_source(gimbal), "make derive"
    else:
        source, regenerate = str(args.gimbal), f"isp derive --gimbal {args.gimbal}"
        if args.out is not None:
            regenerate += f" --out {args.out}"
    if args.out is None and not preset:
        folder = cache_folder(gimbal)
        if args.check:
            fresh = gimbal_export.is_fresh(gimbal.to_dict(), folder)
            print(f"{folder} is {'fresh' if fresh else 'not derived yet'}")
            return 0 if fresh else 1
        derive_into_cache(gimbal, notify=None)
        print(folder)
        return 0
    folder = args.out or preset_folder(gimbal.name)
    if args.check:
        diff = gimbal_export.diff_gimbal(gimbal.to_dict(), folder, source, regenerate)
        if diff:
            sys.stdout.write(diff)
            sys.stderr.write(f"isp: {folder} is stale; run `{regenerate}`\n")
            return 1
        print(f"{folder} is fresh")
        return 0
    if args.if_stale and gimbal_export.is_fresh(gimbal.to_dict(), folder):
        print(f"{folder} is up to date")
        return 0
    for path in gimbal_export.write_gimbal(gimbal.to_dict(), folder, source, regenerate):
        print(path)
    if preset and args.out is None:
        from ..derive import embedded as embedded_export

        for desc, defaults, target in _embedded_presets([(gimbal, folder)]):
            for path in embedded_export.write_gimbal_embedded(desc, defaults, target, source):
                print(path)
    return 0
