"""Shared piece of the tests that press Ctrl-C on a command run as a child process."""

import signal


def default_sigint() -> None:
    """``preexec_fn`` of such a child: SIGINT's default disposition, so that Python installs its KeyboardInterrupt
    handler even where the test process ignores SIGINT (an ignored signal is inherited across exec, and Python then
    installs none)."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)
