"""The README's examples run: the behaviour example passes the conformance checks."""

import re

from conftest import REPO

from behaviours import BEHAVIOURS, check_behaviour, get_behaviour


def test_the_readme_behaviour_example_is_a_conforming_behaviour():
    text = (REPO / "README.md").read_text()
    code = re.search(r"<!-- readme-example -->\n```python\n(.*?)```", text, re.S).group(1)
    if "avoid" not in BEHAVIOURS:
        exec(compile(code, "README.md", "exec"), {"__name__": "readme_example"})
    check_behaviour(get_behaviour("avoid"))
