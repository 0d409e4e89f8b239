"""One module per `isp` sub-command: ``add_parser(subparsers)`` and ``run(args)``."""
