"""HeliClosedLoop.ssp: both FMUs, their connections, parameter sets for the four scenarios and both
laws, a default experiment, and the org.openmodelica annotation that makes OMSimulator pick its
fixed-step master (it refuses an SSP without one).

Every component input has a source: the feedback signals come from the other FMU, and the
inputs the closed loop does not use (the plant's external disturbance `d_theta`, `d_psi`, the
controller's external reference `*_ref`) come from inputs of the system itself, which stay 0
unless the user drives them. An SSP master therefore never has to guess a value for an
unconnected input (fmpy's, given one, wires it to whatever connection it resolved last)."""

from __future__ import annotations

import zipfile
from pathlib import Path
from typing import Any
from xml.sax.saxutils import quoteattr

from fmpy import read_model_description

from ..spec.config import runs
from ..masters.cosim import CONTROLLER_ID, MEASURED, PLANT_ID, SENSORS

NS = (
    'xmlns:ssc="http://ssp-standard.org/SSP1/SystemStructureCommon" '
    'xmlns:ssd="http://ssp-standard.org/SSP1/SystemStructureDescription" '
    'xmlns:ssv="http://ssp-standard.org/SSP1/SystemStructureParameterValues" '
    'xmlns:oms="https://raw.githubusercontent.com/OpenModelica/OMSimulator/master/schema/oms.xsd"'
)
FEEDBACK = [("plant", m, "controller", n) for m, n in zip(SENSORS, MEASURED)] + [("controller", n, "plant", n) for n in ("Vp", "Vy")]
COMPONENTS = (("plant", PLANT_ID), ("controller", CONTROLLER_ID))
BASE_UNITS = ("kg", "m", "s", "A", "K", "mol", "cd", "rad")
ZIP_TIME = (1980, 1, 1, 0, 0, 0)


def _unit(v: Any) -> str | None:
    return v.unit or (v.declaredType.unit if v.declaredType is not None else None)


def system_inputs(mds: dict[str, Any]) -> list[tuple[str, str, str | None]]:
    """(component, input, unit) for every component input that no FMU feeds."""
    fed = {(c, n) for _, _, c, n in FEEDBACK}
    return [(comp, v.name, _unit(v)) for comp, md in mds.items() for v in md.modelVariables
            if v.causality == "input" and (comp, v.name) not in fed]


def _connector(name: str, kind: str, unit: str | None) -> str:
    real = f"<ssc:Real unit={quoteattr(unit)}/>" if unit else "<ssc:Real/>"
    return f'<ssd:Connector name={quoteattr(name)} kind="{kind}">{real}</ssd:Connector>'


def _units(mds: dict[str, Any], used: set[str]) -> str:
    defs: dict[str, str] = {}
    for md in mds.values():
        for u in md.unitDefinitions:
            if u.name in used and u.name not in defs:
                b = u.baseUnit
                attrs = " ".join(f'{k}="{getattr(b, k)}"' for k in BASE_UNITS if b is not None and getattr(b, k))
                if b is not None and b.factor != 1.0:
                    attrs += f' factor="{b.factor!r}"'
                if b is not None and b.offset != 0.0:
                    attrs += f' offset="{b.offset!r}"'
                defs[u.name] = f"<ssc:Unit name={quoteattr(u.name)}><ssc:BaseUnit {attrs}/></ssc:Unit>"
    return "\n    ".join(defs[k] for k in sorted(defs))


