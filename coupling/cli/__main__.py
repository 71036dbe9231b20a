"""``python -m coupling.cli``: the gears command."""
import sys

from coupling.cli.main import main

sys.exit(main())
