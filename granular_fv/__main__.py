import sys

from granular_fv.cli import main

sys.exit(main())
