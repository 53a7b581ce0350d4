"""``python -m rotorloss.campaign ...`` = ``rotorloss campaign ...``."""
import sys

from .cli import main

sys.exit(main())
