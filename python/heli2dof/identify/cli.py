"""`heli2dof identify SPEC.toml --out DIR` (also `cargo xtask identify`): fit the plant's
parameters to a lab's recorded experiments, through the plant FMU, on Dask.

SPEC is a path, or the name of a shipped identification (example_rig: synthetic records of a rig
far from the paper's). Each record is cut into windows replayed through the plant FMU from their
own fitted starts (multiple shooting: the pitch is open-loop unstable and the yaw integrates);
scipy's least_squares fits every start of the multi-start on a local Dask cluster (or
--scheduler's), and a parametric bootstrap takes the encoders' bias off and gives the intervals.
Writes DIR/identify.md, identify.json, estimates.toml (a scenario variant `identified`),
identified.ssv, tune.toml and a figure per experiment, all or nothing. A bad spec,
record or argument is one line on stderr and exit status 2, before any work starts."""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path
from typing import TYPE_CHECKING, Callable

if TYPE_CHECKING:
    from .spec import IdentifySpec

Say = Callable[[str], None]

SHIPPED = Path(__file__).resolve().parent.parent / "identifications"


def parser(prog: str) -> argparse.ArgumentParser:
    from ..cmdline.args import OneLineParser
    from ..study.cli import add_cluster_arguments, add_fmu_arguments

    p = OneLineParser(prog=prog, description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("spec", help="identification spec (TOML), or a shipped one: "
                   + ", ".join(sorted(x.parent.name for x in SHIPPED.glob("*/identify.toml"))))
    p.add_argument("--out", type=Path, help="output folder (default: results/identify-SPECNAME, or design-SPECNAME)")
    p.add_argument("--design", action="store_true",
                   help="design the spec's [[design]] experiments instead: the records to expect, the controller "
                        "settings that make them, the intervals they would give, and the spec to identify them")
    add_cluster_arguments(p)
    add_fmu_arguments(p)
    return p


def resolve_spec(text: str) -> Path:
    """A spec path, or the name of a shipped identification (a folder with identify.toml and its
    records)."""
    from ..spec.validate import UsageError, nearest

    p = Path(text)
    if p.is_file() or p.suffix == ".toml" or "/" in text:
        return p
    shipped = SHIPPED / text / "identify.toml"
    if shipped.is_file():
        return shipped
    names = sorted(x.parent.name for x in SHIPPED.glob("*/identify.toml"))
    raise UsageError(f"spec {text!r}: no such file, and not a shipped identification{nearest(text, names)}; "
                     f"shipped: {', '.join(names)}")


def main(argv: list[str] | None = None, prog: str = "heli2dof identify") -> int:
    from ..spec.validate import UsageError

    args = parser(prog).parse_args(argv)
    t0 = time.time()

    def say(text: str) -> None:
        print(f"identify: {text} ({time.time() - t0:.1f} s)", file=sys.stderr, flush=True)

    try:
        from ..spec.validate import check_writable_dir, settable_variables
        from ..study.cli import check_cluster_arguments
        from ..study.execute import read_fmus
        from .spec import load

        check_cluster_arguments(args, "fits")
        path = resolve_spec(args.spec)
        fmus = read_fmus(args.fmu_dir)
        plant_fmu = args.fmu_dir / "Heli2DofPlant.fmu"
        plant = settable_variables(plant_fmu, "plant")
        controller = settable_variables(args.fmu_dir / "Heli2DofController.fmu", "controller")
        spec = load(path, plant, controller, designing=args.design)
        name = path.parent.name if path.name == "identify.toml" else path.stem
        out = args.out or Path("results") / f"{'design' if args.design else 'identify'}-{name}"
        check_writable_dir("--out", out)
    except UsageError as e:
        print(f"{prog}: {e}", file=sys.stderr)
        return 2
    nominal = {k: float(v.start) for k, v in plant.items() if v.type == "Real"}
    from ..cmdline.output import Staging
    from ..cmdline.signals import INTERRUPTED, terminate_as_interrupt
    from ..study.execute import FmuShipment, connect
    from .report import write
    from .run import identify

    if args.design:
        return design_main(spec, path, args.fmu_dir, nominal, out, say, prog, t0)

    say(f"{spec.title}: {len(spec.fitted)} fitted and {len(spec.validated)} validating experiments, "
        f"{len(spec.estimate)} parameters")
    cluster = None
    try:
        with terminate_as_interrupt(), Staging(out) as st:
            cluster = connect(args.scheduler, args.workers)
            say(f"on the {cluster.describe}")
            ship = FmuShipment(fmus)
            cluster.client.register_plugin(ship, name=ship.name)
            res = identify(spec, plant_fmu, nominal, cluster, ship, say)
            say("writing the report and the calibrated plant")
            write(st, res, plant_fmu, args.fmu_dir / "Heli2DofController.fmu", spec)
    except KeyboardInterrupt:
        print(f"\n{prog}: interrupted after {time.time() - t0:.1f} s; nothing was written to {out}/", file=sys.stderr)
        return INTERRUPTED
    finally:
        if cluster is not None:
            cluster.close()
    print(f"wrote {out}/identify.md, identify.json, estimates.toml, identified.ssv, tune.toml and "
          f"{len(spec.experiments)} figures in {time.time() - t0:.0f} s")
    print((out / "identify.md").read_text().split("\n## The experiments", 1)[0])
    return 0


def design_main(spec: "IdentifySpec", path: Path, fmu_dir: Path, nominal: dict[str, float], out: Path, say: "Say",
                prog: str, t0: float) -> int:
    """`--design`: the closed-loop runs and the expected Fisher matrix, in this process (a design
    is a few runs and one Jacobian)."""
    import heli2dof_native

    from ..cmdline.output import Staging
    from ..cmdline.signals import INTERRUPTED, terminate_as_interrupt
    from .design import design, write_design

    say(f"{spec.title}: designing {len(spec.designs)} experiments on the guess of the plant")
    try:
        with terminate_as_interrupt(), Staging(out) as st:
            engine = heli2dof_native.Engine(str(fmu_dir / "Heli2DofPlant.fmu"), str(fmu_dir / "Heli2DofController.fmu"))
            res = design(spec, fmu_dir / "Heli2DofPlant.fmu", engine, nominal, out)
            say("writing the design")
            write_design(st, res, path)
    except KeyboardInterrupt:
        print(f"\n{prog}: interrupted after {time.time() - t0:.1f} s; nothing was written to {out}/", file=sys.stderr)
        return INTERRUPTED
    print(f"wrote {out}/design.md, identify.toml, excite.toml and {len(res.runs)} records in {time.time() - t0:.0f} s")
    print((out / "design.md").read_text().split("\n## The experiments", 1)[0])
    return 0
