"""The README's Python examples and examples/ run as written."""

import re
import runpy
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent


def test_readme_python_blocks_run():
    blocks = re.findall(r"```python\n(.*?)```", (ROOT / "README.md").read_text(), flags=re.S)
    assert len(blocks) >= 2
    namespace: dict = {}
    for block in blocks:        # later blocks use names from earlier ones, as a reader would
        exec(compile(block, "README.md", "exec"), namespace)
    assert namespace["traj"].completed


@pytest.mark.slow
def test_custom_controller_example_runs():
    runpy.run_path(str(ROOT / "examples" / "custom_controller.py"), run_name="__main__")
