"""`nkauto completion bash`: commands, bench subcommands and options complete in a real bash."""
from __future__ import annotations

import shutil
import subprocess

import pytest

from nkauto.cli import main


def _complete(script: str, words: list[str]) -> list[str]:
    line = " ".join(words)
    probe = (f'{script}\nCOMP_WORDS=({line}); COMP_CWORD={len(words) - 1}; _nkauto; '
             'printf "%s\\n" "${COMPREPLY[@]}"')
    out = subprocess.run(["bash", "-c", probe], capture_output=True, text=True, timeout=30, check=True).stdout
    return [w for w in out.splitlines() if w]


@pytest.mark.skipif(shutil.which("bash") is None, reason="no bash here")
def test_bash_completes_commands_bench_subcommands_and_options(capsys):
    assert main(["completion", "bash"]) == 0
    script = capsys.readouterr().out
    assert _complete(script, ["nkauto", "dry"]) == ["dry-run"]
    assert _complete(script, ["nkauto", "dry-run", "--se"]) == ["--seed"]
    assert "campaign" in _complete(script, ["nkauto", "bench", "ca"])
    assert "--rerun" in _complete(script, ["nkauto", "campaign", "--re"])
    assert _complete(script, ["nkauto", "validate", "missions/de"]) == []   # a file: bash's own
