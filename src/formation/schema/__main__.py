"""``python -m formation.schema``: rewrite (``--check``: compare) the documents generated from the declarations."""

import sys

from formation.schema.docs import main

sys.exit(main())
