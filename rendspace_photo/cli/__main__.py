"""``python -m rendspace_photo.cli``: the ``rendspace`` command."""
import sys

from .main import main

sys.exit(main())
