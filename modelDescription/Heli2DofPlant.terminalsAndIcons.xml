<?xml version="1.0" encoding="UTF-8"?>
<fmiTerminalsAndIcons fmiVersion="3.0">
  <Terminals>
    <Terminal name="measurement" matchingRule="plug" terminalKind="heli2dof.measurement" description="The four measured signals of the rig: connect to the controller's measurement terminal">
      <TerminalMemberVariable variableName="theta" memberName="theta" variableKind="signal"/>
      <TerminalMemberVariable variableName="psi" memberName="psi" variableKind="signal"/>
      <TerminalMemberVariable variableName="dtheta" memberName="dtheta" variableKind="signal"/>
      <TerminalMemberVariable variableName="dpsi" memberName="dpsi" variableKind="signal"/>
    </Terminal>
    <Terminal name="actuation" matchingRule="plug" terminalKind="heli2dof.actuation" description="The two motor voltages: connect to the controller's actuation terminal">
      <TerminalMemberVariable variableName="Vp" memberName="Vp" variableKind="signal"/>
      <TerminalMemberVariable variableName="Vy" memberName="Vy" variableKind="signal"/>
    </Terminal>
  </Terminals>
</fmiTerminalsAndIcons>
