"""Runs every ```python block of the README, so the documented examples stay true."""
import pathlib
import re

README = pathlib.Path(__file__).resolve().parents[2] / "README.md"


def test_readme_python_blocks_run():
    blocks = re.findall(r"```python\n(.*?)```", README.read_text(), flags=re.S)
    assert blocks, "README has no python examples"
    for i, code in enumerate(blocks):
        exec(compile(code, f"README.md[python block {i}]", "exec"), {})


def test_docstring_examples():
    import doctest

    import ganpso_rs

    failures, tried = doctest.testmod(ganpso_rs, verbose=False)
    assert tried > 0 and failures == 0
