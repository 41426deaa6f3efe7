"""Key paths as a user writes them (``solids[1].radius``): parsed for ``--set`` overrides,
formatted for error messages."""
import re

_SEGMENT = re.compile(r"([A-Za-z_][A-Za-z0-9_]*|\d+)((?:\[\d+\])*)")


def parse_key_path(key: str) -> list[str | int]:
    """'solids[1].radius' or 'solids.1.radius' -> ['solids', 1, 'radius']."""
    out: list[str | int] = []
    for seg in key.split("."):
        m = _SEGMENT.fullmatch(seg)
        if m is None:
            raise ValueError(f"bad key path {key!r}; write it like simulation.end_time or solids[1].radius")
        out.append(int(m.group(1)) if m.group(1).isdigit() else m.group(1))
        out += [int(i) for i in re.findall(r"\[(\d+)\]", m.group(2))]
    return out


def format_key_path(parts) -> str:
    text = ""
    for p in parts:
        text += f"[{p}]" if isinstance(p, int) else (f".{p}" if text else p)
    return text
