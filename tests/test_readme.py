"""Every command the README shows runs as written: each ``affordance`` line names a real subcommand, real
options and files that exist; each script and benchmark line names a real script and its real options; the
cheap commands are run (in-process, outputs in a temporary folder)."""

from __future__ import annotations

import re
import shlex
import sys
from pathlib import Path

import pytest
from click.testing import CliRunner

from affordance.cli import cli
from tests.conftest import REPO_ROOT, SHARED

README = REPO_ROOT / "README.md"
CHEAP = {"tools", "info", "export", "fit", "predictors", "score"}
"""Subcommands fast enough to run here on built-in tools and ToolWeb files (a second or two each)."""
NOT_OURS = ("prefect", "source", "dask")
"""Commands of other programs (Prefect's and Dask's CLIs, the shell) the README shows: that they are there is
checked, they are not run."""


def readme_commands() -> list[str]:
    """The shell commands of the README: lines of its ``bash`` blocks and its indented command lines, with
    continuations joined and comments dropped."""
    text = README.read_text()
    lines = []
    for block in re.findall(r"```bash\n(.*?)```", text, flags=re.S):
        lines += block.replace("\\\n", " ").splitlines()
    lines += [line.strip() for line in text.splitlines()
              if re.match(r"^    (PYTHONPATH=|AFFORDANCE_HOME=|OMP_NUM_THREADS=|\.venv/)", line)]
    commands = []
    for line in lines:
        words = shlex.split(line, comments=True)
        if words:
            commands.append(shlex.join(words))
    return commands


def _command_of(words: list[str]):
    """The click command an ``affordance ...`` line names, and the words after its name."""
    command, rest = cli, words[1:]
    while hasattr(command, "commands"):
        assert rest and rest[0] in command.commands, f"no such subcommand: {shlex.join(words)}"
        command, rest = command.commands[rest[0]], rest[1:]
    return command, rest


def _shared_paths(words: list[str]) -> list[str]:
    return [w.split("=", 1)[-1] for w in words if "../shared/" in w]


def test_the_readme_shows_the_usage_it_promises():
    commands = readme_commands()
    assert sum(c.startswith("affordance ") for c in commands) >= 30
    assert any(c.startswith("PYTHONPATH=. .venv/bin/python benchmarks/") for c in commands)


@pytest.mark.parametrize("line", readme_commands())
def test_a_readme_command_names_what_exists(line):
    words = shlex.split(line)
    while re.match(r"^[A-Z_]+=", words[0]):  # leading VAR=value settings
        words = words[1:]
    for path in _shared_paths(words):
        assert (REPO_ROOT / path).exists(), f"{path} does not exist ({line})"
    program = words[0]
    if program == "affordance":
        command, rest = _command_of(words)
        options = {opt for param in command.params for opt in param.opts + param.secondary_opts}
        options |= {"-h", "--help"}
        for word in rest:
            if word.startswith("--"):
                assert word.split("=")[0] in options, f"{command.name} has no option {word} ({line})"
    elif program in NOT_OURS:
        assert program != "prefect" or words[1] != "deploy" or (REPO_ROOT / "prefect.yaml").is_file()
        assert program == "source" or (Path(sys.executable).parent / program).is_file(), f"no {program} command"
    elif program.endswith("python"):
        assert (REPO_ROOT / program).parent.name == "bin" and program.startswith(".venv/")
        script = REPO_ROOT / words[1]
        assert script.is_file(), f"{words[1]} does not exist ({line})"
        source = script.read_text()
        for word in words[2:]:
            if word.startswith("--"):
                assert re.search(rf"add_argument\(\s*\"{re.escape(word)}\"", source), \
                    f"{words[1]} has no option {word} ({line})"
    else:  # ./quickstart.sh, ./test.sh, scripts/...
        script = REPO_ROOT / program
        assert script.is_file() and script.stat().st_mode & 0o111, f"{program} is not an executable script ({line})"


def _cheap(line: str) -> bool:
    """A command to run here: a cheap subcommand, and not a score of another task, which needs that task's
    predictor trained in the store first (tests/flows/test_task_pipeline.py trains one and scores with it)."""
    words = line.split()
    return words[0] == "affordance" and words[1] in CHEAP and not (words[1] == "score" and "--task" in words)


@pytest.mark.parametrize("line", [c for c in readme_commands() if _cheap(c)])
def test_a_cheap_readme_command_runs_as_written(line, tmp_path, monkeypatch, toolweb):
    monkeypatch.chdir(tmp_path)  # outputs (--out pencil.ply, ...) land here
    monkeypatch.setenv("AFFORDANCE_HOME", str(tmp_path / "store"))  # the default store, empty
    words = [w.replace("../shared/", f"{SHARED}/") for w in shlex.split(line)]
    result = CliRunner().invoke(cli, words[1:])
    assert result.exit_code == 0, (line, result.stderr, result.exception)
