import sys

from teleop_mj.cli import main

sys.exit(main())
