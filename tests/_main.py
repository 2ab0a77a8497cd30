"""Run the ``formation`` command line in-process, as the console script does."""

from __future__ import annotations

import pytest

from formation.cli import main


def run_main(argv: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, str, str]:
    """``formation ARGV``: its exit code, stdout and stderr."""
    with pytest.raises(SystemExit) as ex:
        main(argv)
        raise SystemExit(0)
    out = capsys.readouterr()
    return ex.value.code or 0, out.out, out.err
