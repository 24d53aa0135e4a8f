<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription
  fmiVersion="2.0"
  modelName="Heli2DofPlant"
  guid="@GUID@"
  description="2-DOF helicopter (pitch theta, yaw psi), eq. (1) of Dao Van Ba and Nguyen Viet Phuong, JMST 107 (2025) 24-31. Co-Simulation: RK4 with held inputs, the sinusoidal disturbance evaluated inside the integrator. Model Exchange: the four states (six with the motor lag states) and their derivatives, for the host's solver. Rig effects (amplifier limits per axis, motor lag and dead band, encoders, measurement noise, pitch stops) are off by default."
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
    <Unit name="V/s"><BaseUnit kg="1" m="2" s="-4" A="-1"/></Unit>
    <Unit name="1"/>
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
    <!-- 5 --><ScalarVariable name="Vp" valueReference="4" causality="input" variability="continuous" description="Pitch motor voltage command (clamped to +-Vp_max inside the plant)"><Real declaredType="Voltage" start="0"/></ScalarVariable>
    <!-- 6 --><ScalarVariable name="Vy" valueReference="5" causality="input" variability="continuous" description="Yaw motor voltage command (clamped to +-Vy_max inside the plant)"><Real declaredType="Voltage" start="0"/></ScalarVariable>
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
    <!-- 20 --><ScalarVariable name="Vp_max" valueReference="19" causality="parameter" variability="tunable" initial="exact" description="Pitch amplifier limit: Vp is clamped to [-Vp_max, Vp_max]"><Real declaredType="Voltage" start="24" min="0" max="1000"/></ScalarVariable>
    <!-- 21 --><ScalarVariable name="theta0" valueReference="20" causality="parameter" variability="fixed" initial="exact" description="Initial pitch angle"><Real declaredType="Angle" start="0"/></ScalarVariable>
    <!-- 22 --><ScalarVariable name="psi0" valueReference="21" causality="parameter" variability="fixed" initial="exact" description="Initial yaw angle"><Real declaredType="Angle" start="0"/></ScalarVariable>
    <!-- 23 --><ScalarVariable name="dtheta0" valueReference="22" causality="parameter" variability="fixed" initial="exact" description="Initial pitch rate"><Real declaredType="AngularVelocity" start="0"/></ScalarVariable>
    <!-- 24 --><ScalarVariable name="dpsi0" valueReference="23" causality="parameter" variability="fixed" initial="exact" description="Initial yaw rate"><Real declaredType="AngularVelocity" start="0"/></ScalarVariable>
    <!-- 25 --><ScalarVariable name="d_amp_theta" valueReference="24" causality="parameter" variability="tunable" initial="exact" description="Amplitude of the internal pitch disturbance d_amp_theta sin(d_omega t)"><Real declaredType="AngularAcceleration" start="0"/></ScalarVariable>
    <!-- 26 --><ScalarVariable name="d_amp_psi" valueReference="25" causality="parameter" variability="tunable" initial="exact" description="Amplitude of the internal yaw disturbance d_amp_psi sin(d_omega t)"><Real declaredType="AngularAcceleration" start="0"/></ScalarVariable>
    <!-- 27 --><ScalarVariable name="d_omega" valueReference="26" causality="parameter" variability="tunable" initial="exact" description="Angular frequency of the internal disturbance"><Real quantity="AngularVelocity" unit="rad/s" start="2.5"/></ScalarVariable>
    <!-- 28 --><ScalarVariable name="h_max" valueReference="27" causality="parameter" variability="fixed" initial="exact" description="Largest internal integrator step; a communication step is split into equal substeps no longer than this, to a relative 1e-6 (the rounding of the time grid)"><Real declaredType="Time" start="0.001" min="1e-9" max="1"/></ScalarVariable>
    <!-- 29 --><ScalarVariable name="integrator" valueReference="28" causality="parameter" variability="fixed" initial="exact" description="Integration method"><Enumeration declaredType="Integrator" start="3"/></ScalarVariable>
    <!-- 30 --><ScalarVariable name="Vp_applied" valueReference="29" causality="local" variability="continuous" initial="calculated" description="Pitch amplifier output: Vp clamped to +-Vp_max"><Real declaredType="Voltage"/></ScalarVariable>
    <!-- 31 --><ScalarVariable name="Vy_applied" valueReference="30" causality="local" variability="continuous" initial="calculated" description="Yaw amplifier output: Vy clamped to +-Vy_max"><Real declaredType="Voltage"/></ScalarVariable>
    <!-- 32 --><ScalarVariable name="ddtheta" valueReference="31" causality="local" variability="continuous" initial="calculated" description="Pitch acceleration, eq. (1), at the current state, inputs and time"><Real declaredType="AngularAcceleration" derivative="3"/></ScalarVariable>
    <!-- 33 --><ScalarVariable name="ddpsi" valueReference="32" causality="local" variability="continuous" initial="calculated" description="Yaw acceleration, eq. (1), at the current state, inputs and time"><Real declaredType="AngularAcceleration" derivative="4"/></ScalarVariable>
    <!-- 34 --><ScalarVariable name="Vy_max" valueReference="33" causality="parameter" variability="tunable" initial="exact" description="Yaw amplifier limit: Vy is clamped to [-Vy_max, Vy_max] (the rigs' yaw amplifier is often the smaller one)"><Real declaredType="Voltage" start="24" min="0" max="1000"/></ScalarVariable>
    <!-- 35 --><ScalarVariable name="tau_p" valueReference="34" causality="parameter" variability="fixed" initial="exact" description="Rig effect. Time constant of the pitch motor and propeller: the torque follows the amplifier output through tau_p w' = Vp_applied - w (0: no lag; otherwise at least 1e-6 s)"><Real declaredType="Time" start="0" min="0" max="10"/></ScalarVariable>
    <!-- 36 --><ScalarVariable name="tau_y" valueReference="35" causality="parameter" variability="fixed" initial="exact" description="Rig effect. Time constant of the yaw motor and propeller (0: no lag; otherwise at least 1e-6 s)"><Real declaredType="Time" start="0" min="0" max="10"/></ScalarVariable>
    <!-- 37 --><ScalarVariable name="dead_band_p" valueReference="36" causality="parameter" variability="fixed" initial="exact" description="Rig effect. Pitch motor dead band: no torque for |w| below it, torque from (w - sign(w) dead_band_p) above (0: none)"><Real declaredType="Voltage" start="0" min="0" max="1000"/></ScalarVariable>
    <!-- 38 --><ScalarVariable name="dead_band_y" valueReference="37" causality="parameter" variability="fixed" initial="exact" description="Rig effect. Yaw motor dead band (0: none)"><Real declaredType="Voltage" start="0" min="0" max="1000"/></ScalarVariable>
    <!-- 39 --><ScalarVariable name="counts_theta" valueReference="38" causality="parameter" variability="fixed" initial="exact" description="Rig effect. Pitch encoder resolution [counts per revolution, in quadrature]: theta_meas is the last count passed since theta0 (0: exact angle)"><Integer start="0" min="0" max="1073741824"/></ScalarVariable>
    <!-- 40 --><ScalarVariable name="counts_psi" valueReference="39" causality="parameter" variability="fixed" initial="exact" description="Rig effect. Yaw encoder resolution [counts per revolution, in quadrature] (0: exact angle)"><Integer start="0" min="0" max="1073741824"/></ScalarVariable>
    <!-- 41 --><ScalarVariable name="noise_theta" valueReference="40" causality="parameter" variability="fixed" initial="exact" description="Rig effect. Standard deviation of the white Gaussian noise added to theta_meas, one sample per communication step (Co-Simulation only)"><Real declaredType="Angle" start="0" min="0" max="1"/></ScalarVariable>
    <!-- 42 --><ScalarVariable name="noise_psi" valueReference="41" causality="parameter" variability="fixed" initial="exact" description="Rig effect. Standard deviation of the noise added to psi_meas"><Real declaredType="Angle" start="0" min="0" max="1"/></ScalarVariable>
    <!-- 43 --><ScalarVariable name="noise_dtheta" valueReference="42" causality="parameter" variability="fixed" initial="exact" description="Rig effect. Standard deviation of the noise added to dtheta_meas (a measured rate, for rigs with a gyro or tachometer)"><Real declaredType="AngularVelocity" start="0" min="0" max="100"/></ScalarVariable>
    <!-- 44 --><ScalarVariable name="noise_dpsi" valueReference="43" causality="parameter" variability="fixed" initial="exact" description="Rig effect. Standard deviation of the noise added to dpsi_meas"><Real declaredType="AngularVelocity" start="0" min="0" max="100"/></ScalarVariable>
    <!-- 45 --><ScalarVariable name="seed" valueReference="44" causality="parameter" variability="fixed" initial="exact" description="Seed of the noise generator (xoshiro256++ seeded by SplitMix64; dimensionless): the same seed gives the same noise, bit for bit"><Integer start="1" min="0" max="2147483647"/></ScalarVariable>
    <!-- 46 --><ScalarVariable name="pitch_stop" valueReference="45" causality="parameter" variability="fixed" initial="exact" description="Rig effect. Mechanical pitch stops at theta_min and theta_max (Co-Simulation only)"><Boolean start="false"/></ScalarVariable>
    <!-- 47 --><ScalarVariable name="theta_min" valueReference="46" causality="parameter" variability="fixed" initial="exact" description="Lower pitch stop (used when pitch_stop)"><Real declaredType="Angle" start="-0.5585" min="-4" max="4"/></ScalarVariable>
    <!-- 48 --><ScalarVariable name="theta_max" valueReference="47" causality="parameter" variability="fixed" initial="exact" description="Upper pitch stop (used when pitch_stop)"><Real declaredType="Angle" start="0.5585" min="-4" max="4"/></ScalarVariable>
    <!-- 49 --><ScalarVariable name="restitution" valueReference="48" causality="parameter" variability="fixed" initial="exact" description="Coefficient of restitution of the pitch stops [1]: the rate after an impact is -restitution times the rate before (0: the beam stops dead)"><Real unit="1" start="0" min="0" max="1"/></ScalarVariable>
    <!-- 50 --><ScalarVariable name="theta_meas" valueReference="49" causality="output" variability="continuous" initial="calculated" description="Measured pitch angle: theta through the encoder (counts_theta) plus noise (noise_theta); equals theta with both off"><Real declaredType="Angle"/></ScalarVariable>
    <!-- 51 --><ScalarVariable name="psi_meas" valueReference="50" causality="output" variability="continuous" initial="calculated" description="Measured yaw angle: psi through the encoder (counts_psi) plus noise (noise_psi)"><Real declaredType="Angle"/></ScalarVariable>
    <!-- 52 --><ScalarVariable name="dtheta_meas" valueReference="51" causality="output" variability="continuous" initial="calculated" description="Measured pitch rate: dtheta plus noise (noise_dtheta). Rigs without a rate sensor estimate it in the controller instead (its velocity_source)"><Real declaredType="AngularVelocity"/></ScalarVariable>
    <!-- 53 --><ScalarVariable name="dpsi_meas" valueReference="52" causality="output" variability="continuous" initial="calculated" description="Measured yaw rate: dpsi plus noise (noise_dpsi)"><Real declaredType="AngularVelocity"/></ScalarVariable>
    <!-- 54 --><ScalarVariable name="Vp_lag" valueReference="53" causality="local" variability="continuous" initial="calculated" description="Pitch motor lag state w (starts at Vp_lag0, 0 V by default: the motor at rest); unused and 0 while tau_p = 0"><Real declaredType="Voltage" nominal="1"/></ScalarVariable>
    <!-- 55 --><ScalarVariable name="Vy_lag" valueReference="54" causality="local" variability="continuous" initial="calculated" description="Yaw motor lag state w; unused and 0 while tau_y = 0"><Real declaredType="Voltage" nominal="1"/></ScalarVariable>
    <!-- 56 --><ScalarVariable name="der_Vp_lag" valueReference="55" causality="local" variability="continuous" initial="calculated" description="Rate of Vp_lag: (Vp_applied - Vp_lag) / tau_p, 0 without lag"><Real quantity="ElectricPotentialRate" unit="V/s" derivative="54"/></ScalarVariable>
    <!-- 57 --><ScalarVariable name="der_Vy_lag" valueReference="56" causality="local" variability="continuous" initial="calculated" description="Rate of Vy_lag: (Vy_applied - Vy_lag) / tau_y, 0 without lag"><Real quantity="ElectricPotentialRate" unit="V/s" derivative="55"/></ScalarVariable>
    <!-- 58 --><ScalarVariable name="Vp_thrust" valueReference="57" causality="local" variability="continuous" initial="calculated" description="The pitch voltage that makes torque in eq. (1): the lag state (or Vp_applied without lag) through the dead band"><Real declaredType="Voltage"/></ScalarVariable>
    <!-- 59 --><ScalarVariable name="Vy_thrust" valueReference="58" causality="local" variability="continuous" initial="calculated" description="The yaw voltage that makes torque in eq. (1)"><Real declaredType="Voltage"/></ScalarVariable>
    <!-- 60 --><ScalarVariable name="stop_hits" valueReference="59" causality="local" variability="discrete" initial="calculated" description="Number of integrator substeps that ended on a pitch stop"><Integer/></ScalarVariable>
    <!-- 61 --><ScalarVariable name="Vp_lag0" valueReference="60" causality="parameter" variability="fixed" initial="exact" description="Rig effect. Initial pitch motor lag state Vp_lag [V] (0: the motor at rest), so that a run can start mid-flight, from a recorded state (ignored while tau_p = 0)"><Real declaredType="Voltage" start="0" min="-1000" max="1000"/></ScalarVariable>
    <!-- 62 --><ScalarVariable name="Vy_lag0" valueReference="61" causality="parameter" variability="fixed" initial="exact" description="Rig effect. Initial yaw motor lag state Vy_lag [V] (ignored while tau_y = 0)"><Real declaredType="Voltage" start="0" min="-1000" max="1000"/></ScalarVariable>
  </ModelVariables>

  <ModelStructure>
    <Outputs>
      <Unknown index="1" dependencies="1" dependenciesKind="constant"/>
      <Unknown index="2" dependencies="2" dependenciesKind="constant"/>
      <Unknown index="3" dependencies="3" dependenciesKind="constant"/>
      <Unknown index="4" dependencies="4" dependenciesKind="constant"/>
      <Unknown index="50" dependencies="1" dependenciesKind="dependent"/>
      <Unknown index="51" dependencies="2" dependenciesKind="dependent"/>
      <Unknown index="52" dependencies="3" dependenciesKind="dependent"/>
      <Unknown index="53" dependencies="4" dependenciesKind="dependent"/>
    </Outputs>
    <Derivatives>
      <Unknown index="3" dependencies="3" dependenciesKind="constant"/>
      <Unknown index="4" dependencies="4" dependenciesKind="constant"/>
      <Unknown index="32" dependencies="1 3 4 5 6 7 54 55" dependenciesKind="dependent fixed dependent dependent dependent constant dependent dependent"/>
      <Unknown index="33" dependencies="1 3 4 5 6 8 54 55" dependenciesKind="dependent dependent dependent dependent dependent constant dependent dependent"/>
      <Unknown index="56" dependencies="5 54" dependenciesKind="dependent fixed"/>
      <Unknown index="57" dependencies="6 55" dependenciesKind="dependent fixed"/>
    </Derivatives>
    <InitialUnknowns>
      <Unknown index="1" dependencies="21" dependenciesKind="dependent"/>
      <Unknown index="2" dependencies="22" dependenciesKind="dependent"/>
      <Unknown index="3" dependencies="23" dependenciesKind="dependent"/>
      <Unknown index="4" dependencies="24" dependenciesKind="dependent"/>
      <Unknown index="32"/>
      <Unknown index="33"/>
      <Unknown index="50"/>
      <Unknown index="51"/>
      <Unknown index="52"/>
      <Unknown index="53"/>
      <Unknown index="54" dependencies="35 61" dependenciesKind="dependent dependent"/>
      <Unknown index="55" dependencies="36 62" dependenciesKind="dependent dependent"/>
      <Unknown index="56"/>
      <Unknown index="57"/>
    </InitialUnknowns>
  </ModelStructure>
</fmiModelDescription>
