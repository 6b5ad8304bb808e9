"""The README's option tables, generated from the op registry.

Each bake command's table stands in README.md between the markers
``<!-- options: COMMAND -->`` and ``<!-- end options -->``. A test checks that
the README holds exactly what this module generates; after changing a
declaration run::

    python -m bakery.registry.docs --write README.md
"""

from __future__ import annotations

import re
import sys
from pathlib import Path

from bakery.registry.ops import commands

_BLOCK = re.compile(r"(<!-- options: (?P<command>[\w-]+) -->\n)(?P<body>.*?)(<!-- end options -->)",
                    re.DOTALL)


BAR = "\\|"   # a | inside a Markdown table cell


def _cell(text: str) -> str:
    return text.replace("|", "\\|")


def _meaning(help_text: str, unit: str = "") -> str:
    text = help_text + (f" ({unit})" if unit else "")
    return _cell(text[:1].upper() + text[1:])


def options_table(command: str) -> str:
    """The Markdown table of ``bakery COMMAND``'s options and their recipe keys."""
    ops = commands()[command]
    several = len(ops) > 1

    def scope(names: list[str]) -> str:
        return f" (`{', '.join(names)}` only)" if several and len(names) < len(ops) else ""

    rows = ["| option | recipe key | default | meaning |", "|---|---|---|---|"]
    seen: set[str] = set()
    for op in ops:
        for slot in op.slots:
            if slot.name in seen:
                continue
            seen.add(slot.name)
            owners = [o.name for o in ops if slot.name in {s.name for s in o.slots}]
            required = all(s.required for o in ops for s in o.slots if s.name == slot.name)
            cli = slot.metavar if slot.positional else f"`{slot.flag} {slot.metavar}`"
            rows.append(f"| {cli} | `{slot.name}` | {'required' if required else 'optional'} | "
                        f"{_meaning(slot.help)}: a file (an input or product name in a "
                        f"recipe){scope(owners)} |")
    rows.append(f"| `-o, --output PATH` | `output` | required | {_meaning(ops[0].output_help)}"
                f"; {_cell(_kind_text(ops))} |")
    if several:
        mode = ops[0].mode[0]
        values = BAR.join(o.mode[1] for o in ops)
        names = f" {BAR} ".join(o.name for o in ops)
        rows.append(f"| `--{mode} {values}` | `op: {names}` | `{ops[0].mode[1]}` | "
                    + "; ".join(f"{o.mode[1]}: {_cell(o.summary)}" for o in ops) + " |")
    for op in ops:
        for p in op.params:
            if p.name in seen:
                continue
            seen.add(p.name)
            owners = [o.name for o in ops if p.name in o.param_names]
            if p.type is bool:
                cli = f"`{p.flag}`" if not p.default else f"`{p.flag}/--no-{p.flag[2:]}`"
            elif p.choices:
                cli = f"`{p.flag} {BAR.join(p.choices)}`"
            else:
                cli = f"`{p.flag} {'PATH' if p.writes else p.name.upper()}`"
            default = p.shown_default()
            default = default if default in ("required", "off", "on") or p.default_text \
                else f"`{default}`"
            rows.append(f"| {cli} | `{p.name}` | {default} | {_meaning(p.help, p.unit)}"
                        f"{scope(owners)} |")
    for op in ops:
        for item in op.params + op.slots:
            for old in item.aliases:
                if old in seen:
                    continue
                seen.add(old)
                rows.append(f"| `--{old.replace('_', '-')}` | `{old}` | | older name of "
                            f"`{item.flag}` / `{item.name}`, accepted with a warning for one "
                            "release |")
    rows.append("| `--report FILE.json` | | | the report as JSON |")
    rows.append("| `-q, --quiet` | | | no summary on stderr |")
    return "\n".join(rows) + "\n"


def _kind_text(ops) -> str:
    """What the output holds and the golden metric ``bakery test`` compares it with."""
    from bakery.regress import SUITED

    parts = []
    for op in ops:
        if callable(op.kind):
            return ("what it holds follows the map: normal maps are compared by angle, data "
                    "by absolute difference (ldr in integer files)")
        metrics = SUITED[op.kind]
        metric = metrics[0] if len(metrics) == 1 else f"{metrics[0]} (float files) or " \
            f"{metrics[1]} (integer files)"
        label = f"{op.name}: " if len(ops) > 1 else ""
        parts.append(f"{label}holds {op.kind} data (golden metric: {metric})")
    return "; ".join(dict.fromkeys(parts))


def render(text: str) -> str:
    """``text`` (the README) with every options block regenerated."""
    known = commands()

    def fill(m: re.Match) -> str:
        command = m.group("command")
        if command not in known:
            raise KeyError(f"README names an options block for unknown command '{command}'")
        return m.group(1) + options_table(command) + m.group(4)

    return _BLOCK.sub(fill, text)


def blocks(text: str) -> list[str]:
    """The commands whose options blocks ``text`` holds."""
    return [m.group("command") for m in _BLOCK.finditer(text)]


def main(argv: list[str]) -> int:
    if len(argv) != 2 or argv[0] not in ("--check", "--write"):
        print("usage: python -m bakery.registry.docs --check|--write README.md", file=sys.stderr)
        return 2
    path = Path(argv[1])
    text = path.read_text(encoding="utf-8")
    new = render(text)
    if argv[0] == "--write":
        if new != text:
            path.write_text(new, encoding="utf-8")
        return 0
    if new != text:
        print(f"{path}: option tables differ from the registry; run "
              f"python -m bakery.registry.docs --write {path}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
