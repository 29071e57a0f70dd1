"""The repository keeps its promises: README commands, CI script, no copied SRV-1 data."""

import re
import subprocess

from conftest import REPO


def _block(marker: str) -> str:
    text = (REPO / "README.md").read_text()
    m = re.search(re.escape(marker) + r"\s*```sh\n(.*?)\n```", text, re.S)
    assert m, f"README.md has no command after {marker}"
    return m.group(1).strip()


def test_readme_has_both_commands():
    assert "cachecons" in _block("<!-- main-command -->")
    assert "pytest" in _block("<!-- test-command -->")


def test_ci_runs_the_readme_test_command():
    ci = (REPO / ".ci" / "run").read_text()
    assert "<!-- test-command -->" in ci  # it reads the command from the README
    assert "-eq 5" in ci


def test_no_srv1_data_is_committed():
    r = subprocess.run(["git", "ls-files"], cwd=REPO, capture_output=True, text=True, check=False)
    if r.returncode != 0:
        return  # not a git checkout (an sdist): nothing to check
    bad = [
        f
        for f in r.stdout.splitlines()
        if re.search(r"(phase[12]_\d+x\d+\.csv|grid_\d+x\d+\.jpg|gripper(Body|Hole)_)", f)
    ]
    assert bad == []
