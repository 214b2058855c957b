"""Docs that stay true: every `trustmarl ...` command line in the README's code blocks (and docs/*.md's)
is one the CLI accepts: its subcommand exists and its options and arguments parse.

Parse only: each line goes through click's own parsing of the typer app (typer's vendored click) (`make_context`, with types,
choices and required arguments checked), and no command callback runs (they are replaced by one that
fails the test), so nothing is simulated and nothing is written.

A command line is a line of a shell code block (no language, bash, sh, console, ...) whose command word
is `trustmarl` or a path ending in `/trustmarl` (`.venv/bin/trustmarl`), after a `$ ` prompt, `VAR=value`
prefixes and `env`/`time`/`nice` wrappers; backslash continuations are joined and `# comments` dropped.
`docker run ... trustmarl ARGS` counts too (the image's entry point is `trustmarl`), unless it names
another `--entrypoint`. In a block with `$ ` prompts only the prompted lines are commands (the rest is
output).
"""

from __future__ import annotations

import contextlib
import io
import re
import shlex
import sys
from dataclasses import dataclass
from pathlib import Path

import pytest
import typer

from trustmarl_cli.cli import app

ROOT = Path(__file__).resolve().parent.parent
DOCS = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
MIN_README_COMMANDS = 6  # the README's CLI section alone shows eight; an empty extraction must fail
SHELL_LANGUAGES = {"", "bash", "sh", "shell", "console", "zsh", "shell-session", "sh-session", "text"}
COMMAND_SEPARATORS = {";", "&&", "||", "|", "&"}
REDIRECTIONS = {">", ">>", "<", ">&", "&>", "<<", "<<<", ">|"}
WRAPPERS = {"env", "time", "nice", "command", "exec", "sudo"}
ENV_ASSIGNMENT = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*=")
FENCE = re.compile(r"^\s*(```+|~~~+)\s*([\w+-]*)")
# The click that typer parses with: its own vendored copy since typer 0.24, reached through a public name.
CLICK_ERRORS = sys.modules[typer.BadParameter.__module__]


@dataclass(frozen=True)
class DocCommand:
    """One `trustmarl` invocation found in a Markdown file: where it is, its text, its arguments."""

    source: str  # "README.md:40"
    text: str  # the simple command as the shell reads it (continuations joined, comment dropped)
    args: tuple[str, ...]  # what follows `trustmarl`


def _logical_lines(block: list[tuple[int, str]]) -> list[tuple[int, str]]:
    """Join backslash continuations; each logical line keeps the number of its first physical line."""
    out: list[tuple[int, str]] = []
    pending: tuple[int, str] | None = None
    for number, line in block:
        if pending is not None:
            number, line = pending[0], pending[1] + " " + line.lstrip()
            pending = None
        if line.rstrip().endswith("\\"):
            pending = (number, line.rstrip()[:-1])
            continue
        out.append((number, line))
    if pending is not None:
        out.append(pending)
    return out


def _words(line: str) -> list[str]:
    """Shell words of one line, `# comments` dropped, operators (`&&`, `|`, `;`, `>`) as their own words."""
    line = re.sub(r"(?<![\w./-])\d+(?=[<>])", "", line)  # the fd of `2>&1`, `2>log`
    lexer = shlex.shlex(line, posix=True, punctuation_chars=True)
    lexer.whitespace_split = True
    lexer.commenters = "#"
    try:
        return list(lexer)
    except ValueError:  # an unbalanced quote: not a command this test can read; take it word by word
        return line.split("#", 1)[0].split()


def _simple_commands(words: list[str]) -> list[list[str]]:
    """Split at `;`, `&&`, `||`, `|`, `&`, dropping redirections and their targets."""
    commands: list[list[str]] = [[]]
    skip_next = False
    for word in words:
        if skip_next:
            skip_next = False
        elif word in COMMAND_SEPARATORS:
            commands.append([])
        elif word in REDIRECTIONS:
            skip_next = True
        else:
            commands[-1].append(word)
    return [command for command in commands if command]


def _is_trustmarl(word: str) -> bool:
    return word == "trustmarl" or word.endswith("/trustmarl")


