"""The README's "which to use" table is the presets' own: a preset changed without the README fails here."""

from __future__ import annotations

import copy
import os
import subprocess
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
BENCHMARKS = os.path.join(ROOT, "benchmarks")
sys.path.insert(0, BENCHMARKS)
import which_to_use  # noqa: E402

from sb3_goalgan.goalgan import presets  # noqa: E402


def test_readme_table_is_generated_from_the_presets():
    with open(os.path.join(ROOT, "README.md"), encoding="utf-8") as f:
        block = which_to_use.readme_block(f.read())
    assert block is not None, "README.md has no which-to-use block"
    assert block == which_to_use.which_to_use_table(), (
        "README.md's which-to-use table differs from the presets: run python benchmarks/which_to_use.py --readme "
        "README.md")


def test_a_changed_preset_changes_the_table(monkeypatch):
    before = which_to_use.which_to_use_table()
    changed = copy.deepcopy(presets.PRESETS)
    changed["on_policy"]["methods"]["goalgan"]["labeler"] = {"name": "predictor"}
    monkeypatch.setattr(presets, "PRESETS", changed)
    after = which_to_use.which_to_use_table()
    assert after != before and "labeler=predictor" in after


def test_readme_rewrite_cli(tmp_path):
    readme = tmp_path / "README.md"
    readme.write_text(f"# x\n\n{which_to_use.START}\nold\n{which_to_use.END}\n\nrest\n")
    cmd = [sys.executable, os.path.join(BENCHMARKS, "which_to_use.py"), "--readme", str(readme)]
    done = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT)
    assert done.returncode == 0, done.stderr
    text = readme.read_text()
    assert which_to_use.readme_block(text) == which_to_use.which_to_use_table() and text.endswith("\n\nrest\n")
    readme.write_text("# no markers\n")
    done = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT)
    assert done.returncode == 2 and "no <!-- which-to-use:start -->" in done.stderr
