"""``python -m formation`` runs the command line."""

import sys

try:
    from formation.cli import main
except KeyboardInterrupt:  # Ctrl-C while the package is still importing
    sys.stderr.write("formation: interrupted\n")
    sys.exit(130)

if __name__ == "__main__":  # not when a spawned worker re-imports this module
    main()
