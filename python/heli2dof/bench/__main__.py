from .closed_loop import main

raise SystemExit(main())
