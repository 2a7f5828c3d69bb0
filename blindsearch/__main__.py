from blindsearch.cli import main

raise SystemExit(main())
