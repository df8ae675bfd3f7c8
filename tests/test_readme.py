"""The README's example tests run, as a user would run them."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

README = Path(__file__).resolve().parents[1] / "README.md"


def test_the_readme_example_tests_pass(pytester: pytest.Pytester) -> None:
    blocks = re.findall(r"```python\n(.*?)```", README.read_text(), flags=re.S)
    code = next(b for b in blocks if "swarm_factory" in b)
    pytester.makepyfile(test_readme_example=code)
    opts = ["-o", "asyncio_mode=auto", "-o", "asyncio_default_fixture_loop_scope=function"]
    result = pytester.runpytest("-p", "no:cacheprovider", *opts, "-q")
    result.assert_outcomes(passed=code.count("\nasync def test_") + code.startswith("async def test_"))
