import sys

from cobra_ppm.cli import main

sys.exit(main())
