import sys

from granular_fv.workflows.cli import main

sys.exit(main())
