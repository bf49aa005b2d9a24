"""``python -m servoreduce ARGS`` is ``servoreduce ARGS``."""

import sys

from studies.cli import main

if __name__ == "__main__":
    sys.exit(main())
