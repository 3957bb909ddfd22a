from multipark.cli.main import main

raise SystemExit(main())
