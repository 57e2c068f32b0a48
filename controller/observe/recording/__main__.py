"""``python -m controller.observe.recording``: the recorder process (see :mod:`.recorder`)."""

import sys

from controller.observe.recording.recorder import main

sys.exit(main())
