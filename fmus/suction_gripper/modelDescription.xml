<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="2.0" modelName="suction_gripper" guid="{5b1c2d0e-7f3a-4e8b-9c61-2a4f0d8e9b17}"
  description="Payload on a compliant suction cup and strut with a 6-axis F/T sensor and seal failure (evoplan vendor plant)"
  generationTool="evoplan (hand-written C)" variableNamingConvention="flat" numberOfEventIndicators="0">
  <CoSimulation modelIdentifier="suction_gripper" canHandleVariableCommunicationStepSize="true"
    canNotUseMemoryManagementFunctions="false" canGetAndSetFMUstate="false" canSerializeFMUstate="false">
    <SourceFiles>
      <File name="suction_gripper.c"/>
    </SourceFiles>
  </CoSimulation>
  <UnitDefinitions>
    <Unit name="m"><BaseUnit m="1"/></Unit>
    <Unit name="kg"><BaseUnit kg="1"/></Unit>
    <Unit name="s"><BaseUnit s="1"/></Unit>
    <Unit name="1"><BaseUnit/></Unit>
    <Unit name="Hz"><BaseUnit s="-1"/></Unit>
    <Unit name="m/s2"><BaseUnit m="1" s="-2"/></Unit>
    <Unit name="rad/s"><BaseUnit rad="1" s="-1"/></Unit>
    <Unit name="rad/s2"><BaseUnit rad="1" s="-2"/></Unit>
    <Unit name="N"><BaseUnit kg="1" m="1" s="-2"/></Unit>
    <Unit name="N.m"><BaseUnit kg="1" m="2" s="-2"/></Unit>
    <Unit name="kg.m2"><BaseUnit kg="1" m="2"/></Unit>
    <Unit name="N/m"><BaseUnit kg="1" s="-2"/></Unit>
    <Unit name="N.s/m"><BaseUnit kg="1" s="-1"/></Unit>
    <Unit name="N.m/rad"><BaseUnit kg="1" m="2" s="-2" rad="-1"/></Unit>
    <Unit name="N.m.s/rad"><BaseUnit kg="1" m="2" s="-1" rad="-1"/></Unit>
  </UnitDefinitions>
  <DefaultExperiment startTime="0" stopTime="1" stepSize="0.001"/>
  <ModelVariables>
    <!-- 1 -->
    <ScalarVariable name="acceleration_x" valueReference="0" causality="input" variability="continuous" description="linear acceleration of the mount origin, gravity excluded, x (sensor frame)">
      <Real unit="m/s2" start="0.0"/>
    </ScalarVariable>
    <!-- 2 -->
    <ScalarVariable name="acceleration_y" valueReference="1" causality="input" variability="continuous" description="linear acceleration of the mount origin, gravity excluded, y (sensor frame)">
      <Real unit="m/s2" start="0.0"/>
    </ScalarVariable>
    <!-- 3 -->
    <ScalarVariable name="acceleration_z" valueReference="2" causality="input" variability="continuous" description="linear acceleration of the mount origin, gravity excluded, z (sensor frame)">
      <Real unit="m/s2" start="0.0"/>
    </ScalarVariable>
    <!-- 4 -->
    <ScalarVariable name="gravity_x" valueReference="3" causality="input" variability="continuous" description="gravity, x (sensor frame)">
      <Real unit="m/s2" start="0.0"/>
    </ScalarVariable>
    <!-- 5 -->
    <ScalarVariable name="gravity_y" valueReference="4" causality="input" variability="continuous" description="gravity, y (sensor frame)">
      <Real unit="m/s2" start="0.0"/>
    </ScalarVariable>
    <!-- 6 -->
    <ScalarVariable name="gravity_z" valueReference="5" causality="input" variability="continuous" description="gravity, z (sensor frame)">
      <Real unit="m/s2" start="0.0"/>
    </ScalarVariable>
    <!-- 7 -->
    <ScalarVariable name="angular_velocity_x" valueReference="6" causality="input" variability="continuous" description="angular velocity of the sensor frame, x (sensor frame)">
      <Real unit="rad/s" start="0.0"/>
    </ScalarVariable>
    <!-- 8 -->
    <ScalarVariable name="angular_velocity_y" valueReference="7" causality="input" variability="continuous" description="angular velocity of the sensor frame, y (sensor frame)">
      <Real unit="rad/s" start="0.0"/>
    </ScalarVariable>
    <!-- 9 -->
    <ScalarVariable name="angular_velocity_z" valueReference="8" causality="input" variability="continuous" description="angular velocity of the sensor frame, z (sensor frame)">
      <Real unit="rad/s" start="0.0"/>
    </ScalarVariable>
    <!-- 10 -->
    <ScalarVariable name="angular_acceleration_x" valueReference="9" causality="input" variability="continuous" description="angular acceleration of the sensor frame, x (sensor frame)">
      <Real unit="rad/s2" start="0.0"/>
    </ScalarVariable>
    <!-- 11 -->
    <ScalarVariable name="angular_acceleration_y" valueReference="10" causality="input" variability="continuous" description="angular acceleration of the sensor frame, y (sensor frame)">
      <Real unit="rad/s2" start="0.0"/>
    </ScalarVariable>
    <!-- 12 -->
    <ScalarVariable name="angular_acceleration_z" valueReference="11" causality="input" variability="continuous" description="angular acceleration of the sensor frame, z (sensor frame)">
      <Real unit="rad/s2" start="0.0"/>
    </ScalarVariable>
    <!-- 13 -->
    <ScalarVariable name="mass" valueReference="12" causality="parameter" variability="fixed" description="object mass">
      <Real unit="kg" start="1.0"/>
    </ScalarVariable>
    <!-- 14 -->
    <ScalarVariable name="com_x" valueReference="13" causality="parameter" variability="fixed" description="object centre of mass, x (sensor frame)">
      <Real unit="m" start="0.0"/>
    </ScalarVariable>
    <!-- 15 -->
    <ScalarVariable name="com_y" valueReference="14" causality="parameter" variability="fixed" description="object centre of mass, y (sensor frame)">
      <Real unit="m" start="0.0"/>
    </ScalarVariable>
    <!-- 16 -->
    <ScalarVariable name="com_z" valueReference="15" causality="parameter" variability="fixed" description="object centre of mass, z (sensor frame)">
      <Real unit="m" start="0.075"/>
    </ScalarVariable>
    <!-- 17 -->
    <ScalarVariable name="inertia_xx" valueReference="16" causality="parameter" variability="fixed" description="object rotational inertia about its centre of mass, xx (sensor axes)">
      <Real unit="kg.m2" start="0.0008333333333333333"/>
    </ScalarVariable>
    <!-- 18 -->
    <ScalarVariable name="inertia_yy" valueReference="17" causality="parameter" variability="fixed" description="object rotational inertia about its centre of mass, yy (sensor axes)">
      <Real unit="kg.m2" start="0.0008333333333333333"/>
    </ScalarVariable>
    <!-- 19 -->
    <ScalarVariable name="inertia_zz" valueReference="18" causality="parameter" variability="fixed" description="object rotational inertia about its centre of mass, zz (sensor axes)">
      <Real unit="kg.m2" start="0.00125"/>
    </ScalarVariable>
    <!-- 20 -->
    <ScalarVariable name="strut_mass" valueReference="19" causality="parameter" variability="fixed" description="strut and cup housing mass (rigid on the sensor)">
      <Real unit="kg" start="0.0106"/>
    </ScalarVariable>
    <!-- 21 -->
    <ScalarVariable name="strut_length" valueReference="20" causality="parameter" variability="fixed" description="strut length along +z">
      <Real unit="m" start="0.05"/>
    </ScalarVariable>
    <!-- 22 -->
    <ScalarVariable name="strut_diameter" valueReference="21" causality="parameter" variability="fixed" description="strut diameter">
      <Real unit="m" start="0.01"/>
    </ScalarVariable>
    <!-- 23 -->
    <ScalarVariable name="stiffness_lateral" valueReference="22" causality="parameter" variability="fixed" description="cup and strut stiffness along sensor x and y">
      <Real unit="N/m" start="40000.0"/>
    </ScalarVariable>
    <!-- 24 -->
    <ScalarVariable name="stiffness_axial" valueReference="23" causality="parameter" variability="fixed" description="cup and strut stiffness along sensor z">
      <Real unit="N/m" start="200000.0"/>
    </ScalarVariable>
    <!-- 25 -->
    <ScalarVariable name="stiffness_tilt" valueReference="24" causality="parameter" variability="fixed" description="tilt stiffness about sensor x and y">
      <Real unit="N.m/rad" start="50.0"/>
    </ScalarVariable>
    <!-- 26 -->
    <ScalarVariable name="damping_lateral" valueReference="25" causality="parameter" variability="fixed" description="damping along sensor x and y">
      <Real unit="N.s/m" start="100.0"/>
    </ScalarVariable>
    <!-- 27 -->
    <ScalarVariable name="damping_axial" valueReference="26" causality="parameter" variability="fixed" description="damping along sensor z">
      <Real unit="N.s/m" start="200.0"/>
    </ScalarVariable>
    <!-- 28 -->
    <ScalarVariable name="damping_tilt" valueReference="27" causality="parameter" variability="fixed" description="tilt damping about sensor x and y">
      <Real unit="N.m.s/rad" start="0.1"/>
    </ScalarVariable>
    <!-- 29 -->
    <ScalarVariable name="suction_force" valueReference="28" causality="parameter" variability="fixed" description="vacuum holding force of the cup">
      <Real unit="N" start="100.0"/>
    </ScalarVariable>
    <!-- 30 -->
    <ScalarVariable name="friction_coefficient" valueReference="29" causality="parameter" variability="fixed" description="friction coefficient between cup and object">
      <Real unit="1" start="0.5"/>
    </ScalarVariable>
    <!-- 31 -->
    <ScalarVariable name="sensor_cutoff" valueReference="30" causality="parameter" variability="fixed" description="F/T sensor first-order low-pass cutoff (0 = no filter)">
      <Real unit="Hz" start="100.0"/>
    </ScalarVariable>
    <!-- 32 -->
    <ScalarVariable name="accelerometer_cutoff" valueReference="31" causality="parameter" variability="fixed" description="accelerometer first-order low-pass cutoff (0 = no filter)">
      <Real unit="Hz" start="20.0"/>
    </ScalarVariable>
    <!-- 33 -->
    <ScalarVariable name="force_noise_std" valueReference="32" causality="parameter" variability="fixed" description="F/T force noise standard deviation">
      <Real unit="N" start="0.2"/>
    </ScalarVariable>
    <!-- 34 -->
    <ScalarVariable name="torque_noise_std" valueReference="33" causality="parameter" variability="fixed" description="F/T torque noise standard deviation">
      <Real unit="N.m" start="0.005"/>
    </ScalarVariable>
    <!-- 35 -->
    <ScalarVariable name="accelerometer_noise_std" valueReference="34" causality="parameter" variability="fixed" description="accelerometer noise standard deviation">
      <Real unit="m/s2" start="0.05"/>
    </ScalarVariable>
    <!-- 36 -->
    <ScalarVariable name="internal_step" valueReference="35" causality="parameter" variability="fixed" description="largest internal integration step">
      <Real unit="s" start="0.0001"/>
    </ScalarVariable>
    <!-- 37 -->
    <ScalarVariable name="sensor_force_x" valueReference="36" causality="output" variability="continuous" initial="calculated" description="F/T sensor force reading (on the sensor), x (sensor frame)">
      <Real unit="N"/>
    </ScalarVariable>
    <!-- 38 -->
    <ScalarVariable name="sensor_force_y" valueReference="37" causality="output" variability="continuous" initial="calculated" description="F/T sensor force reading (on the sensor), y (sensor frame)">
      <Real unit="N"/>
    </ScalarVariable>
    <!-- 39 -->
    <ScalarVariable name="sensor_force_z" valueReference="38" causality="output" variability="continuous" initial="calculated" description="F/T sensor force reading (on the sensor), z (sensor frame)">
      <Real unit="N"/>
    </ScalarVariable>
    <!-- 40 -->
    <ScalarVariable name="sensor_torque_x" valueReference="39" causality="output" variability="continuous" initial="calculated" description="F/T sensor torque reading (about the sensor origin), x (sensor frame)">
      <Real unit="N.m"/>
    </ScalarVariable>
    <!-- 41 -->
    <ScalarVariable name="sensor_torque_y" valueReference="40" causality="output" variability="continuous" initial="calculated" description="F/T sensor torque reading (about the sensor origin), y (sensor frame)">
      <Real unit="N.m"/>
    </ScalarVariable>
    <!-- 42 -->
    <ScalarVariable name="sensor_torque_z" valueReference="41" causality="output" variability="continuous" initial="calculated" description="F/T sensor torque reading (about the sensor origin), z (sensor frame)">
      <Real unit="N.m"/>
    </ScalarVariable>
    <!-- 43 -->
    <ScalarVariable name="strut_force_x" valueReference="42" causality="output" variability="continuous" initial="calculated" description="physical force of strut and object on the sensor, before the sensor, x (sensor frame)">
      <Real unit="N"/>
    </ScalarVariable>
    <!-- 44 -->
    <ScalarVariable name="strut_force_y" valueReference="43" causality="output" variability="continuous" initial="calculated" description="physical force of strut and object on the sensor, before the sensor, y (sensor frame)">
      <Real unit="N"/>
    </ScalarVariable>
    <!-- 45 -->
    <ScalarVariable name="strut_force_z" valueReference="44" causality="output" variability="continuous" initial="calculated" description="physical force of strut and object on the sensor, before the sensor, z (sensor frame)">
      <Real unit="N"/>
    </ScalarVariable>
    <!-- 46 -->
    <ScalarVariable name="strut_torque_x" valueReference="45" causality="output" variability="continuous" initial="calculated" description="physical torque of strut and object about the sensor origin, before the sensor, x (sensor frame)">
      <Real unit="N.m"/>
    </ScalarVariable>
    <!-- 47 -->
    <ScalarVariable name="strut_torque_y" valueReference="46" causality="output" variability="continuous" initial="calculated" description="physical torque of strut and object about the sensor origin, before the sensor, y (sensor frame)">
      <Real unit="N.m"/>
    </ScalarVariable>
    <!-- 48 -->
    <ScalarVariable name="strut_torque_z" valueReference="47" causality="output" variability="continuous" initial="calculated" description="physical torque of strut and object about the sensor origin, before the sensor, z (sensor frame)">
      <Real unit="N.m"/>
    </ScalarVariable>
    <!-- 49 -->
    <ScalarVariable name="accelerometer_x" valueReference="48" causality="output" variability="continuous" initial="calculated" description="accelerometer reading at the mount, gravity excluded, x (sensor frame)">
      <Real unit="m/s2"/>
    </ScalarVariable>
    <!-- 50 -->
    <ScalarVariable name="accelerometer_y" valueReference="49" causality="output" variability="continuous" initial="calculated" description="accelerometer reading at the mount, gravity excluded, y (sensor frame)">
      <Real unit="m/s2"/>
    </ScalarVariable>
    <!-- 51 -->
    <ScalarVariable name="accelerometer_z" valueReference="50" causality="output" variability="continuous" initial="calculated" description="accelerometer reading at the mount, gravity excluded, z (sensor frame)">
      <Real unit="m/s2"/>
    </ScalarVariable>
    <!-- 52 -->
    <ScalarVariable name="seed" valueReference="0" causality="parameter" variability="fixed" description="sensor noise seed">
      <Integer start="0"/>
    </ScalarVariable>
    <!-- 53 -->
    <ScalarVariable name="attached" valueReference="0" causality="output" variability="discrete" initial="calculated" description="true while the cup holds the object">
      <Boolean/>
    </ScalarVariable>
  </ModelVariables>
  <ModelStructure>
    <Outputs>
      <Unknown index="37"/>
      <Unknown index="38"/>
      <Unknown index="39"/>
      <Unknown index="40"/>
      <Unknown index="41"/>
      <Unknown index="42"/>
      <Unknown index="43"/>
      <Unknown index="44"/>
      <Unknown index="45"/>
      <Unknown index="46"/>
      <Unknown index="47"/>
      <Unknown index="48"/>
      <Unknown index="49"/>
      <Unknown index="50"/>
      <Unknown index="51"/>
      <Unknown index="53"/>
    </Outputs>
    <InitialUnknowns>
      <Unknown index="37"/>
      <Unknown index="38"/>
      <Unknown index="39"/>
      <Unknown index="40"/>
      <Unknown index="41"/>
      <Unknown index="42"/>
      <Unknown index="43"/>
      <Unknown index="44"/>
      <Unknown index="45"/>
      <Unknown index="46"/>
      <Unknown index="47"/>
      <Unknown index="48"/>
      <Unknown index="49"/>
      <Unknown index="50"/>
      <Unknown index="51"/>
      <Unknown index="53"/>
    </InitialUnknowns>
  </ModelStructure>
</fmiModelDescription>
