"""``docs/outputs.md`` from the one table of output columns (:mod:`cosim.results.columns`).

The doc keeps its prose; each column table in it sits between a begin marker naming an output's key
and an end marker, and is generated:

    python -m cosim.results.columns_doc            # rewrite docs/outputs.md's tables
    python -m cosim.results.columns_doc --check    # exit 1 (naming the tables) when the doc is not current
"""

from __future__ import annotations

import re
import sys
from pathlib import Path

from cosim.atomic import write_file
from cosim.results.columns import CLASS_FIGURES, SUMMARY, SUMMARY_NETWORK, VEHICLES, VEHICLES_NETWORK, Output
from cosim.results.columns_logs import CROSSINGS, ENERGY, ENERGY_STEPS, SIGNALS, SPAT, STEPS, TIMING
from cosim.results.columns_tables import CLASS_TABLE, COMPARE, SWEEP

OUTPUTS: tuple[Output, ...] = (VEHICLES, VEHICLES_NETWORK, SUMMARY, SUMMARY_NETWORK, CLASS_FIGURES, STEPS, CROSSINGS,
                               SIGNALS, SPAT, TIMING, ENERGY, ENERGY_STEPS, COMPARE, CLASS_TABLE, SWEEP)
BY_KEY = {o.key: o for o in OUTPUTS}
DOC = Path(__file__).resolve().parents[2] / "docs" / "outputs.md"
BEGIN = ("<!-- columns: {key} (generated from cosim/columns*.py by `python -m cosim.results.columns_doc`; "
         "edit the table there) -->")
END = "<!-- /columns -->"
_BLOCK = re.compile(r"<!-- columns: (\w+) .*?-->\n.*?<!-- /columns -->", re.S)


def markdown(output: Output) -> str:
    """The output's columns as a markdown table (name, unit, meaning)."""
    lines = ["| column | unit | meaning |", "|---|---|---|"]
    for c in output.columns:
        unit = "–" if c.unit in ("", "-") else c.unit
        lines.append(f"| `{c.name}` | {unit} | {c.meaning} |")
    return "\n".join(lines)


def block(output: Output) -> str:
    return f"{BEGIN.format(key=output.key)}\n{markdown(output)}\n{END}"


def render(text: str) -> str:
    """``text`` with every generated block rewritten from the table (an unknown key raises KeyError)."""
    return _BLOCK.sub(lambda m: block(BY_KEY[m.group(1)]), text)


def blocks(text: str) -> list[str]:
    """The output keys whose tables ``text`` carries, in order."""
    return [m.group(1) for m in _BLOCK.finditer(text)]


def stale(text: str) -> list[str]:
    """Keys of the outputs whose table in ``text`` differs from the generated one, or is absent."""
    present = {m.group(1): m.group(0) for m in _BLOCK.finditer(text)}
    return [o.key for o in OUTPUTS if present.get(o.key) != block(o)]


def main(argv: list[str] | None = None) -> int:
    args = sys.argv[1:] if argv is None else argv
    text = DOC.read_text()
    if "--check" in args:
        bad = stale(text)
        if bad:
            sys.stderr.write(f"{DOC}: tables not current: {', '.join(bad)} (run `python -m cosim.results.columns_doc`)\n")
            return 1
        return 0
    new = render(text)
    if new != text:
        write_file(DOC, lambda tmp: tmp.write_text(new))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