def ssd(mds: dict[str, Any], step: float, stop: float, component_sets: dict[str, dict[str, Any]] | None = None) -> str:
    """The SSD. Without `component_sets`: HeliClosedLoop.ssp's, every component input fed (the
    unused ones from inputs of the system), one set bound on the system. With them (set name ->
    "component.variable" -> value): HeliClosedLoop_ecos.ssp's, for Ecos, whose reader requires a
    startElement on every connection and takes parameter sets from the components' bindings,
    by name: only the connected connectors are declared (no system inputs, nothing unconnected
    for fmpy to mis-wire), and each component binds every set inline."""
    ecos = component_sets is not None
    ext = [] if ecos else system_inputs(mds)
    wired = {(a, b) for a, b, _, _ in FEEDBACK} | {(c, d) for _, _, c, d in FEEDBACK}
    used: set[str] = set()
    comps = []
    for comp, fmu_id in COMPONENTS:
        conns = []
        for v in mds[comp].modelVariables:
            if v.causality in ("input", "output") and (not ecos or (comp, v.name) in wired):
                u = _unit(v)
                if u:
                    used.add(u)
                conns.append(_connector(v.name, v.causality, u))
        bindings = _component_bindings(comp, mds, component_sets) if component_sets is not None else ""
        comps.append(f"""      <ssd:Component name="{comp}" type="application/x-fmu-sharedlibrary" source="resources/{fmu_id}.fmu">
        <ssd:Connectors>
          {chr(10).join('          ' + c for c in conns).lstrip()}
        </ssd:Connectors>{bindings}
      </ssd:Component>""")
    sys_conns = "\n      ".join(_connector(n, "input", u) for _, n, u in ext)
    links = [f'<ssd:Connection startElement="{a}" startConnector="{b}" endElement="{c}" endConnector="{d}"/>'
             for a, b, c, d in FEEDBACK]
    links += [f'<ssd:Connection startConnector="{n}" endElement="{c}" endConnector="{n}"/>' for c, n, _ in ext]
    system_parts = "" if ecos else f"""
    <ssd:Connectors>
      {sys_conns}
    </ssd:Connectors>
    <ssd:ParameterBindings>
      <ssd:ParameterBinding source="resources/S1.ssv"/>
    </ssd:ParameterBindings>"""
    what = (f"for Ecos: parameter sets {', '.join(sorted(component_sets or {}))} bound on each component, by name "
            "(ecos simulate --parameterSet); the sets that choose an FMI 2.0 Enumeration (the SMC law, the rig's rate "
            "filter) are left out, since Ecos 0.7.2 cannot set one" if ecos else
            "parameter sets S1..S4 (SRASMC) and S1_smc..S4_smc in resources/")
    units = _units(mds, used)
    return f"""<?xml version="1.0" encoding="UTF-8"?>
<ssd:SystemStructureDescription {NS} version="1.0" name="HeliClosedLoop">
  <ssd:System name="HeliClosedLoop" description="2-DOF helicopter plant (eq. 1) under SRASMC (eq. 11) or SMC (eq. 4); {what}">{system_parts}
    <ssd:Elements>
{chr(10).join(comps)}
    </ssd:Elements>
    <ssd:Connections>
      {chr(10).join('      ' + c for c in links).lstrip()}
    </ssd:Connections>
    <ssd:Annotations>
      <ssc:Annotation type="org.openmodelica">
        <oms:Annotations>
          <oms:SimulationInformation>
            <oms:FixedStepMaster description="oms-ma" stepSize="{step!r}" absoluteTolerance="1e-10" relativeTolerance="1e-10"/>
          </oms:SimulationInformation>
        </oms:Annotations>
      </ssc:Annotation>
    </ssd:Annotations>
  </ssd:System>
  <ssd:Units>
    {units}
  </ssd:Units>
  <ssd:DefaultExperiment startTime="0" stopTime="{stop!r}">
    <ssd:Annotations>
      <ssc:Annotation type="org.openmodelica">
        <oms:Annotations>
          <oms:SimulationInformation resultFile="HeliClosedLoop_res.mat" loggingInterval="0" bufferSize="10"/>
        </oms:Annotations>
      </ssc:Annotation>
    </ssd:Annotations>
  </ssd:DefaultExperiment>
</ssd:SystemStructureDescription>
"""


def _ssv_value(v: Any, value: Any) -> str:
    if v.type == "Real":
        return f'<ssv:Real value="{float(value)!r}"/>'
    if v.type == "Boolean":
        return f'<ssv:Boolean value="{"true" if value else "false"}"/>'
    if v.type == "Enumeration" and isinstance(value, str):
        value = {i.name: int(i.value) for i in v.declaredType.items}[value]
    # Enumerations as their integer value: what the FMI API takes, and what fmpy's master sets.
    return f'<ssv:Integer value="{int(value)}"/>'


def _parameters(mds: dict[str, Any], values: dict[str, Any], component: str | None = None) -> list[str]:
    """`<ssv:Parameter>`s of `values` ("component.variable" -> value); with `component`, only
    that component's, named as the component sees them."""
    variables = {f"{c}.{v.name}": v for c, md in mds.items() for v in md.modelVariables}
    out = []
    for k, v in values.items():
        comp, _, name = k.partition(".")
        if component is None or comp == component:
            out.append(f"<ssv:Parameter name={quoteattr(k if component is None else name)}>{_ssv_value(variables[k], v)}</ssv:Parameter>")
    return out


def _component_bindings(comp: str, mds: dict[str, Any], sets: dict[str, dict[str, Any]]) -> str:
    body = "".join(f"""
          <ssd:ParameterBinding>
            <ssd:ParameterValues>
              <ssv:ParameterSet version="1.0" name={quoteattr(name)}>
                <ssv:Parameters>
                  {(chr(10) + '                  ').join(_parameters(mds, values, comp))}
                </ssv:Parameters>
              </ssv:ParameterSet>
            </ssd:ParameterValues>
          </ssd:ParameterBinding>""" for name, values in sorted(sets.items()))
    return f"\n        <ssd:ParameterBindings>{body}\n        </ssd:ParameterBindings>"


def parameter_set(name: str, mds: dict[str, Any], values: dict[str, Any]) -> str:
    """`values` maps "component.variable" to a value."""
    params = "\n    ".join(_parameters(mds, values))
    return (f'<?xml version="1.0" encoding="UTF-8"?>\n<ssv:ParameterSet {NS} version="1.0" name={quoteattr(name)}>\n'
            f"  <ssv:Parameters>\n    {params}\n  </ssv:Parameters>\n</ssv:ParameterSet>\n")


