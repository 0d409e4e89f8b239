"""The configuration as a commented TOML file that loads back to itself (``isp config``,
every record's ``config_toml``, tuned gains, a sweep run's config).

Each section gets a note above it and each key one beside it, units first; on a
gimbal other than the paper's the notes speak of its joints and a header says how
its default gains were found.
"""
from __future__ import annotations

import math
from typing import Any

from .config import Config
from .settings import facts, note


def _section_classes() -> dict[str, type]:
    """Each TOML section's dataclass, whose fields carry their notes (``settings``)."""
    from .config import Config, sections

    return {name: type(section) for name, section in sections(Config()).items()}


def section_note(name: str) -> str:
    """The comment printed above section ``name``: its class's ``NOTE`` (a written law's
    section: what the law is and the flag that reads it)."""
    section = _section_classes().get(name)
    if section is None:
        from .controllers import WRITTEN

        law = WRITTEN[name].user_law if name in WRITTEN else None
        if law is not None:
            return (f"The parameters of the law {name} ({law.title}), per axis [roll, pitch, "
                    f"yaw];\nread with --controller {law.reference}.")
    return getattr(section, "NOTE", "")


def key_note(name: str, key: str) -> str:
    """The comment printed beside ``key`` of section ``name``: "[unit] description"."""
    section = _section_classes().get(name)
    return note(section, key) if section is not None else ""


def default_toml(config: Config | None = None, gimbal=None) -> str:
    """The configuration as a commented TOML document that loads back to ``config``
    (with ``gimbal``, a ``GimbalModel`` other than the paper's, for its joints)."""
    plain = (config or Config()).to_dict()
    lines = ["# isp_codegen configuration. Every key is optional: delete what you do not",
             "# change. SI units and radians unless the key name says deg."]
    if gimbal is None:
        lines += ["# Per-axis vectors are [roll, pitch, yaw].", ""]
    else:
        lines += _gimbal_header(gimbal)
    names = ("gimbal", "simulation", "pid", "afsmc", "smc") if gimbal is None else \
        ("simulation", "pid", "afsmc", "smc")
    sections: list[tuple[str, dict]] = [(name, plain[name]) for name in names]
    sections += [(f"motion.{name}", table) for name, table in plain["motion"].items()]
    # Every other section, in the Config's order: a section added to Config is printed
    # (and so recorded with every result) without a change here.
    sections += [(name, table) for name, table in plain.items()
                 if name not in ("gimbal", "simulation", "pid", "afsmc", "smc", "motion")]
    for name, table in sections:
        lines += [f"# {line}" for line in _joint_words(section_note(name), gimbal).splitlines()]
        lines.append(f"[{name}]")
        for key, value in table.items():
            note = _joint_words(key_note(name, key), gimbal)
            if (name, key) == ("health", "joint_range_deg"):
                lines += _joint_ranges_lines(value, set((config or Config()).health.joint_range_set),
                                             note)
                continue
            line = f"{key} = {_toml_value(value)}"
            if note and ("\n" in line or len(line) + len(note) > 96):
                lines += [f"# {key}: {note}", line]  # too long to share a line
            else:
                lines.append(line + (f"  # {note}" if note else ""))
        lines.append("")
    return "\n".join(lines)


def _joint_words(note: str | None, gimbal) -> str | None:
    """A note about the paper's three axes, said of ``gimbal``'s joints (None: as it is)."""
    if note is None or gimbal is None:
        return note
    return (note.replace("per axis [roll, pitch, yaw]", f"per joint [{', '.join(gimbal.joints)}]")
            .replace("Rows are [roll, pitch, yaw]", f"Rows are [{', '.join(gimbal.joints)}]")
            .replace("3 x 3", f"{gimbal.n} x {gimbal.n}").replace("3 x ", f"{gimbal.n} x ")
            .replace("per axis (", "per joint ("))


