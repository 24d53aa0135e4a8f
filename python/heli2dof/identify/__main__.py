from .cli import main

raise SystemExit(main(prog="python -m heli2dof.identify"))
