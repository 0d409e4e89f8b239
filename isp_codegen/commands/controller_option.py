"""``--controller``: a built-in controller's name or a law in a file, ``PATH.py:FUNCTION``.

A law file is imported when the flag is parsed (``laws.load_law``), so that the
configuration read after it knows the law's ``[<law>]`` section, and the law flies
under its name (the function's) in every table and JSON object.
"""
from __future__ import annotations

import argparse

from ..controllers import BUILTIN_NAMES, CONTROLLERS, is_controller
from ..laws import LawError, load_law, looks_like_law_file

#: What --controller's help says it takes.
CHOICES_TEXT = f"{', '.join(BUILTIN_NAMES)} or a law file PATH.py:FUNCTION"


def controller_name(text: str) -> str:
    """The controller ``text`` names (argparse's ``type``): a law file is loaded and its
    law's name returned; one line for an unknown name or a law that cannot be loaded."""
    if looks_like_law_file(text):
        try:
            return load_law(text).name
        except LawError as exc:
            raise argparse.ArgumentTypeError(str(exc)) from None
    if is_controller(text):
        return text
    raise argparse.ArgumentTypeError(f"unknown controller {text!r}; choose from {CHOICES_TEXT}")


def controller_list(text: str) -> str:
    """``--controllers a,b`` (argparse's ``type``): each a built-in name or a law file
    (loaded now, so that the config read after it knows its section), returned as the
    controllers' names joined by commas."""
    names = [part.strip() for part in text.split(",") if part.strip()]
    if not names:
        raise argparse.ArgumentTypeError(f"{text!r} names no controller")
    return ",".join(controller_name(name) for name in names)


def add_controller_argument(parser: argparse.ArgumentParser, help: str, **kwargs) -> None:
    """``--controller`` on ``parser``: a built-in name or ``PATH.py:FUNCTION``."""
    parser.add_argument("--controller", type=controller_name, metavar="CONTROLLER",
                        help=f"{help} ({CHOICES_TEXT})", **kwargs)


def law_reference(name: str) -> str:
    """How a record names a controller so that it reruns from any folder: a law file's
    law as ABSOLUTE_PATH.py:FUNCTION, a built-in by its name."""
    from ..controllers import controller_info

    law = controller_info(name).user_law
    if law is None or law.source is None:
        return name
    return f"{law.source.resolve()}:{law.function.__name__}"


__all__ = ["CHOICES_TEXT", "CONTROLLERS", "add_controller_argument", "controller_name",
           "law_reference"]
