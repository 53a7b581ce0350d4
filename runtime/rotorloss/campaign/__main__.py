"""``python -m rotorloss.campaign ...`` = ``rotorloss campaign ...``."""
import sys

from .._start import install

install()   # SIGINT/SIGTERM answered before the imports below (rotorloss._start)

from .cli import main  # noqa: E402

sys.exit(main())
