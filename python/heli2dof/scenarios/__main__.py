from .job import main

raise SystemExit(main(prog="heli2dof.scenarios"))
