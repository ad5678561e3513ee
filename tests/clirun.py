"""Running the ``vpcro`` command in the test's own process."""

from __future__ import annotations


def run_cli(capsys, *argv) -> tuple[int, str, str]:
    """Run ``vpcro ARGV`` as its entry point does: (exit status, stdout, stderr)."""
    from vpcro.cli.main import main

    try:
        main([str(a) for a in argv])
        code = 0
    except SystemExit as exc:
        code = exc.code or 0
    out, err = capsys.readouterr()
    return code, out, err


def one_line_error(code: int, err: str, needle: str) -> str:
    """Assert that a command failed as a usage error should (exit 2, one line on stderr that
    starts ``vpcro: error:`` and says ``needle``, no traceback); the line."""
    assert code == 2, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("vpcro: error:"), err
    assert needle in lines[0], lines[0]
    assert "Traceback" not in err
    return lines[0]
