"""What the tests that signal a child process share."""

import signal


def interruptible() -> None:
    """In a child: Ctrl-C's SIGINT back to its default, which a shell running the tests in
    the background has set to be ignored (children inherit that, and Python then installs no
    KeyboardInterrupt), so the tests that send SIGINT test the program, not how it was run."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)