def _trustmarl_args(command: list[str]) -> list[str] | None:
    """The arguments of a `trustmarl` invocation, or None when this simple command is not one."""
    index = 0
    while index < len(command) and ENV_ASSIGNMENT.match(command[index]):
        index += 1
    while index < len(command) and command[index] in WRAPPERS:
        wrapper = command[index]
        index += 1
        while index < len(command) and (command[index].startswith("-") or ENV_ASSIGNMENT.match(command[index])):
            takes_value = wrapper == "nice" and command[index] == "-n"
            index += 2 if takes_value else 1
    if index >= len(command):
        return None
    if _is_trustmarl(command[index]):
        return command[index + 1:]
    if command[index] == "docker" and command[index + 1:index + 2] == ["run"]:
        rest = command[index + 2:]
        if any(word == "--entrypoint" or word.startswith("--entrypoint=") for word in rest):
            return None
        for position, word in enumerate(rest):
            if (word == "trustmarl" or word.startswith("trustmarl:")) and rest[position - 1:position] != ["--name"]:
                return rest[position + 1:]
    return None


def extract_commands(text: str, name: str) -> list[DocCommand]:
    """Every `trustmarl` invocation in the shell code blocks of a Markdown text."""
    found: list[DocCommand] = []
    block: list[tuple[int, str]] | None = None
    fence = ""
    language = ""
    for number, line in enumerate(text.splitlines(), start=1):
        match = FENCE.match(line)
        if block is None:
            if match:
                block, fence, language = [], match.group(1), match.group(2).lower()
            continue
        if match and line.strip().startswith(fence[0] * len(fence)) and not match.group(2):
            if language in SHELL_LANGUAGES:
                found.extend(_commands_of_block(block, name, prompted_only=language == "console"))
            block = None
            continue
        block.append((number, line))
    return found


def _commands_of_block(block: list[tuple[int, str]], name: str, prompted_only: bool) -> list[DocCommand]:
    prompted_only = prompted_only or any(line.lstrip().startswith("$ ") for _, line in block)
    found = []
    for number, line in _logical_lines(block):
        stripped = line.strip()
        if stripped.startswith("$ "):
            stripped = stripped[2:]
        elif prompted_only:
            continue
        for command in _simple_commands(_words(stripped)):
            args = _trustmarl_args(command)
            if args is not None:
                found.append(DocCommand(f"{name}:{number}", shlex.join(command), tuple(args)))
    return found


def _must_not_run(*_args, **_kwargs):
    raise AssertionError("a documented command was run: the check must only parse")


def parse_error(args: list[str] | tuple[str, ...]) -> str | None:
    """Why the CLI refuses these arguments (click's message), or None when it accepts them.

    Mirrors click's `Group.invoke` up to the point where a command would run: the root options, the
    subcommand's resolution (nested groups too), then the subcommand's `make_context`, which converts
    every value and checks choices and required arguments. The callbacks are swapped for one that fails,
    and what `--help` or `--version` print is swallowed.
    """
    command = typer.main.get_command(app)
    args = list(args)
    name = "trustmarl"
    parent = None
    sink = io.StringIO()
    try:
        with contextlib.redirect_stdout(sink), contextlib.redirect_stderr(sink):
            while True:
                command.callback = _must_not_run
                ctx = command.make_context(name, list(args), parent=parent, resilient_parsing=False)
                if not hasattr(command, "resolve_command"):  # not a group
                    return None
                rest = [*getattr(ctx, "_protected_args", []), *ctx.args]
                if not rest:
                    if command.invoke_without_command:
                        return None
                    ctx.fail("Missing command.")
                name, sub, args = command.resolve_command(ctx, rest)
                assert sub is not None
                command, parent = sub, ctx
    except CLICK_ERRORS.NoArgsIsHelpError:
        return None  # bare `trustmarl`: prints the help, as documented
    except typer.Exit as exc:  # --help, --version (typer's click raises typer's Exit)
        return None if exc.exit_code == 0 else f"exits {exc.exit_code} while parsing"
    except CLICK_ERRORS.ClickException as exc:  # UsageError and its kin: no such option/command, bad value
        return exc.format_message()


def documented_commands() -> list[DocCommand]:
    commands = []
    for path in DOCS:
        commands.extend(extract_commands(path.read_text(encoding="utf-8"), str(path.relative_to(ROOT))))
    return commands


COMMANDS = documented_commands()


@pytest.mark.parametrize("command", COMMANDS, ids=[command.source for command in COMMANDS])
def test_a_documented_command_parses(command):
    error = parse_error(command.args)
    assert error is None, f"{command.source}: `{command.text}` is refused by the CLI: {error}"


