import sys

from nnbc.cli import main

sys.exit(main())
