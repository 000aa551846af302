import sys

from teleop_mj.sweep.command import main

sys.exit(main())
