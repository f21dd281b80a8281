"""The README's "which to use" table, generated from the curriculum's presets so that the two cannot drift.

``python benchmarks/which_to_use.py --readme README.md`` rewrites the block between ``<!-- which-to-use:start -->``
and ``<!-- which-to-use:end -->``; ``tests/benchmarks/test_which_to_use.py`` fails when the README's block is not
what the presets give. Each row is one learner family (or ``preset="paper"``) and method with a preset entry of
its own (:func:`sb3_goalgan.goalgan.presets.describe_presets`): the goal spaces it was measured on, what to pass,
the settings the callback resolves, and the result row that backs it.
"""

from __future__ import annotations

import argparse
import re

from sb3_goalgan.common.io import replace_marked_block
from sb3_goalgan.goalgan.presets import describe_presets

START, END = "<!-- which-to-use:start -->", "<!-- which-to-use:end -->"
_BLOCK = re.compile(re.escape(START) + r".*?" + re.escape(END), re.S)


def _cell(text: str) -> str:
    return text.replace("|", "\\|").replace("\n", " ")


def which_to_use_table() -> str:
    """The markdown table (no markers), one row per preset entry."""
    lines = ["| learner family | goal spaces measured | method | pass | settings it resolves to | backed by |",
             "|---|---|---|---|---|---|"]
    for row in describe_presets():
        what = (f"`GoalGANCallback(method={row['method']!r})`" if row["preset"] == "auto"
                else f"`GoalGANCallback(method={row['method']!r}, preset={row['preset']!r})`")
        cells = (row["learner_family"], row["goal_space"], f"`{row['method']}`", what, f"`{row['settings']}`",
                 row["evidence"])
        lines.append("| " + " | ".join(_cell(c) for c in cells) + " |")
    return "\n".join(lines)


def readme_block(text: str) -> str | None:
    """The table between the markers of ``text`` (``None`` without markers)."""
    match = _BLOCK.search(text)
    return None if match is None else match.group(0)[len(START):-len(END)].strip("\n")


def update_readme(path: str) -> bool:
    """Rewrite the block of the README at ``path``; returns whether it changed.

    :raises ValueError: the README has no ``which-to-use`` markers
    """
    with open(path, encoding="utf-8") as f:
        before = f.read()
    if not replace_marked_block(path, START, END, which_to_use_table()):
        raise ValueError(f"{path}: no {START} ... {END} block to write the table into")
    with open(path, encoding="utf-8") as f:
        return f.read() != before


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--readme", help="rewrite this README's which-to-use block (else print the table)")
    args = parser.parse_args(argv)
    if args.readme:
        try:
            changed = update_readme(args.readme)
        except (OSError, ValueError) as exc:
            parser.error(str(exc))
        print(f"{args.readme}: {'updated' if changed else 'already up to date'}")
    else:
        print(which_to_use_table())


if __name__ == "__main__":
    main()
