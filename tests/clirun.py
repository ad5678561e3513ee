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
