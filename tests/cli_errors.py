"""Shared check of the command lines' bad-argument contract (``python -m rr_env``, ``python -m expert``)."""

import pytest


def run_expecting_usage_error(main, argv, capsys) -> str:
    """Run ``main(argv)``; assert exit status 2, nothing on stdout and one error line on stderr; return that line."""
    with pytest.raises(SystemExit) as exc:
        raise SystemExit(main(argv))
    assert exc.value.code == 2
    captured = capsys.readouterr()
    err = captured.err.strip()
    assert captured.out == ""
    assert len(err.splitlines()) == 1, err
    assert "error" in err and "Traceback" not in err
    return err
