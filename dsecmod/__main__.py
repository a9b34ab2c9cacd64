"""`python -m dsecmod ...`, the same as `dsecmod ...`."""

import sys

from dsecmod.commands import main

sys.exit(main())
