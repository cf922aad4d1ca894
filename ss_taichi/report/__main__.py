"""``python -m ss_taichi.report``."""

import sys

from ss_taichi.report import main

sys.exit(main())
