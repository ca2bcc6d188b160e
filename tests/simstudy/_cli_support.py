"""What the command-line tests of simstudy share."""

from __future__ import annotations


def one_line_error(result, *parts: str) -> str:
    """The one error line of a failed CliRunner ``result`` (exit 1, no traceback), which must
    contain every one of ``parts``; a run's progress bar may stand before it."""
    assert result.exit_code == 1, result.output
    assert result.exception is None or isinstance(result.exception, SystemExit), result.output
    lines = [line for line in result.output.strip().splitlines() if "━" not in line]
    assert len(lines) == 1 and lines[0].startswith("error: "), result.output
    for part in parts:
        assert part in lines[0], result.output
    return lines[0]
