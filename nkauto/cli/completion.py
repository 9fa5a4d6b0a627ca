"""``nkauto completion bash``: a shell completion script made from the command line itself.

Every command, ``bench`` subcommand and option (plugins' commands included) is taken from the
argparse parser, so the script is as current as the installed plugins when it was made.
Positional arguments complete as file names.
"""
from __future__ import annotations

import argparse
from typing import Any

from nkauto.contract.roles import Commands


def _subcommands(parser: argparse.ArgumentParser) -> dict[str, argparse.ArgumentParser]:
    for action in parser._actions:   # argparse keeps its subparsers here and nowhere public
        if isinstance(action, argparse._SubParsersAction):
            return dict(action.choices)
    return {}


def _options(parser: argparse.ArgumentParser) -> list[str]:
    return sorted(o for action in parser._actions for o in action.option_strings)


def bash_script(parser: argparse.ArgumentParser) -> str:
    """The bash completion function for ``parser`` (zsh: after ``autoload bashcompinit; bashcompinit``)."""
    commands = _subcommands(parser)
    cases = []
    for name, sub in sorted(commands.items()):
        nested = _subcommands(sub)
        if nested:
            inner = " ".join(f'{n}) words="{" ".join(_options(p))}";;' for n, p in sorted(nested.items()))
            cases.append(f'    {name}) if [[ $COMP_CWORD -eq 2 ]]; then words="{" ".join(sorted(nested))}"; '
                         f'else case "${{COMP_WORDS[2]}}" in {inner} esac; fi;;')
        else:
            cases.append(f'    {name}) words="{" ".join(_options(sub))}";;')
    top = " ".join(sorted(commands) + _options(parser))
    return "\n".join([
        "# nkauto bash completion: eval \"$(nkauto completion bash)\" (in ~/.bashrc to keep it)",
        "_nkauto() {",
        '  local cur="${COMP_WORDS[COMP_CWORD]}" words=""',
        "  if [[ $COMP_CWORD -eq 1 ]]; then",
        f'    words="{top}"',
        "  else",
        '    case "${COMP_WORDS[1]}" in',
        *cases,
        "    esac",
        "  fi",
        '  if [[ $COMP_CWORD -eq 1 || $cur == -* ]] || [[ ${COMP_WORDS[1]} == bench && $COMP_CWORD -eq 2 ]]; then',
        '    COMPREPLY=($(compgen -W "$words" -- "$cur"))',
        "  else",
        "    COMPREPLY=()   # a file name: bash's own completion (-o default)",
        "  fi",
        "}",
        "complete -o default -F _nkauto nkauto",
        "",
    ])


def cmd_completion(args: Any) -> int:
    from nkauto.cli import build_parser

    print(bash_script(build_parser()), end="")
    return 0


def add_commands(commands: Commands) -> None:
    p = commands.add("completion", "print a shell completion script (bash; zsh with bashcompinit)", cmd_completion)
    p.add_argument("shell", choices=["bash", "zsh"], help="zsh: run 'autoload -U bashcompinit; bashcompinit' first")
