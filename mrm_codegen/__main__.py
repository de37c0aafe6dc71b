from mrm_codegen.cli import main

raise SystemExit(main())
