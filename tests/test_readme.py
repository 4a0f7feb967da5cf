"""The README's result tables are what the recorded measurements give (nobody types the numbers)."""

import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))

import readme_tables  # noqa: E402


def test_generated_tables_match_the_results():
    text = (ROOT / "README.md").read_text()
    assert text.count("<!-- generated: ") == len(readme_tables.BLOCKS)
    assert readme_tables.render(text) == text, "run python benchmarks/readme_tables.py"


def test_render_rebuilds_a_stale_block():
    stale = "<!-- generated: runup-laws (benchmarks/readme_tables.py) -->\n| typed | by hand |\n<!-- end generated: runup-laws -->"
    out = readme_tables.render(f"before\n{stale}\nafter")
    assert "typed" not in out and "steep 1:2.08, H/h0 = 0.163" in out
    assert out.startswith("before\n<!-- generated: runup-laws") and out.endswith(
        "<!-- end generated: runup-laws -->\nafter"
    )


def test_render_fills_an_empty_block():
    empty = "<!-- generated: runup-laws (benchmarks/readme_tables.py) -->\n<!-- end generated: runup-laws -->"
    out = readme_tables.render(f"before\n{empty}\nafter")
    assert "steep 1:2.08, H/h0 = 0.163" in out


def test_quick_start_has_two_commands():
    text = (ROOT / "README.md").read_text()
    block = text.split("## Quick start", 1)[1].split("```bash", 1)[1].split("```", 1)[0]
    assert len([line for line in block.strip().splitlines() if line.strip()]) == 2
