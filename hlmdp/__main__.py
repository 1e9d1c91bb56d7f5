from hlmdp.cli import main

raise SystemExit(main())
