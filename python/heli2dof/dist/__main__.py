from .archive import main

raise SystemExit(main(prog="heli2dof.dist"))
