"""``python -m pac_certify`` is the same as the ``pac-certify`` command."""

try:
    from .cli import main
except KeyboardInterrupt:  # Ctrl-C while the command line is being imported, before main()
    raise SystemExit(130) from None

status = main()
# CPython 3.11: a KeyboardInterrupt that once left an exec() or eval() of a string (Ctrl-C while
# a dataclass or a namedtuple is being defined, on import) leaves a flag that makes `python -m`
# die of SIGINT whatever the exit status main() returned (here 130 or 143, already reported);
# an exec() of a string that succeeds clears it.
exec("")
raise SystemExit(status)
