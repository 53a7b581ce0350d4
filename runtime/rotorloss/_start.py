"""The program's first lines: SIGINT and SIGTERM answered from the start.

``rotorloss`` (and ``python -m rotorloss.campaign``) enter here, not in
:mod:`rotorloss.cli`, whose imports (numpy among them) take 0.2-0.3 s: until
the command line's own handlers are installed (cli._signals), a signal gets
the one line and the exit code it gets later, instead of Python's
``KeyboardInterrupt`` traceback (SIGINT) or a silent death by the signal
(SIGTERM).  Nothing has been written yet at that point, so there is nothing
to clean up.  Only the standard library is imported before the handlers are.
"""
import os
import signal
import sys

# (the exit codes and lines of rotorloss.cli: 128 + the signal's number)
_EARLY = {signal.SIGINT: (128 + 2, b"rotorloss: interrupted (SIGINT)\n"),
          signal.SIGTERM: (128 + 15, b"rotorloss: terminated (SIGTERM)\n")}


def _early(signum, frame):
    code, line = _EARLY[signum]
    try:
        os.write(2, line)
    except OSError:   # (a closed stderr says nothing)
        pass
    os._exit(code)


def install():
    """The early handlers (SIGINT kept ignored when the job was started so).
    SIGINT's first: once SIGTERM is caught (what can be seen from outside:
    Python itself catches SIGINT from the start), both are this module's."""
    if signal.getsignal(signal.SIGINT) is not signal.SIG_IGN:
        signal.signal(signal.SIGINT, _early)
    signal.signal(signal.SIGTERM, _early)


def main():
    """The console script ``rotorloss``: rotorloss.cli.main with early handlers."""
    install()
    from .cli import main as cli_main
    return cli_main()


if __name__ == "__main__":  # pragma: no cover - the console script calls main()
    sys.exit(main())
