"""``python -m coupling.cli``: the gears command."""
import sys

from coupling.cli.commands import main

sys.exit(main())
