"""The `heli2dof` command: `heli2dof scenarios ...` (the paper's scenarios, the report),
`heli2dof study SPEC.toml ...` (robustness studies on Dask), `heli2dof tune SPEC.toml ...` (robust
tuning of the gains on Dask), `heli2dof limit ...` (the physical limit of the tracking on the rig),
`heli2dof identify SPEC.toml ...` (the plant calibrated to a lab's records, on Dask) and `heli2dof ssp FILE.ssp ...` (run an SSP with our fixed-step master)."""

from __future__ import annotations

import sys

COMMANDS = {
    "scenarios": "run the paper's four scenarios through the FMUs and write the report (heli2dof scenarios --help)",
    "study": "a robustness study over the FMUs on Dask: Monte Carlo, maps, Sobol indices (heli2dof study --help)",
    "tune": "robust tuning of the controller's gains and options over the FMUs (heli2dof tune --help)",
    "limit": "the least tracking error any controller could reach on the rig (heli2dof limit --help)",
    "identify": "fit the plant's parameters to a lab's recorded experiments (heli2dof identify --help)",
    "ssp": "run an SSP of Co-Simulation FMUs with a fixed-step master (heli2dof ssp --help)",
}


def main(argv: list[str] | None = None) -> int:
    args = list(sys.argv[1:] if argv is None else argv)
    if not args or args[0] in ("-h", "--help"):
        print("usage: heli2dof COMMAND [ARGS]\n\ncommands:")
        for name, text in COMMANDS.items():
            print(f"  {name:<10} {text}")
        return 0 if args else 2
    cmd, rest = args[0], args[1:]
    if cmd == "scenarios":
        from .scenarios.job import main as scenarios

        return scenarios(rest, prog="heli2dof scenarios")
    if cmd == "study":
        from .study.cli import main as study

        return study(rest, prog="heli2dof study")
    if cmd == "tune":
        from .tune.cli import main as tune

        return tune(rest, prog="heli2dof tune")
    if cmd == "limit":
        from .limit.cli import main as limit

        return limit(rest, prog="heli2dof limit")
    if cmd == "identify":
        from .identify.cli import main as identify

        return identify(rest, prog="heli2dof identify")
    if cmd == "ssp":
        from .masters.sspmaster import main as ssp

        return ssp(rest, prog="heli2dof ssp")
    from .spec.validate import nearest

    print(f"heli2dof: unknown command {cmd!r}{nearest(cmd, COMMANDS)}; commands: {', '.join(COMMANDS)}", file=sys.stderr)
    return 2


if __name__ == "__main__":
    raise SystemExit(main())
