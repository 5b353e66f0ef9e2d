"""``python -m cst_bayes.cli``: the ``cst-bayes`` command."""

import sys

from cst_bayes.cli import main

sys.exit(main())
