import sys

from uncertain_objects.cli import main

sys.exit(main())