def _gimbal_header(gimbal) -> list[str]:
    """Which gimbal the file is for, its joints, and how their default gains were found."""
    from .params import AXES

    rows, ratios = gimbal.paper_rows(), gimbal.inertia_ratios()
    inertia = gimbal.effective_inertia()
    lines = [f"# For the gimbal {gimbal.name} ({gimbal.description.chain_text()}): fly it with",
             f"# --gimbal {gimbal.spec}. Per-joint vectors and matrix rows are its joints in",
             f"# state order, [{', '.join(gimbal.joints)}]; its bodies are in its file.",
             "# Default gains: the paper's Table 3 row of the joint turning about the same axis",
             "# letter, scaled by r = M_kk(q = 0) / the paper joint's (kp, ki, kd, a, eta,",
             "# sigma0, outputs times r; gamma_kl times r_k / r_l^2; f0_kl times r_k / r_l):"]
    for joint, row, r, m in zip(gimbal.joints, rows, ratios, inertia):
        lines.append(f"#   {joint}: the paper's {AXES[row]} row, M_kk = {m:.4g} kg m^2, "
                     f"r = {r:.4g}")
    return lines + [""]


def _toml_value(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return '"' + value.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(value, float):
        if math.isinf(value):
            return "inf" if value > 0 else "-inf"  # TOML's own spelling
        return repr(value)  # shortest text that reads back to the same double
    if isinstance(value, int):
        return str(value)
    if isinstance(value, dict):  # an inline table, keys quoted unless bare
        return "{" + ", ".join(f"{_toml_key(k)} = {_toml_value(v)}" for k, v in value.items()) + "}"
    if isinstance(value, list):
        if value and isinstance(value[0], list):  # a matrix: one row a line
            return "[\n" + "".join(f"    {_toml_value(row)},\n" for row in value) + "]"
        return "[" + ", ".join(_toml_value(float(v)) for v in value) + "]"
    raise TypeError(f"no TOML text for {value!r}")


def _toml_key(key: str) -> str:
    """A TOML key: bare when it may be (letters, digits, - and _), else quoted."""
    if key and all(c.isascii() and (c.isalnum() or c in "-_") for c in key):
        return key
    return _toml_value(key)


def _joint_ranges_lines(ranges: dict[str, Any], given: set[str], note: str | None) -> list[str]:
    """``health.joint_range_deg``: the ranges a file set, as a key; the assumed ones (the
    defaults by axis letter) as a comment, so that the file reads back with the same
    ranges and the same of them assumed (a record reruns its health to the bit)."""
    lines = [f"# joint_range_deg: {note}"] if note else []
    assumed = {joint: value for joint, value in ranges.items() if joint not in given}
    if assumed:
        lines.append(f"# assumed (not set; uncomment to set): joint_range_deg = "
                     f"{_toml_value(assumed)}")
    if len(assumed) < len(ranges):
        lines.append(f"joint_range_deg = "
                     f"{_toml_value({j: v for j, v in ranges.items() if j in given})}")
    return lines


#: Where the configuration reference is kept (``isp config --reference``), from the top.
REFERENCE_PATH = "docs/configuration.md"


def reference_markdown() -> str:
    """The configuration reference: every section and key with its default (the paper
    gimbal's), unit, limit and description, from the fields' own facts (``settings``)."""
    from .config import Config

    plain = Config().to_dict()
    lines = ["# Configuration reference", "",
             "Written by `isp config --reference` from the settings' own declarations (their",
             "unit, limit and description beside each field, which `isp config` and the",
             "checks of every configuration file read too). Do not edit: rerun it.", "",
             "Every key is optional; a key left out takes its default. Defaults are the",
             "paper gimbal's: on another gimbal (`--gimbal G`) the per-joint vectors have one",
             "entry per joint and the gains follow the gain rule (`isp config --gimbal G`",
             "prints them), and [gimbal] is the paper's Table 2, refused for other gimbals.",
             "A value outside its limit is refused with one line that names the file and the",
             "key.", ""]
    for name, section in _section_classes().items():
        table = plain["motion"][name.split(".")[1]] if name.startswith("motion.") else plain[name]
        lines += [f"## [{name}]", "", *section.NOTE.replace("\n", " ").split("\n"), "",
                  "| key | default | unit | limit | description |", "|---|---|---|---|---|"]
        known = facts(section)
        for key, value in table.items():
            fact = known[key]
            limit = fact["limit"]
            rule = limit.rule(fact["unit"]) if limit is not None else ""
            shown = _toml_value(value).replace("\n", " ").replace("|", "\\|")
            shown = " ".join(shown.split())
            doc = fact["doc"].replace("|", "\\|")
            lines.append(f"| `{key}` | `{shown}` | {fact['unit'] or ''} | {rule} | {doc} |")
        lines.append("")
    return "\n".join(lines)
