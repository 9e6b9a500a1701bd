"""`python3 -m modelgen ...`: the same command line as the `modelgen` script."""
import sys

from modelgen.cli import main

sys.exit(main())
