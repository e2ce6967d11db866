from fepg.cli import main

raise SystemExit(main())