def test_the_readme_has_commands_to_check():
    readme = [command for command in COMMANDS if command.source.startswith("README.md:")]
    assert len(readme) >= MIN_README_COMMANDS, (
        f"only {len(readme)} `trustmarl` command lines found in README.md's code blocks "
        f"(at least {MIN_README_COMMANDS} expected): the extraction or the README broke")


def test_the_readme_shows_every_subcommand():
    root = typer.main.get_command(app)
    subcommands = set(root.list_commands(root.context_class(root)))
    shown = {command.args[0] for command in COMMANDS
             if command.source.startswith("README.md:") and command.args and not command.args[0].startswith("-")}
    assert subcommands <= shown, f"README.md's code blocks show no `trustmarl {' / '.join(sorted(subcommands - shown))}`"


def test_checking_every_documented_command_writes_nothing(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    for command in COMMANDS:
        parse_error(command.args)
    assert list(tmp_path.iterdir()) == []


# The checker itself, on made-up README text: it must refuse what a user's shell would refuse.

FAKE_README = """\
# Title

Some prose with `trustmarl run MATRIX` inline (not a code block: not checked).

```bash
$ trustmarl run experiments/quick.yaml --jbos 2
```

```bash
.venv/bin/trustmarl run experiments/quick.yaml \\
    --jobs 2 --dry-run   # a comment
TRUSTMARL_SCHEDULER=tcp://h:8786 trustmarl verify results/quick && trustmarl report results/quick
trustmarl evaluate results/quick
trustmarl run experiments/quick.yaml --jobs two
nice -n 19 trustmarl methods
docker run --rm -v "$PWD/results:/work/results" trustmarl report results/quick --out x
docker run --rm --entrypoint dask trustmarl worker tcp://HOST:8786
make demo
```

```yaml
methods: [human]   # see `trustmarl methods`
```

```console
$ trustmarl --version
trustmarl 0.0.0
```
"""


def _fake():
    return {command.source: command for command in extract_commands(FAKE_README, "FAKE.md")}


def test_the_extraction_finds_each_invocation_with_its_line():
    found = _fake()
    assert {source: list(command.args) for source, command in found.items()} == {
        "FAKE.md:6": ["run", "experiments/quick.yaml", "--jbos", "2"],
        "FAKE.md:10": ["run", "experiments/quick.yaml", "--jobs", "2", "--dry-run"],
        "FAKE.md:12": ["report", "results/quick"],  # line 12 holds two: the later one wins this dict
        "FAKE.md:13": ["evaluate", "results/quick"],
        "FAKE.md:14": ["run", "experiments/quick.yaml", "--jobs", "two"],
        "FAKE.md:15": ["methods"],
        "FAKE.md:16": ["report", "results/quick", "--out", "x"],
        "FAKE.md:26": ["--version"],
    }
    assert len(extract_commands(FAKE_README, "FAKE.md")) == 9  # the verify before `&&` is the ninth


def test_a_misspelt_option_is_refused_naming_the_option():
    error = parse_error(_fake()["FAKE.md:6"].args)
    assert error is not None and "--jbos" in error


def test_an_unknown_subcommand_is_refused_naming_it():
    error = parse_error(_fake()["FAKE.md:13"].args)
    assert error is not None and "evaluate" in error


def test_a_value_of_the_wrong_type_is_refused():
    error = parse_error(_fake()["FAKE.md:14"].args)
    assert error is not None and "--jobs" in error and "integer" in error


def test_a_missing_argument_and_an_unknown_root_option_are_refused():
    assert parse_error(["run"]) is not None  # MATRIX is required
    assert parse_error(["--version-typo"]) is not None


def test_good_lines_are_accepted():
    found = _fake()
    for source in ("FAKE.md:10", "FAKE.md:12", "FAKE.md:15", "FAKE.md:16", "FAKE.md:26"):
        assert parse_error(found[source].args) is None, source
    assert parse_error(["run", "--help"]) is None
    assert parse_error([]) is None


def test_the_failure_message_names_the_line():
    command = _fake()["FAKE.md:6"]
    with pytest.raises(AssertionError, match=r"FAKE\.md:6: `trustmarl run experiments/quick.yaml --jbos 2`"):
        test_a_documented_command_parses(command)
