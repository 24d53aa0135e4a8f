<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription
  fmiVersion="2.0"
  modelName="Heli2DofController"
  guid="@GUID@"
  description="Tracking controller for the 2-DOF helicopter: SRASMC, eq. (11), or conventional SMC, eq. (4), of Dao Van Ba and Nguyen Viet Phuong, JMST 107 (2025) 24-31. Output is a direct function of the inputs. Co-Simulation: the adaptation integrates over each step under zero-order hold. Model Exchange: the estimates are continuous states with state events at the dead zone, saturation and singularity guard, and time events at the reference corners (SRASMC only)."
  author="Heli2DOF FMUs team"
  version="0.1.0"
  license="MIT"
  generationTool="heli2dof-fmus 0.1.0 (Rust)"
  generationDateAndTime="2026-12-13T00:00:00Z"
  variableNamingConvention="flat"
  numberOfEventIndicators="4">

  <ModelExchange
    modelIdentifier="Heli2DofController"
    needsExecutionTool="false"
    completedIntegratorStepNotNeeded="true"
    canBeInstantiatedOnlyOncePerProcess="false"
    canNotUseMemoryManagementFunctions="true"
    canGetAndSetFMUstate="true"
    canSerializeFMUstate="true"
    providesDirectionalDerivative="true"/>

  <CoSimulation
    modelIdentifier="Heli2DofController"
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
    <Unit name="1/s"><BaseUnit s="-1"/></Unit>
    <Unit name="Hz"><BaseUnit s="-1"/></Unit>
    <Unit name="1"/>
    <Unit name="rad/(s2.V)"><BaseUnit kg="-1" m="-2" s="1" A="1" rad="1"/></Unit>
    <Unit name="rad/(s3.V)"><BaseUnit kg="-1" m="-2" A="1" rad="1"/></Unit>
    <Unit name="rad2/(s4.V2)"><BaseUnit kg="-2" m="-4" s="2" A="2" rad="2"/></Unit>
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
    <SimpleType name="SlidingVariable"><Real quantity="AngularVelocity" unit="rad/s"/></SimpleType>
    <SimpleType name="Law">
      <Enumeration>
        <Item name="srasmc" value="1" description="Smooth robust adaptive SMC, eq. (11)"/>
        <Item name="smc" value="2" description="Conventional SMC with the nominal model, eq. (4)"/>
      </Enumeration>
    </SimpleType>
    <SimpleType name="GLaw">
      <Enumeration>
        <Item name="as_printed" value="1" description="dg_hat/dt = Gamma2 u s^T, as printed"/>
        <Item name="transposed" value="2" description="dg_hat/dt = Gamma2 s u^T, as the Lyapunov step (8)-(9) requires"/>
      </Enumeration>
    </SimpleType>
    <SimpleType name="ReferenceKind">
      <Enumeration>
        <Item name="minimum_jerk" value="1" description="Minimum-jerk move 0 to target over ref_duration from ref_start"/>
        <Item name="step" value="2" description="Step 0 to target at ref_start"/>
        <Item name="sine" value="3" description="sine_amp sin(sine_omega (t - ref_start))"/>
        <Item name="external" value="4" description="theta_ref, psi_ref and their derivatives from the inputs"/>
      </Enumeration>
    </SimpleType>
    <SimpleType name="VelocitySource">
      <Enumeration>
        <Item name="inputs" value="1" description="The rate inputs dtheta, dpsi (a measured or ideal rate, as in the paper)"/>
        <Item name="filtered" value="2" description="Filtered derivative of the angle inputs, wc^2 s / (s^2 + 2 zeta wc s + wc^2), bilinear transform at the sample period"/>
        <Item name="backward_difference" value="3" description="Difference of consecutive angle samples over the sample period"/>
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
    <!-- 1 --><ScalarVariable name="theta" valueReference="0" causality="input" variability="continuous" description="Measured pitch angle"><Real declaredType="Angle" start="0"/></ScalarVariable>
    <!-- 2 --><ScalarVariable name="psi" valueReference="1" causality="input" variability="continuous" description="Measured yaw angle"><Real declaredType="Angle" start="0"/></ScalarVariable>
    <!-- 3 --><ScalarVariable name="dtheta" valueReference="2" causality="input" variability="continuous" description="Measured pitch rate (used when velocity_source = inputs)"><Real declaredType="AngularVelocity" start="0"/></ScalarVariable>
    <!-- 4 --><ScalarVariable name="dpsi" valueReference="3" causality="input" variability="continuous" description="Measured yaw rate (used when velocity_source = inputs)"><Real declaredType="AngularVelocity" start="0"/></ScalarVariable>
    <!-- 5 --><ScalarVariable name="theta_ref" valueReference="4" causality="input" variability="continuous" description="External pitch reference (used when reference = external)"><Real declaredType="Angle" start="0"/></ScalarVariable>
    <!-- 6 --><ScalarVariable name="psi_ref" valueReference="5" causality="input" variability="continuous" description="External yaw reference (used when reference = external)"><Real declaredType="Angle" start="0"/></ScalarVariable>
    <!-- 7 --><ScalarVariable name="dtheta_ref" valueReference="6" causality="input" variability="continuous" description="External pitch reference rate"><Real declaredType="AngularVelocity" start="0"/></ScalarVariable>
    <!-- 8 --><ScalarVariable name="dpsi_ref" valueReference="7" causality="input" variability="continuous" description="External yaw reference rate"><Real declaredType="AngularVelocity" start="0"/></ScalarVariable>
    <!-- 9 --><ScalarVariable name="ddtheta_ref" valueReference="8" causality="input" variability="continuous" description="External pitch reference acceleration"><Real declaredType="AngularAcceleration" start="0"/></ScalarVariable>
    <!-- 10 --><ScalarVariable name="ddpsi_ref" valueReference="9" causality="input" variability="continuous" description="External yaw reference acceleration"><Real declaredType="AngularAcceleration" start="0"/></ScalarVariable>
    <!-- 11 --><ScalarVariable name="Vp" valueReference="10" causality="output" variability="continuous" initial="calculated" description="Pitch motor voltage, clamped to +-Vp_max (output_delay communication steps late when set)"><Real declaredType="Voltage"/></ScalarVariable>
    <!-- 12 --><ScalarVariable name="Vy" valueReference="11" causality="output" variability="continuous" initial="calculated" description="Yaw motor voltage, clamped to +-Vy_max (output_delay communication steps late when set)"><Real declaredType="Voltage"/></ScalarVariable>
    <!-- 13 --><ScalarVariable name="s_theta" valueReference="12" causality="output" variability="continuous" initial="calculated" description="Pitch sliding variable s = c e + de"><Real declaredType="SlidingVariable"/></ScalarVariable>
    <!-- 14 --><ScalarVariable name="s_psi" valueReference="13" causality="output" variability="continuous" initial="calculated" description="Yaw sliding variable s = c e + de"><Real declaredType="SlidingVariable"/></ScalarVariable>
    <!-- 15 --><ScalarVariable name="e_theta" valueReference="14" causality="output" variability="continuous" initial="calculated" description="Pitch tracking error theta - theta_d"><Real declaredType="Angle"/></ScalarVariable>
    <!-- 16 --><ScalarVariable name="e_psi" valueReference="15" causality="output" variability="continuous" initial="calculated" description="Yaw tracking error psi - psi_d"><Real declaredType="Angle"/></ScalarVariable>
    <!-- 17 --><ScalarVariable name="theta_d" valueReference="16" causality="output" variability="continuous" initial="calculated" description="Pitch reference in use"><Real declaredType="Angle"/></ScalarVariable>
    <!-- 18 --><ScalarVariable name="psi_d" valueReference="17" causality="output" variability="continuous" initial="calculated" description="Yaw reference in use"><Real declaredType="Angle"/></ScalarVariable>
    <!-- 19 --><ScalarVariable name="c_theta" valueReference="18" causality="parameter" variability="tunable" initial="exact" description="Sliding-surface slope, pitch (c = diag(c_theta, c_psi) > 0)"><Real quantity="Frequency" unit="1/s" start="10" min="1e-9"/></ScalarVariable>
    <!-- 20 --><ScalarVariable name="c_psi" valueReference="19" causality="parameter" variability="tunable" initial="exact" description="Sliding-surface slope, yaw"><Real quantity="Frequency" unit="1/s" start="10" min="1e-9"/></ScalarVariable>
    <!-- 21 --><ScalarVariable name="K_theta" valueReference="20" causality="parameter" variability="tunable" initial="exact" description="Reaching gain, pitch (K = diag(K_theta, K_psi) > 0)"><Real quantity="Frequency" unit="1/s" start="20" min="1e-9"/></ScalarVariable>
    <!-- 22 --><ScalarVariable name="K_psi" valueReference="21" causality="parameter" variability="tunable" initial="exact" description="Reaching gain, yaw"><Real quantity="Frequency" unit="1/s" start="20" min="1e-9"/></ScalarVariable>
    <!-- 23 --><ScalarVariable name="Gamma1_1" valueReference="22" causality="parameter" variability="tunable" initial="exact" description="Adaptation gain Gamma1[1,1] for W_hat (Gamma1 = 1e3 I5; the paper prints a 2x2)"><Real start="1000" min="0"/></ScalarVariable>
    <!-- 24 --><ScalarVariable name="Gamma1_2" valueReference="23" causality="parameter" variability="tunable" initial="exact" description="Adaptation gain Gamma1[2,2] for W_hat (Gamma1 = 1e3 I5; the paper prints a 2x2)"><Real start="1000" min="0"/></ScalarVariable>
    <!-- 25 --><ScalarVariable name="Gamma1_3" valueReference="24" causality="parameter" variability="tunable" initial="exact" description="Adaptation gain Gamma1[3,3] for W_hat (Gamma1 = 1e3 I5; the paper prints a 2x2)"><Real start="1000" min="0"/></ScalarVariable>
    <!-- 26 --><ScalarVariable name="Gamma1_4" valueReference="25" causality="parameter" variability="tunable" initial="exact" description="Adaptation gain Gamma1[4,4] for W_hat (Gamma1 = 1e3 I5; the paper prints a 2x2)"><Real start="1000" min="0"/></ScalarVariable>
    <!-- 27 --><ScalarVariable name="Gamma1_5" valueReference="26" causality="parameter" variability="tunable" initial="exact" description="Adaptation gain Gamma1[5,5] for W_hat (Gamma1 = 1e3 I5; the paper prints a 2x2)"><Real start="1000" min="0"/></ScalarVariable>
    <!-- 28 --><ScalarVariable name="Gamma2_1" valueReference="27" causality="parameter" variability="tunable" initial="exact" description="Adaptation gain Gamma2[1,1] for g_hat"><Real start="2.5" min="0"/></ScalarVariable>
    <!-- 29 --><ScalarVariable name="Gamma2_2" valueReference="28" causality="parameter" variability="tunable" initial="exact" description="Adaptation gain Gamma2[2,2] for g_hat"><Real start="2.5" min="0"/></ScalarVariable>
    <!-- 30 --><ScalarVariable name="eta" valueReference="29" causality="parameter" variability="tunable" initial="exact" description="Switching gain (eta > D)"><Real declaredType="AngularAcceleration" start="1" min="0"/></ScalarVariable>
    <!-- 31 --><ScalarVariable name="epsilon" valueReference="30" causality="parameter" variability="tunable" initial="exact" description="Boundary-layer width of tanh(s/epsilon) (SRASMC)"><Real declaredType="SlidingVariable" start="0.01" min="1e-9"/></ScalarVariable>
    <!-- 32 --><ScalarVariable name="sigma" valueReference="31" causality="parameter" variability="tunable" initial="exact" description="Dead zone: adaptation stops while ||s|| &lt; sigma (the paper asks sigma &gt;= 0.0167)"><Real declaredType="SlidingVariable" start="0.02" min="0"/></ScalarVariable>
    <!-- 33 --><ScalarVariable name="Vp_max" valueReference="32" causality="parameter" variability="tunable" initial="exact" description="Pitch output limit: Vp is clamped to [-Vp_max, Vp_max] (set it to the pitch amplifier's limit)"><Real declaredType="Voltage" start="24" min="1e-9" max="1000"/></ScalarVariable>
    <!-- 34 --><ScalarVariable name="m_nom" valueReference="33" causality="parameter" variability="fixed" initial="exact" description="Nominal mass assumed by the controller (gives SMC's f0, g0 and SRASMC's initial estimates)"><Real declaredType="Mass" start="1.075" min="1e-9"/></ScalarVariable>
    <!-- 35 --><ScalarVariable name="g_nom" valueReference="34" causality="parameter" variability="fixed" initial="exact" description="Nominal gravitational acceleration (gives SMC's f0, g0 and SRASMC's initial estimates)"><Real declaredType="Acceleration" start="9.8"/></ScalarVariable>
    <!-- 36 --><ScalarVariable name="l_nom" valueReference="35" causality="parameter" variability="fixed" initial="exact" description="Nominal centre-of-gravity distance (gives SMC's f0, g0 and SRASMC's initial estimates)"><Real declaredType="Length" start="0.0071" min="0"/></ScalarVariable>
    <!-- 37 --><ScalarVariable name="Jp_nom" valueReference="36" causality="parameter" variability="fixed" initial="exact" description="Nominal pitch inertia (gives SMC's f0, g0 and SRASMC's initial estimates)"><Real declaredType="Inertia" start="0.0215" min="1e-9"/></ScalarVariable>
    <!-- 38 --><ScalarVariable name="Dp_nom" valueReference="37" causality="parameter" variability="fixed" initial="exact" description="Nominal pitch damping (gives SMC's f0, g0 and SRASMC's initial estimates)"><Real declaredType="RotationalDamping" start="0.0071" min="0"/></ScalarVariable>
    <!-- 39 --><ScalarVariable name="Jy_nom" valueReference="38" causality="parameter" variability="fixed" initial="exact" description="Nominal yaw inertia (gives SMC's f0, g0 and SRASMC's initial estimates)"><Real declaredType="Inertia" start="0.0237" min="1e-9"/></ScalarVariable>
    <!-- 40 --><ScalarVariable name="Dy_nom" valueReference="39" causality="parameter" variability="fixed" initial="exact" description="Nominal yaw damping (gives SMC's f0, g0 and SRASMC's initial estimates)"><Real declaredType="RotationalDamping" start="0.022" min="0"/></ScalarVariable>
    <!-- 41 --><ScalarVariable name="Kpp_nom" valueReference="40" causality="parameter" variability="fixed" initial="exact" description="Nominal Kpp (gives SMC's f0, g0 and SRASMC's initial estimates)"><Real declaredType="TorqueConstant" start="0.022"/></ScalarVariable>
    <!-- 42 --><ScalarVariable name="Kpy_nom" valueReference="41" causality="parameter" variability="fixed" initial="exact" description="Nominal Kpy (gives SMC's f0, g0 and SRASMC's initial estimates)"><Real declaredType="TorqueConstant" start="0.0221"/></ScalarVariable>
    <!-- 43 --><ScalarVariable name="Kyp_nom" valueReference="42" causality="parameter" variability="fixed" initial="exact" description="Nominal Kyp (gives SMC's f0, g0 and SRASMC's initial estimates)"><Real declaredType="TorqueConstant" start="-0.0227"/></ScalarVariable>
    <!-- 44 --><ScalarVariable name="Kyy_nom" valueReference="43" causality="parameter" variability="fixed" initial="exact" description="Nominal Kyy (gives SMC's f0, g0 and SRASMC's initial estimates)"><Real declaredType="TorqueConstant" start="0.0022"/></ScalarVariable>
    <!-- 45 --><ScalarVariable name="theta_target" valueReference="44" causality="parameter" variability="tunable" initial="exact" description="Pitch target of the built-in reference"><Real declaredType="Angle" start="0.3"/></ScalarVariable>
    <!-- 46 --><ScalarVariable name="psi_target" valueReference="45" causality="parameter" variability="tunable" initial="exact" description="Yaw target of the built-in reference"><Real declaredType="Angle" start="0.5"/></ScalarVariable>
    <!-- 47 --><ScalarVariable name="ref_start" valueReference="46" causality="parameter" variability="fixed" initial="exact" description="Start time of the built-in reference move"><Real declaredType="Time" start="0"/></ScalarVariable>
    <!-- 48 --><ScalarVariable name="ref_duration" valueReference="47" causality="parameter" variability="fixed" initial="exact" description="Duration of the minimum-jerk move"><Real declaredType="Time" start="1" min="0"/></ScalarVariable>
    <!-- 49 --><ScalarVariable name="sine_amp_theta" valueReference="48" causality="parameter" variability="tunable" initial="exact" description="Pitch amplitude of the sine reference"><Real declaredType="Angle" start="0.2"/></ScalarVariable>
    <!-- 50 --><ScalarVariable name="sine_amp_psi" valueReference="49" causality="parameter" variability="tunable" initial="exact" description="Yaw amplitude of the sine reference"><Real declaredType="Angle" start="0.2"/></ScalarVariable>
    <!-- 51 --><ScalarVariable name="sine_omega" valueReference="50" causality="parameter" variability="tunable" initial="exact" description="Angular frequency of the sine reference"><Real quantity="AngularVelocity" unit="rad/s" start="1"/></ScalarVariable>
    <!-- 52 --><ScalarVariable name="W_hat_1_1" valueReference="51" causality="local" variability="continuous" initial="calculated" description="Estimate of W[1,1] (eq. 11)"><Real nominal="3.47"/></ScalarVariable>
    <!-- 53 --><ScalarVariable name="W_hat_1_2" valueReference="52" causality="local" variability="continuous" initial="calculated" description="Estimate of W[1,2] (eq. 11)"><Real nominal="1"/></ScalarVariable>
    <!-- 54 --><ScalarVariable name="W_hat_2_1" valueReference="53" causality="local" variability="continuous" initial="calculated" description="Estimate of W[2,1] (eq. 11)"><Real nominal="1"/></ScalarVariable>
    <!-- 55 --><ScalarVariable name="W_hat_2_2" valueReference="54" causality="local" variability="continuous" initial="calculated" description="Estimate of W[2,2] (eq. 11)"><Real nominal="1"/></ScalarVariable>
    <!-- 56 --><ScalarVariable name="W_hat_3_1" valueReference="55" causality="local" variability="continuous" initial="calculated" description="Estimate of W[3,1] (eq. 11)"><Real nominal="1"/></ScalarVariable>
    <!-- 57 --><ScalarVariable name="W_hat_3_2" valueReference="56" causality="local" variability="continuous" initial="calculated" description="Estimate of W[3,2] (eq. 11)"><Real nominal="1"/></ScalarVariable>
    <!-- 58 --><ScalarVariable name="W_hat_4_1" valueReference="57" causality="local" variability="continuous" initial="calculated" description="Estimate of W[4,1] (eq. 11)"><Real nominal="1"/></ScalarVariable>
    <!-- 59 --><ScalarVariable name="W_hat_4_2" valueReference="58" causality="local" variability="continuous" initial="calculated" description="Estimate of W[4,2] (eq. 11)"><Real nominal="1"/></ScalarVariable>
    <!-- 60 --><ScalarVariable name="W_hat_5_1" valueReference="59" causality="local" variability="continuous" initial="calculated" description="Estimate of W[5,1] (eq. 11)"><Real nominal="1"/></ScalarVariable>
    <!-- 61 --><ScalarVariable name="W_hat_5_2" valueReference="60" causality="local" variability="continuous" initial="calculated" description="Estimate of W[5,2] (eq. 11)"><Real nominal="1"/></ScalarVariable>
    <!-- 62 --><ScalarVariable name="g_hat_1_1" valueReference="61" causality="local" variability="continuous" initial="calculated" description="Estimate of g0[1,1] (eq. 11)"><Real quantity="ControlGain" unit="rad/(s2.V)" nominal="1.02"/></ScalarVariable>
    <!-- 63 --><ScalarVariable name="g_hat_1_2" valueReference="62" causality="local" variability="continuous" initial="calculated" description="Estimate of g0[1,2] (eq. 11)"><Real quantity="ControlGain" unit="rad/(s2.V)" nominal="1.03"/></ScalarVariable>
    <!-- 64 --><ScalarVariable name="g_hat_2_1" valueReference="63" causality="local" variability="continuous" initial="calculated" description="Estimate of g0[2,1] (eq. 11)"><Real quantity="ControlGain" unit="rad/(s2.V)" nominal="1"/></ScalarVariable>
    <!-- 65 --><ScalarVariable name="g_hat_2_2" valueReference="64" causality="local" variability="continuous" initial="calculated" description="Estimate of g0[2,2] (eq. 11)"><Real quantity="ControlGain" unit="rad/(s2.V)" nominal="1"/></ScalarVariable>
    <!-- 66 --><ScalarVariable name="law" valueReference="65" causality="parameter" variability="fixed" initial="exact" description="Control law"><Enumeration declaredType="Law" start="1"/></ScalarVariable>
    <!-- 67 --><ScalarVariable name="g_law" valueReference="66" causality="parameter" variability="fixed" initial="exact" description="Form of the g_hat adaptation law"><Enumeration declaredType="GLaw" start="1"/></ScalarVariable>
    <!-- 68 --><ScalarVariable name="reference" valueReference="67" causality="parameter" variability="fixed" initial="exact" description="Reference source"><Enumeration declaredType="ReferenceKind" start="1"/></ScalarVariable>
    <!-- 69 --><ScalarVariable name="freeze_when_saturated" valueReference="68" causality="parameter" variability="tunable" initial="exact" description="Stop adaptation while the output is clamped (conditional integration; false = the paper's law)"><Boolean start="false"/></ScalarVariable>
    <!-- 70 --><ScalarVariable name="adapting" valueReference="69" causality="local" variability="discrete" initial="calculated" description="Co-Simulation: whether the last step adapted W_hat and g_hat (false in the dead zone, when frozen or refused, and for SMC). Model Exchange: the adaptation mode since the last event (false when frozen or refused; with dead_zone_ramp &gt; 0 the dead zone is a continuous factor on the rates, not a mode)"><Boolean/></ScalarVariable>
    <!-- 71 --><ScalarVariable name="saturated" valueReference="70" causality="local" variability="discrete" initial="calculated" description="Whether the current output is clamped to Vp_max or Vy_max"><Boolean/></ScalarVariable>
    <!-- 72 --><ScalarVariable name="refused_updates" valueReference="71" causality="local" variability="discrete" initial="calculated" description="Number of adaptation updates refused because g_hat would become (near-)singular or non-finite"><Integer/></ScalarVariable>
    <!-- 73 --><ScalarVariable name="der_W_hat_1_1" valueReference="72" causality="local" variability="continuous" initial="calculated" description="Rate of W_hat[1,1] (eq. 11; zero outside the Adapting mode)"><Real derivative="52"/></ScalarVariable>
    <!-- 74 --><ScalarVariable name="der_W_hat_1_2" valueReference="73" causality="local" variability="continuous" initial="calculated" description="Rate of W_hat[1,2] (eq. 11; zero outside the Adapting mode)"><Real derivative="53"/></ScalarVariable>
    <!-- 75 --><ScalarVariable name="der_W_hat_2_1" valueReference="74" causality="local" variability="continuous" initial="calculated" description="Rate of W_hat[2,1] (eq. 11; zero outside the Adapting mode)"><Real derivative="54"/></ScalarVariable>
    <!-- 76 --><ScalarVariable name="der_W_hat_2_2" valueReference="75" causality="local" variability="continuous" initial="calculated" description="Rate of W_hat[2,2] (eq. 11; zero outside the Adapting mode)"><Real derivative="55"/></ScalarVariable>
    <!-- 77 --><ScalarVariable name="der_W_hat_3_1" valueReference="76" causality="local" variability="continuous" initial="calculated" description="Rate of W_hat[3,1] (eq. 11; zero outside the Adapting mode)"><Real derivative="56"/></ScalarVariable>
    <!-- 78 --><ScalarVariable name="der_W_hat_3_2" valueReference="77" causality="local" variability="continuous" initial="calculated" description="Rate of W_hat[3,2] (eq. 11; zero outside the Adapting mode)"><Real derivative="57"/></ScalarVariable>
    <!-- 79 --><ScalarVariable name="der_W_hat_4_1" valueReference="78" causality="local" variability="continuous" initial="calculated" description="Rate of W_hat[4,1] (eq. 11; zero outside the Adapting mode)"><Real derivative="58"/></ScalarVariable>
    <!-- 80 --><ScalarVariable name="der_W_hat_4_2" valueReference="79" causality="local" variability="continuous" initial="calculated" description="Rate of W_hat[4,2] (eq. 11; zero outside the Adapting mode)"><Real derivative="59"/></ScalarVariable>
    <!-- 81 --><ScalarVariable name="der_W_hat_5_1" valueReference="80" causality="local" variability="continuous" initial="calculated" description="Rate of W_hat[5,1] (eq. 11; zero outside the Adapting mode)"><Real derivative="60"/></ScalarVariable>
    <!-- 82 --><ScalarVariable name="der_W_hat_5_2" valueReference="81" causality="local" variability="continuous" initial="calculated" description="Rate of W_hat[5,2] (eq. 11; zero outside the Adapting mode)"><Real derivative="61"/></ScalarVariable>
    <!-- 83 --><ScalarVariable name="der_g_hat_1_1" valueReference="82" causality="local" variability="continuous" initial="calculated" description="Rate of g_hat[1,1] (eq. 11; zero outside the Adapting mode)"><Real quantity="ControlGainRate" unit="rad/(s3.V)" derivative="62"/></ScalarVariable>
    <!-- 84 --><ScalarVariable name="der_g_hat_1_2" valueReference="83" causality="local" variability="continuous" initial="calculated" description="Rate of g_hat[1,2] (eq. 11; zero outside the Adapting mode)"><Real quantity="ControlGainRate" unit="rad/(s3.V)" derivative="63"/></ScalarVariable>
    <!-- 85 --><ScalarVariable name="der_g_hat_2_1" valueReference="84" causality="local" variability="continuous" initial="calculated" description="Rate of g_hat[2,1] (eq. 11; zero outside the Adapting mode)"><Real quantity="ControlGainRate" unit="rad/(s3.V)" derivative="64"/></ScalarVariable>
    <!-- 86 --><ScalarVariable name="der_g_hat_2_2" valueReference="85" causality="local" variability="continuous" initial="calculated" description="Rate of g_hat[2,2] (eq. 11; zero outside the Adapting mode)"><Real quantity="ControlGainRate" unit="rad/(s3.V)" derivative="65"/></ScalarVariable>
    <!-- 87 --><ScalarVariable name="dead_zone_ramp" valueReference="86" causality="parameter" variability="tunable" initial="exact" description="Model Exchange only: the adaptation rates grow linearly from 0 at ||s|| = sigma to their full value at ||s|| = sigma + dead_zone_ramp, so that a variable-step solver sees a continuous right-hand side where the hard dead zone slides on its boundary; 0 = the hard dead zone of eq. (11) with a state event at ||s|| = sigma. Co-Simulation always uses the hard dead zone (a sampled controller, sample_period &gt; 0, switches only at its samples and keeps the hard dead zone, as Co-Simulation does)"><Real declaredType="SlidingVariable" start="0.001" min="0"/></ScalarVariable>
    <!-- 88 --><ScalarVariable name="z_dead_zone" valueReference="87" causality="local" variability="continuous" initial="calculated" description="Event indicator 1: ||s|| - sigma with the hard dead zone (dead_zone_ramp = 0), else 1 (Model Exchange; 1 in Co-Simulation)"><Real declaredType="SlidingVariable"/></ScalarVariable>
    <!-- 89 --><ScalarVariable name="z_saturation_Vp" valueReference="88" causality="local" variability="continuous" initial="calculated" description="Event indicator 2: Vp_max - |Vp before clamping| when freeze_when_saturated, else 1 (Model Exchange; 1 in Co-Simulation)"><Real declaredType="Voltage"/></ScalarVariable>
    <!-- 90 --><ScalarVariable name="z_saturation_Vy" valueReference="89" causality="local" variability="continuous" initial="calculated" description="Event indicator 3: Vy_max - |Vy before clamping| when freeze_when_saturated, else 1 (Model Exchange; 1 in Co-Simulation)"><Real declaredType="Voltage"/></ScalarVariable>
    <!-- 91 --><ScalarVariable name="z_singularity" valueReference="90" causality="local" variability="continuous" initial="calculated" description="Event indicator 4: sign0 det(g_hat) - det_min, or while adaptation is refused the rate of sign0 det(g_hat) (Model Exchange; 1 in Co-Simulation)"><Real quantity="ControlGainDeterminant" unit="rad2/(s4.V2)"/></ScalarVariable>
    <!-- 92 --><ScalarVariable name="Vy_max" valueReference="91" causality="parameter" variability="tunable" initial="exact" description="Yaw output limit: Vy is clamped to [-Vy_max, Vy_max] (set it to the yaw amplifier's limit)"><Real declaredType="Voltage" start="24" min="1e-9" max="1000"/></ScalarVariable>
    <!-- 93 --><ScalarVariable name="velocity_source" valueReference="92" causality="parameter" variability="fixed" initial="exact" description="Rig effect. Where the rates the law needs come from (in Model Exchange an estimate needs sample_period &gt; 0)"><Enumeration declaredType="VelocitySource" start="1"/></ScalarVariable>
    <!-- 94 --><ScalarVariable name="velocity_cutoff" valueReference="93" causality="parameter" variability="fixed" initial="exact" description="Cut-off frequency of the velocity filter (velocity_source = filtered)"><Real quantity="Frequency" unit="Hz" start="20" min="1e-3" max="1e6"/></ScalarVariable>
    <!-- 95 --><ScalarVariable name="velocity_damping" valueReference="94" causality="parameter" variability="fixed" initial="exact" description="Damping ratio of the velocity filter [1]"><Real unit="1" start="0.85" min="1e-3" max="100"/></ScalarVariable>
    <!-- 96 --><ScalarVariable name="sample_period" valueReference="95" causality="parameter" variability="fixed" initial="exact" description="Rig effect. The controller's own sample period: it samples its inputs at the first communication point at or after each multiple of sample_period and holds its output in between (0: at every communication point); in Model Exchange the samples are time events"><Real declaredType="Time" start="0" min="0" max="10"/></ScalarVariable>
    <!-- 97 --><ScalarVariable name="output_delay" valueReference="96" causality="parameter" variability="fixed" initial="exact" description="Rig effect. Computation and transport delay [whole communication steps]: Vp, Vy are the output computed that many steps earlier, 0 V before the first arrives (Co-Simulation only unless 0)"><Integer start="0" min="0" max="1000"/></ScalarVariable>
    <!-- 98 --><ScalarVariable name="dtheta_est" valueReference="97" causality="local" variability="discrete" initial="calculated" description="The pitch rate the law used at the last sample (the input, or the estimate of velocity_source)"><Real declaredType="AngularVelocity"/></ScalarVariable>
    <!-- 99 --><ScalarVariable name="dpsi_est" valueReference="98" causality="local" variability="discrete" initial="calculated" description="The yaw rate the law used at the last sample"><Real declaredType="AngularVelocity"/></ScalarVariable>
    <!-- 100 --><ScalarVariable name="projection" valueReference="99" causality="parameter" variability="fixed" initial="exact" description="Keep the estimates in bounded sets by parameter projection (the smooth projection operator): W_hat within W_hat_radius of the nominal W, g_hat within g_hat_radius_fraction * sigma_min(g0) of the nominal g0, so that g_hat stays invertible by construction (false = the paper's law)"><Boolean start="false"/></ScalarVariable>
    <!-- 101 --><ScalarVariable name="W_hat_radius" valueReference="100" causality="parameter" variability="fixed" initial="exact" description="Projection: radius of the ball (Frobenius norm) around the nominal W that W_hat stays in"><Real start="20" min="1e-9" max="1e9"/></ScalarVariable>
    <!-- 102 --><ScalarVariable name="g_hat_radius_fraction" valueReference="101" causality="parameter" variability="fixed" initial="exact" description="Projection: radius of the ball (Frobenius norm) around the nominal g0 that g_hat stays in, as a fraction of sigma_min(g0), the distance from g0 to the nearest singular matrix: sigma_min(g_hat) stays at least (1 - fraction) sigma_min(g0)"><Real unit="1" start="0.9" min="1e-6" max="0.999"/></ScalarVariable>
    <!-- 103 --><ScalarVariable name="projection_tolerance" valueReference="102" causality="parameter" variability="fixed" initial="exact" description="Projection: relative width of the boundary layer inside each ball over which the outward rate is scaled down to 0 at the boundary (the operator is continuous, so Model Exchange needs no event for it)"><Real unit="1" start="0.1" min="1e-6" max="1"/></ScalarVariable>
    <!-- 104 --><ScalarVariable name="augmented_error" valueReference="103" causality="parameter" variability="fixed" initial="exact" description="Anti-windup: adapt on the augmented error s - xi, the part of the sliding variable the estimates are answerable for, where xi' = -K xi + g_hat (u - u_raw) is the part that the clamping of the output causes (0 while unsaturated; false = the paper's law)"><Boolean start="false"/></ScalarVariable>
    <!-- 105 --><ScalarVariable name="xi_theta" valueReference="104" causality="local" variability="continuous" initial="calculated" description="Augmented error: the auxiliary state xi, pitch (0 unless augmented_error and the output is or was clamped)"><Real declaredType="SlidingVariable"/></ScalarVariable>
    <!-- 106 --><ScalarVariable name="xi_psi" valueReference="105" causality="local" variability="continuous" initial="calculated" description="Augmented error: the auxiliary state xi, yaw"><Real declaredType="SlidingVariable"/></ScalarVariable>
    <!-- 107 --><ScalarVariable name="der_xi_theta" valueReference="106" causality="local" variability="continuous" initial="calculated" description="Rate of xi_theta: -K_theta xi_theta + (g_hat (u - u_raw))_1"><Real unit="rad/s2" derivative="105"/></ScalarVariable>
    <!-- 108 --><ScalarVariable name="der_xi_psi" valueReference="107" causality="local" variability="continuous" initial="calculated" description="Rate of xi_psi: -K_psi xi_psi + (g_hat (u - u_raw))_2"><Real unit="rad/s2" derivative="106"/></ScalarVariable>
    <!-- 109 --><ScalarVariable name="saturated_steps" valueReference="108" causality="local" variability="discrete" initial="calculated" description="Co-Simulation: the number of steps taken (fmi2DoStep, fmi3DoStep) from a point at which saturated was true, so that a host can have the time at the limits without reading saturated at every point; 0 after initialization, and 0 in Model Exchange"><Integer/></ScalarVariable>
    <!-- 110 --><ScalarVariable name="lag_compensation" valueReference="109" causality="parameter" variability="fixed" initial="exact" description="Compensation (a sampled controller: needs sample_period &gt; 0). Send the law's output through the lead (1 + tau_hat s) / (1 + lag_filter s) per axis, the approximate inverse of the motors' first-order lag, bilinear transform at sample_period; the adaptation keeps the law's own output (false = the paper's law)"><Boolean start="false"/></ScalarVariable>
    <!-- 111 --><ScalarVariable name="tau_p_hat" valueReference="110" causality="parameter" variability="fixed" initial="exact" description="Compensation: the controller's estimate of the pitch motor's lag (the plant's tau_p) for lag_compensation and the predictor's motor model (0: no lag on this axis)"><Real declaredType="Time" start="0.02" min="0" max="10"/></ScalarVariable>
    <!-- 112 --><ScalarVariable name="tau_y_hat" valueReference="111" causality="parameter" variability="fixed" initial="exact" description="Compensation: the controller's estimate of the yaw motor's lag (the plant's tau_y)"><Real declaredType="Time" start="0.02" min="0" max="10"/></ScalarVariable>
    <!-- 113 --><ScalarVariable name="lag_filter" valueReference="112" causality="parameter" variability="fixed" initial="exact" description="Compensation: time constant tau_f of the lead's pole; the lead's high-frequency gain is tau_hat / tau_f"><Real declaredType="Time" start="0.005" min="1e-6" max="10"/></ScalarVariable>
    <!-- 114 --><ScalarVariable name="delay_compensation" valueReference="113" causality="parameter" variability="fixed" initial="exact" description="Compensation (needs sample_period &gt; 0). The law acts on the state predicted prediction_horizon ahead, and on the reference there: the rate estimate moved forward by its own lag (the velocity filter's group delay 2 velocity_damping / (2 pi velocity_cutoff), or half a sample for backward_difference), then the law's own model with its estimate of the motors integrated over the horizon under the commands already sent (false = the paper's law)"><Boolean start="false"/></ScalarVariable>
    <!-- 115 --><ScalarVariable name="prediction_horizon" valueReference="114" causality="parameter" variability="fixed" initial="exact" description="Compensation: how far ahead the predictor looks: the output delay plus half the sample period (the laboratory rig: 1 ms + 1 ms)"><Real declaredType="Time" start="0.002" min="0" max="1"/></ScalarVariable>
    <!-- 116 --><ScalarVariable name="feasible_reference" valueReference="115" causality="parameter" variability="fixed" initial="exact" description="Compensation: stretch the built-in minimum-jerk move to the shortest duration, at least ref_duration, for which the nominal model's feedforward voltage (with tau_hat du/dt when lag_compensation is on) stays within ref_voltage_margin * Vp_max and Vy_max (false = the paper's reference)"><Boolean start="false"/></ScalarVariable>
    <!-- 117 --><ScalarVariable name="ref_voltage_margin" valueReference="116" causality="parameter" variability="fixed" initial="exact" description="Compensation: the fraction of Vp_max and Vy_max that a feasible reference's feedforward may use; the rest is left for the feedback"><Real unit="1" start="0.8" min="0.01" max="1"/></ScalarVariable>
    <!-- 118 --><ScalarVariable name="ref_duration_used" valueReference="117" causality="local" variability="fixed" initial="calculated" description="The duration of the minimum-jerk move the controller tracks: ref_duration, or the stretched one with feasible_reference"><Real declaredType="Time"/></ScalarVariable>
    <!-- 119 --><ScalarVariable name="motor_p_hat" valueReference="118" causality="local" variability="discrete" initial="calculated" description="Compensation: the controller's estimate of the pitch motor's output from the commands it sent and tau_p_hat (the commands themselves when tau_p_hat = 0)"><Real declaredType="Voltage"/></ScalarVariable>
    <!-- 120 --><ScalarVariable name="motor_y_hat" valueReference="119" causality="local" variability="discrete" initial="calculated" description="Compensation: the controller's estimate of the yaw motor's output"><Real declaredType="Voltage"/></ScalarVariable>
  </ModelVariables>

  <ModelStructure>
    <Outputs>
      <Unknown index="11" dependencies="1 2 3 4 5 6 7 8 9 10 52 53 54 55 56 57 58 59 60 61 62 63 64 65" dependenciesKind="dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent"/>
      <Unknown index="12" dependencies="1 2 3 4 5 6 7 8 9 10 52 53 54 55 56 57 58 59 60 61 62 63 64 65" dependenciesKind="dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent"/>
      <Unknown index="13" dependencies="1 3 5 7" dependenciesKind="tunable constant tunable constant"/>
      <Unknown index="14" dependencies="2 4 6 8" dependenciesKind="tunable constant tunable constant"/>
      <Unknown index="15" dependencies="1 5" dependenciesKind="constant constant"/>
      <Unknown index="16" dependencies="2 6" dependenciesKind="constant constant"/>
      <Unknown index="17" dependencies="5" dependenciesKind="constant"/>
      <Unknown index="18" dependencies="6" dependenciesKind="constant"/>
    </Outputs>
    <Derivatives>
      <Unknown index="73" dependencies="1 2 3 4 5 6 7 8 52 53 54 55 56 57 58 59 60 61 105 106" dependenciesKind="dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent"/>
      <Unknown index="74" dependencies="1 2 3 4 5 6 7 8 52 53 54 55 56 57 58 59 60 61 105 106" dependenciesKind="dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent"/>
      <Unknown index="75" dependencies="1 2 3 4 5 6 7 8 52 53 54 55 56 57 58 59 60 61 105 106" dependenciesKind="dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent"/>
      <Unknown index="76" dependencies="1 2 3 4 5 6 7 8 52 53 54 55 56 57 58 59 60 61 105 106" dependenciesKind="dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent"/>
      <Unknown index="77" dependencies="1 2 3 4 5 6 7 8 52 53 54 55 56 57 58 59 60 61 105 106" dependenciesKind="dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent"/>
      <Unknown index="78" dependencies="1 2 3 4 5 6 7 8 52 53 54 55 56 57 58 59 60 61 105 106" dependenciesKind="dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent"/>
      <Unknown index="79" dependencies="1 2 3 4 5 6 7 8 52 53 54 55 56 57 58 59 60 61 105 106" dependenciesKind="dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent"/>
      <Unknown index="80" dependencies="1 2 3 4 5 6 7 8 52 53 54 55 56 57 58 59 60 61 105 106" dependenciesKind="dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent"/>
      <Unknown index="81" dependencies="1 2 3 4 5 6 7 8 52 53 54 55 56 57 58 59 60 61 105 106" dependenciesKind="dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent"/>
      <Unknown index="82" dependencies="1 2 3 4 5 6 7 8 52 53 54 55 56 57 58 59 60 61 105 106" dependenciesKind="dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent"/>
      <Unknown index="83" dependencies="1 2 3 4 5 6 7 8 9 10 52 53 54 55 56 57 58 59 60 61 62 63 64 65 105 106" dependenciesKind="dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent"/>
      <Unknown index="84" dependencies="1 2 3 4 5 6 7 8 9 10 52 53 54 55 56 57 58 59 60 61 62 63 64 65 105 106" dependenciesKind="dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent"/>
      <Unknown index="85" dependencies="1 2 3 4 5 6 7 8 9 10 52 53 54 55 56 57 58 59 60 61 62 63 64 65 105 106" dependenciesKind="dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent"/>
      <Unknown index="86" dependencies="1 2 3 4 5 6 7 8 9 10 52 53 54 55 56 57 58 59 60 61 62 63 64 65 105 106" dependenciesKind="dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent"/>
      <Unknown index="107" dependencies="1 2 3 4 5 6 7 8 9 10 52 53 54 55 56 57 58 59 60 61 62 63 64 65 105 106" dependenciesKind="dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent"/>
      <Unknown index="108" dependencies="1 2 3 4 5 6 7 8 9 10 52 53 54 55 56 57 58 59 60 61 62 63 64 65 105 106" dependenciesKind="dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent dependent"/>
    </Derivatives>
    <InitialUnknowns>
      <Unknown index="11"/>
      <Unknown index="12"/>
      <Unknown index="13"/>
      <Unknown index="14"/>
      <Unknown index="15"/>
      <Unknown index="16"/>
      <Unknown index="17"/>
      <Unknown index="18"/>
      <Unknown index="52"/>
      <Unknown index="53"/>
      <Unknown index="54"/>
      <Unknown index="55"/>
      <Unknown index="56"/>
      <Unknown index="57"/>
      <Unknown index="58"/>
      <Unknown index="59"/>
      <Unknown index="60"/>
      <Unknown index="61"/>
      <Unknown index="62"/>
      <Unknown index="63"/>
      <Unknown index="64"/>
      <Unknown index="65"/>
      <Unknown index="73"/>
      <Unknown index="74"/>
      <Unknown index="75"/>
      <Unknown index="76"/>
      <Unknown index="77"/>
      <Unknown index="78"/>
      <Unknown index="79"/>
      <Unknown index="80"/>
      <Unknown index="81"/>
      <Unknown index="82"/>
      <Unknown index="83"/>
      <Unknown index="84"/>
      <Unknown index="85"/>
      <Unknown index="86"/>
      <Unknown index="105"/>
      <Unknown index="106"/>
      <Unknown index="107"/>
      <Unknown index="108"/>
    </InitialUnknowns>
  </ModelStructure>
</fmiModelDescription>
