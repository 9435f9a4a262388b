import sys

from o3dface.cli import main

sys.exit(main())
