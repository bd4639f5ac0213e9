"""``python -m sysid``: the ``sysid`` console script (Ctrl-C: one line, exit 130; see sysid._entry)."""

from sysid._entry import main

if __name__ == "__main__":
    main()
