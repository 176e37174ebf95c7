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
    # The native classes' docstrings (their __module__ is ganpso_rs._core, which testmod skips).
    runner = doctest.DocTestRunner()
    for t in doctest.DocTestFinder().find(ganpso_rs.Swarm, "Swarm", globs={}):
        runner.run(t)
    r = runner.summarize(verbose=False)
    assert r.attempted > 0 and r.failed == 0
