<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription
  fmiVersion="2.0"
  modelName="Heli2DofPlant"
  guid="@GUID@"
  description="2-DOF helicopter (pitch theta, yaw psi), eq. (1) of Dao Van Ba and Nguyen Viet Phuong, JMST 107 (2025) 24-31. Co-Simulation: RK4 with held inputs, the sinusoidal disturbance evaluated inside the integrator. Model Exchange: the four states and their derivatives, for the host's solver."
  author="Heli2DOF FMUs team"
  version="0.1.0"
  license="MIT"
  generationTool="heli2dof-fmus 0.1.0 (Rust)"
  generationDateAndTime="2026-12-13T00:00:00Z"
  variableNamingConvention="flat"
  numberOfEventIndicators="0">

  <ModelExchange
    modelIdentifier="Heli2DofPlant"
    needsExecutionTool="false"
    completedIntegratorStepNotNeeded="true"
    canBeInstantiatedOnlyOncePerProcess="false"
    canNotUseMemoryManagementFunctions="true"
    canGetAndSetFMUstate="true"
    canSerializeFMUstate="true"
    providesDirectionalDerivative="true"/>

  <CoSimulation
    modelIdentifier="Heli2DofPlant"
    needsExecutionTool="false"
    canHandleVariableCommunicationStepSize="true"
    canInterpolateInputs="false"
    maxOutputDerivativeOrder="0"
    canRunAsynchronuously="false"
    canBeInstantiatedOnlyOncePerProcess="false"
    canNotUseMemoryManagementFunctions="true"
    canGetAndSetFMUstate="true"
    canSerializeFMUstate="true"
    providesDirectionalDerivative="true"/>

  <UnitDefinitions>
    <Unit name="rad"><BaseUnit rad="1"/></Unit>
    <Unit name="rad/s"><BaseUnit s="-1" rad="1"/></Unit>
    <Unit name="rad/s2"><BaseUnit s="-2" rad="1"/></Unit>
    <Unit name="V"><BaseUnit kg="1" m="2" s="-3" A="-1"/></Unit>
    <Unit name="kg"><BaseUnit kg="1"/></Unit>
    <Unit name="m"><BaseUnit m="1"/></Unit>
    <Unit name="m/s2"><BaseUnit m="1" s="-2"/></Unit>
    <Unit name="kg.m2"><BaseUnit kg="1" m="2"/></Unit>
    <Unit name="N.m.s/rad"><BaseUnit kg="1" m="2" s="-1" rad="-1"/></Unit>
    <Unit name="N.m/V"><BaseUnit s="1" A="1"/></Unit>
    <Unit name="s"><BaseUnit s="1"/></Unit>
  </UnitDefinitions>

  <TypeDefinitions>
    <SimpleType name="Angle"><Real quantity="Angle" unit="rad"/></SimpleType>
    <SimpleType name="AngularVelocity"><Real quantity="AngularVelocity" unit="rad/s"/></SimpleType>
    <SimpleType name="AngularAcceleration"><Real quantity="AngularAcceleration" unit="rad/s2"/></SimpleType>
    <SimpleType name="Voltage"><Real quantity="ElectricPotential" unit="V"/></SimpleType>
    <SimpleType name="Mass"><Real quantity="Mass" unit="kg"/></SimpleType>
    <SimpleType name="Length"><Real quantity="Length" unit="m"/></SimpleType>
    <SimpleType name="Acceleration"><Real quantity="Acceleration" unit="m/s2"/></SimpleType>
    <SimpleType name="Inertia"><Real quantity="MomentOfInertia" unit="kg.m2"/></SimpleType>
    <SimpleType name="RotationalDamping"><Real quantity="RotationalDampingConstant" unit="N.m.s/rad"/></SimpleType>
    <SimpleType name="TorqueConstant"><Real quantity="TorquePerVoltage" unit="N.m/V"/></SimpleType>
    <SimpleType name="Time"><Real quantity="Time" unit="s"/></SimpleType>
    <SimpleType name="Integrator">
      <Enumeration>
        <Item name="euler" value="1" description="Explicit Euler (first order; for accuracy studies only)"/>
        <Item name="heun" value="2" description="Heun / explicit trapezoid (second order)"/>
        <Item name="rk4" value="3" description="Classical Runge-Kutta (fourth order, default)"/>
      </Enumeration>
    </SimpleType>
  </TypeDefinitions>

  <LogCategories>
    <Category name="logEvents" description="Initialization, parameter changes, numerical events"/>
    <Category name="logStatusWarning" description="Messages with status fmi2Warning"/>
    <Category name="logStatusError" description="Messages with status fmi2Error (always reported)"/>
    <Category name="logStatusFatal" description="Messages with status fmi2Fatal (always reported)"/>
    <Category name="logFmiCalls" description="A trace of every FMI function call"/>
  </LogCategories>

  <DefaultExperiment startTime="0" stopTime="10" stepSize="0.001" tolerance="1e-10"/>

  <ModelVariables>
    <!-- 1 --><ScalarVariable name="theta" valueReference="0" causality="output" variability="continuous" initial="calculated" description="Pitch angle from the horizontal, nose up positive"><Real declaredType="Angle" nominal="1"/></ScalarVariable>
    <!-- 2 --><ScalarVariable name="psi" valueReference="1" causality="output" variability="continuous" initial="calculated" description="Yaw angle"><Real declaredType="Angle" nominal="1"/></ScalarVariable>
    <!-- 3 --><ScalarVariable name="dtheta" valueReference="2" causality="output" variability="continuous" initial="calculated" description="Pitch rate"><Real declaredType="AngularVelocity" derivative="1" nominal="1"/></ScalarVariable>
    <!-- 4 --><ScalarVariable name="dpsi" valueReference="3" causality="output" variability="continuous" initial="calculated" description="Yaw rate"><Real declaredType="AngularVelocity" derivative="2" nominal="1"/></ScalarVariable>
    <!-- 5 --><ScalarVariable name="Vp" valueReference="4" causality="input" variability="continuous" description="Pitch motor voltage (clamped to +-V_max inside the plant)"><Real declaredType="Voltage" start="0"/></ScalarVariable>
    <!-- 6 --><ScalarVariable name="Vy" valueReference="5" causality="input" variability="continuous" description="Yaw motor voltage (clamped to +-V_max inside the plant)"><Real declaredType="Voltage" start="0"/></ScalarVariable>
    <!-- 7 --><ScalarVariable name="d_theta" valueReference="6" causality="input" variability="continuous" description="External additive pitch disturbance, held over a step"><Real declaredType="AngularAcceleration" start="0"/></ScalarVariable>
    <!-- 8 --><ScalarVariable name="d_psi" valueReference="7" causality="input" variability="continuous" description="External additive yaw disturbance, held over a step"><Real declaredType="AngularAcceleration" start="0"/></ScalarVariable>
    <!-- 9 --><ScalarVariable name="m" valueReference="8" causality="parameter" variability="fixed" initial="exact" description="Helicopter mass (must be positive)"><Real declaredType="Mass" start="1.075" min="1e-9"/></ScalarVariable>
    <!-- 10 --><ScalarVariable name="g" valueReference="9" causality="parameter" variability="fixed" initial="exact" description="Gravitational acceleration"><Real declaredType="Acceleration" start="9.8"/></ScalarVariable>
    <!-- 11 --><ScalarVariable name="l" valueReference="10" causality="parameter" variability="fixed" initial="exact" description="Distance from the centre of gravity to the pivot"><Real declaredType="Length" start="0.0071" min="0"/></ScalarVariable>
    <!-- 12 --><ScalarVariable name="Jp" valueReference="11" causality="parameter" variability="fixed" initial="exact" description="Pitch moment of inertia (must be positive)"><Real declaredType="Inertia" start="0.0215" min="1e-9"/></ScalarVariable>
    <!-- 13 --><ScalarVariable name="Dp" valueReference="12" causality="parameter" variability="fixed" initial="exact" description="Pitch viscous damping (printed as N/V in the paper)"><Real declaredType="RotationalDamping" start="0.0071" min="0"/></ScalarVariable>
    <!-- 14 --><ScalarVariable name="Jy" valueReference="13" causality="parameter" variability="fixed" initial="exact" description="Yaw moment of inertia (must be positive)"><Real declaredType="Inertia" start="0.0237" min="1e-9"/></ScalarVariable>
    <!-- 15 --><ScalarVariable name="Dy" valueReference="14" causality="parameter" variability="fixed" initial="exact" description="Yaw viscous damping (printed as N/V in the paper)"><Real declaredType="RotationalDamping" start="0.022" min="0"/></ScalarVariable>
    <!-- 16 --><ScalarVariable name="Kpp" valueReference="15" causality="parameter" variability="fixed" initial="exact" description="Pitch torque constant of the pitch rotor (paper's printed value)"><Real declaredType="TorqueConstant" start="0.022"/></ScalarVariable>
    <!-- 17 --><ScalarVariable name="Kpy" valueReference="16" causality="parameter" variability="fixed" initial="exact" description="Cross torque constant: pitch axis from the yaw rotor"><Real declaredType="TorqueConstant" start="0.0221"/></ScalarVariable>
    <!-- 18 --><ScalarVariable name="Kyp" valueReference="17" causality="parameter" variability="fixed" initial="exact" description="Cross torque constant: yaw axis from the pitch rotor"><Real declaredType="TorqueConstant" start="-0.0227"/></ScalarVariable>
    <!-- 19 --><ScalarVariable name="Kyy" valueReference="18" causality="parameter" variability="fixed" initial="exact" description="Yaw torque constant of the yaw rotor"><Real declaredType="TorqueConstant" start="0.0022"/></ScalarVariable>
    <!-- 20 --><ScalarVariable name="V_max" valueReference="19" causality="parameter" variability="tunable" initial="exact" description="Actuator limit applied to Vp and Vy"><Real declaredType="Voltage" start="24" min="0"/></ScalarVariable>
    <!-- 21 --><ScalarVariable name="theta0" valueReference="20" causality="parameter" variability="fixed" initial="exact" description="Initial pitch angle"><Real declaredType="Angle" start="0"/></ScalarVariable>
    <!-- 22 --><ScalarVariable name="psi0" valueReference="21" causality="parameter" variability="fixed" initial="exact" description="Initial yaw angle"><Real declaredType="Angle" start="0"/></ScalarVariable>
    <!-- 23 --><ScalarVariable name="dtheta0" valueReference="22" causality="parameter" variability="fixed" initial="exact" description="Initial pitch rate"><Real declaredType="AngularVelocity" start="0"/></ScalarVariable>
    <!-- 24 --><ScalarVariable name="dpsi0" valueReference="23" causality="parameter" variability="fixed" initial="exact" description="Initial yaw rate"><Real declaredType="AngularVelocity" start="0"/></ScalarVariable>
    <!-- 25 --><ScalarVariable name="d_amp_theta" valueReference="24" causality="parameter" variability="tunable" initial="exact" description="Amplitude of the internal pitch disturbance d_amp_theta sin(d_omega t)"><Real declaredType="AngularAcceleration" start="0"/></ScalarVariable>
    <!-- 26 --><ScalarVariable name="d_amp_psi" valueReference="25" causality="parameter" variability="tunable" initial="exact" description="Amplitude of the internal yaw disturbance d_amp_psi sin(d_omega t)"><Real declaredType="AngularAcceleration" start="0"/></ScalarVariable>
    <!-- 27 --><ScalarVariable name="d_omega" valueReference="26" causality="parameter" variability="tunable" initial="exact" description="Angular frequency of the internal disturbance"><Real quantity="AngularVelocity" unit="rad/s" start="2.5"/></ScalarVariable>
    <!-- 28 --><ScalarVariable name="h_max" valueReference="27" causality="parameter" variability="fixed" initial="exact" description="Largest internal integrator step; a communication step is split into equal substeps no longer than this"><Real declaredType="Time" start="0.001" min="1e-9" max="1"/></ScalarVariable>
    <!-- 29 --><ScalarVariable name="integrator" valueReference="28" causality="parameter" variability="fixed" initial="exact" description="Integration method"><Enumeration declaredType="Integrator" start="3"/></ScalarVariable>
    <!-- 30 --><ScalarVariable name="Vp_applied" valueReference="29" causality="local" variability="continuous" initial="calculated" description="Pitch voltage after clamping to V_max"><Real declaredType="Voltage"/></ScalarVariable>
    <!-- 31 --><ScalarVariable name="Vy_applied" valueReference="30" causality="local" variability="continuous" initial="calculated" description="Yaw voltage after clamping to V_max"><Real declaredType="Voltage"/></ScalarVariable>
    <!-- 32 --><ScalarVariable name="ddtheta" valueReference="31" causality="local" variability="continuous" initial="calculated" description="Pitch acceleration, eq. (1), at the current state, inputs and time"><Real declaredType="AngularAcceleration" derivative="3"/></ScalarVariable>
    <!-- 33 --><ScalarVariable name="ddpsi" valueReference="32" causality="local" variability="continuous" initial="calculated" description="Yaw acceleration, eq. (1), at the current state, inputs and time"><Real declaredType="AngularAcceleration" derivative="4"/></ScalarVariable>
  </ModelVariables>

  <ModelStructure>
    <Outputs>
      <Unknown index="1" dependencies="1" dependenciesKind="constant"/>
      <Unknown index="2" dependencies="2" dependenciesKind="constant"/>
      <Unknown index="3" dependencies="3" dependenciesKind="constant"/>
      <Unknown index="4" dependencies="4" dependenciesKind="constant"/>
    </Outputs>
    <Derivatives>
      <Unknown index="3" dependencies="3" dependenciesKind="constant"/>
      <Unknown index="4" dependencies="4" dependenciesKind="constant"/>
      <Unknown index="32" dependencies="1 3 4 5 6 7" dependenciesKind="dependent fixed dependent dependent dependent constant"/>
      <Unknown index="33" dependencies="1 3 4 5 6 8" dependenciesKind="dependent dependent dependent dependent dependent constant"/>
    </Derivatives>
    <InitialUnknowns>
      <Unknown index="1" dependencies="21" dependenciesKind="dependent"/>
      <Unknown index="2" dependencies="22" dependenciesKind="dependent"/>
      <Unknown index="3" dependencies="23" dependenciesKind="dependent"/>
      <Unknown index="4" dependencies="24" dependenciesKind="dependent"/>
      <Unknown index="32"/>
      <Unknown index="33"/>
    </InitialUnknowns>
  </ModelStructure>
</fmiModelDescription>
