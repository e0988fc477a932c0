"""Every Python block of the README runs as written (each in a fresh namespace, in order)."""

import re
from pathlib import Path

import pytest

README = Path(__file__).resolve().parents[1] / "README.md"
BLOCKS = re.findall(r"^```python\n(.*?)^```", README.read_text(), flags=re.S | re.M)
SCENE_COMMANDS = [
    line
    for block in re.findall(r"^```bash\n(.*?)^```", README.read_text(), flags=re.S | re.M)
    for line in block.splitlines()
    if line.startswith("pickstation scene --scenario-text")
]


def test_readme_has_python_examples():
    assert len(BLOCKS) >= 2


@pytest.mark.slow
@pytest.mark.parametrize("index", range(len(BLOCKS)))
def test_readme_python_block_runs(index, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    exec(compile(BLOCKS[index], f"README.md python block {index}", "exec"), {})


@pytest.mark.slow
@pytest.mark.parametrize("line", SCENE_COMMANDS)
def test_readme_scene_examples_run(line, tmp_path):
    """Each ``pickstation scene`` example of the README, run from the checkout's root (where
    the README's relative paths point), writes its scene."""
    import shlex
    import subprocess
    import sys

    args = shlex.split(line)[2:]
    out = tmp_path / "scene"
    proc = subprocess.run(
        [sys.executable, "-m", "station.cli", "scene", *args, "--out", str(out), "--no-replay"],
        capture_output=True,
        text=True,
        cwd=README.parent,
        timeout=600,
    )
    assert proc.returncode == 0, proc.stderr
    assert (out / "poses.json").is_file()


def test_readme_has_scene_examples():
    assert len(SCENE_COMMANDS) >= 3
