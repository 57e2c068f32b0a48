"""``python -m controller.recording``: the recorder process (see :mod:`.recorder`)."""

import sys

from controller.recording.recorder import main

sys.exit(main())
