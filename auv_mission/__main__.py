"""``python -m auv_mission``: the same as the ``auv-mission`` command."""

import sys

from auv_mission.cli import main

sys.exit(main())
