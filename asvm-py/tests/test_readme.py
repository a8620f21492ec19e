"""The README's Python blocks, run as written: extracted from README.md (not copied), each a
```python block marked `<!-- readme-test: python -->` on the line before it (the Rust test
asvm-train/tests/readme_blocks.rs checks that every block carries a marker)."""

import pathlib
import re

README = pathlib.Path(__file__).resolve().parents[2] / "README.md"


def python_blocks():
    text = README.read_text(encoding="utf-8")
    pattern = re.compile(r"<!-- readme-test: python -->\s*\n```python\n(.*?)\n```", re.S)
    return [(text[: m.start()].count("\n") + 2, m.group(1)) for m in pattern.finditer(text)]


def test_the_readme_has_python_blocks():
    assert python_blocks(), "README.md has no block marked <!-- readme-test: python -->"


def test_python_blocks_run_as_written(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    for line, code in python_blocks():
        scope = {"__name__": "__readme__"}
        exec(compile(code, f"README.md:{line}", "exec"), scope)
        # The README's example names what it makes; check it is what it says.
        if "model" in scope and "h" in scope:
            import numpy as np

            assert scope["h"].shape == (5, len(scope["model"].labels))
            assert np.all(np.isfinite(scope["h"]))