# The rig preset, and the controller compensating it (issue 31: a lab loads it as a parameter set).
PRESETS = ("laboratory_rig", "laboratory_rig_compensation")


def is_tuned(variant: str) -> bool:
    """A variant `heli2dof tune` wrote (tuned.toml): its settings are what users take away."""
    return variant.removesuffix("_smc").endswith("_tuned") or variant.removesuffix("_smc") in ("tuned", "tuned_gains")


def scenario_sets(data: dict[str, Any]) -> dict[str, Any]:
    """One parameter set per paper scenario and law: `S1` (SRASMC), `S1_smc`, ...; the same on
    the laboratory rig preset, `S1_laboratory_rig`, `S1_laboratory_rig_smc`, ..., with the
    controller compensating it, `S1_laboratory_rig_compensation`, ..., and on every
    tuned variant of the scenario files (`S1_laboratory_rig_tuned`, `S1_laboratory_rig_tuned_smc`, ...); with the step and stop
    time of the scenarios' runs."""
    specs = runs(data, None, None, False)
    presets = [p for p in PRESETS if p in data.get("variant", {})]
    presets += [v for v in data.get("variant", {}) if is_tuned(v) and v not in presets]
    rig = [s for s in runs(data, None, None, True, presets) if s.variant] if presets else []
    # A tuned SMC variant names its law already (`laboratory_rig_tuned_smc`): S1_laboratory_rig_tuned_smc.
    name = lambda s: s.scenario + (f"_{s.variant}" if s.variant else "") + (  # noqa: E731
        "" if s.law == "srasmc" or s.variant.endswith("_smc") else "_smc")
    return {"specs": {name(s): s for s in specs + rig},
            "step": specs[0].step if specs else 1e-3, "stop": specs[0].stop_time if specs else 10.0}


def values_of(spec: Any, plant_md: Any) -> dict[str, Any]:
    start = {v.name: float(v.start) for v in plant_md.modelVariables if v.type == "Real" and v.start is not None}
    values: dict[str, Any] = {f"plant.{k}": v for k, v in spec.plant_values(start).items()}
    values.update({f"controller.{k}": v for k, v in spec.controller.items()})
    values["controller.law"] = spec.law
    return values


def ecos_sets(mds: dict[str, Any], values: dict[str, dict[str, Any]]) -> tuple[dict[str, dict[str, Any]], list[str]]:
    """The sets Ecos can run as they are meant, and the names of those it cannot. Ecos 0.7.2 has
    no FMI 2.0 Enumeration variables: it says "No variable named 'law' of type int" and runs on
    with the FMU's start value, so a set that chooses the SMC law or the rig's rate filter would
    silently run something else. Those sets are left out; in the others, the Enumeration values
    are the start values, and are not bound (Ecos would only warn)."""
    enums = {f"{c}.{v.name}": v for c, md in mds.items() for v in md.modelVariables if v.type == "Enumeration"}

    def start(k: str) -> int:
        v = enums[k]
        return int(v.start) if str(v.start).lstrip("-").isdigit() else {
            i.name: int(i.value) for i in v.declaredType.items}[str(v.start)]

    def code(k: str, x: Any) -> int:
        return {i.name: int(i.value) for i in enums[k].declaredType.items}[x] if isinstance(x, str) else int(x)

    kept, left = {}, []
    for name, vals in values.items():
        if any(k in enums and code(k, x) != start(k) for k, x in vals.items()):
            left.append(name)
        else:
            kept[name] = {k: x for k, x in vals.items() if k not in enums}
    return kept, sorted(left)


def build(fmu_dir: Path, out: Path, sets: dict[str, Any], ecos: bool = False) -> list[str]:
    """HeliClosedLoop.ssp, or with `ecos` HeliClosedLoop_ecos.ssp (the same FMUs, the sets Ecos
    can run bound on the components instead of in .ssv files; see `ssd` and `ecos_sets`).
    Returns the names of the sets left out."""
    mds = {comp: read_model_description(str(fmu_dir / f"{fid}.fmu"), validate=False) for comp, fid in COMPONENTS}
    values = {name: values_of(spec, mds["plant"]) for name, spec in sets["specs"].items()}
    left: list[str] = []
    if ecos:
        values, left = ecos_sets(mds, values)
    text = ssd(mds, sets["step"], sets["stop"], values if ecos else None)
    bodies = {} if ecos else {name: parameter_set(name, mds, v) for name, v in values.items()}
    tmp = out.with_suffix(".tmp")
    with zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as z:
        z.writestr(zipfile.ZipInfo("SystemStructure.ssd", ZIP_TIME), text)
        for _, fid in COMPONENTS:
            z.writestr(zipfile.ZipInfo(f"resources/{fid}.fmu", ZIP_TIME), (fmu_dir / f"{fid}.fmu").read_bytes())
        for name, body in sorted(bodies.items()):
            z.writestr(zipfile.ZipInfo(f"resources/{name}.ssv", ZIP_TIME), body)
    tmp.replace(out)
    return left
