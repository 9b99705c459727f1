"""`python -m riskland.cli`, as the console script `riskland`."""

from riskland.cli import main

raise SystemExit(main())
