"""``python -m pivot_gym``: the same as the ``pivot-gym`` console script."""

from pivot_gym.cli import main

raise SystemExit(main())
