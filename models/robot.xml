<!--
  pr-sim personal robot: a two-wheeled inverted pendulum whose upper body
  tilts sideways on a roll actuator (paper, section II; Figs. 3 and 5).

  Frames follow the paper: x forward, y toward the LEFT wheel, z up.
  Positive roll tips the top toward -y; positive pitch tips it forward.

  Parameters (SI units) and where they come from are in README.md,
  section "The model". The upper body is the paper's M = 18.0 kg with its
  centre of gravity h = 0.40 m above the roll axis; its roll-axis inertia is
  J = I_cg + M h^2 = 0.32 + 2.88 = 3.20 kg m^2 (the paper's 2.85 would need a
  negative I_cg). The roll axis is the axle line, r = 0.10 m above the floor,
  where a real roll actuator sits on the axle housing.
-->
<mujoco model="pr_robot">
  <compiler angle="radian" autolimits="true"/>

  <default>
    <default class="pr">
      <geom contype="0" conaffinity="0"/>
      <default class="visual">
        <geom group="2" contype="0" conaffinity="0" density="0"/>
      </default>
      <default class="collision">
        <!-- robot collision geoms touch the floor (conaffinity=1 there), never each other -->
        <geom group="3" contype="1" conaffinity="0" condim="3" density="0" friction="1.0 0.005 0.0001"/>
        <default class="tyre">
          <!--
            Crowned tyre: an ellipsoid r = 0.10 m in the wheel plane and 0.025 m
            half-width across it (the drawn tyre is 0.05 m wide), so the contact
            never reaches farther than 0.025 m from the wheel's mid-plane (the old
            0.10 m sphere was 0.20 m wide and touched kerbs 5 cm beside the wheel).
            The contact is a physical radial spring-damper, k = 175 kN/m and
            c = 1000 N s/m (static deflection 1.01 mm under the 176.6 N wheel load):
            solimp 0.01 makes MuJoCo's soft constraint a penalty spring, and the
            direct solref (-k (1-imp) A, -c (1-imp) A) with
            A = body_invweight0 of the wheel (0.108038 1/kg for this model).
            pr_sim/sim/tyre.py derives and rewrites these from tyre_stiffness and
            tyre_damping whenever a scenario is built (and after a payload changes
            the masses); see its docstring. Friction: elliptic cone (isotropic);
            tyre.py sets impratio (4.86 here) so the friction rows neither creep much nor
            oscillate at half the sample rate.
            A cylinder is drawn for looks.
            priority="1": the tyre's solref/solimp are used as they are instead
            of being averaged with the floor's defaults (solmix).
          -->
          <geom type="ellipsoid" size="0.10 0.10 0.025" priority="1" solref="-18717.54 -106.957"
                solimp="0.01 0.01 0.001 0.5 2" friction="1.0 0.005 0.0001"/>
        </default>
      </default>
      <default class="wheel_joint">
        <!-- armature: reflected motor rotor inertia 5e-5 kg m^2 x gear 20^2 -->
        <joint type="hinge" axis="0 1 0" armature="0.02" damping="0.02" frictionloss="0.0"/>
      </default>
      <default class="wheel_motor">
        <!-- ctrl is MOTOR torque [N m]; x gear 20 = wheel torque; 1.0 N m peak -> 20 N m at the wheel -->
        <motor gear="20" ctrlrange="-1.0 1.0"/>
      </default>
      <default class="roll_joint">
        <!--
          Backdrivable roll actuator (section II-A): small gear ratio (10),
          Coulomb friction 0.3 N m, viscous 0.2 N m s/rad, rotor 1e-4 kg m^2
          x 10^2 reflected. Mechanical stops at +/-0.45 rad.
        -->
        <joint type="hinge" axis="1 0 0" armature="0.01" damping="0.2" frictionloss="0.3"
               range="-0.45 0.45"/>
      </default>
      <default class="roll_motor">
        <!-- 3.5 N m motor x gear 10 = 35 N m at the joint: half of (robot weight) x d/2 = 71 N m, so it cannot lift a wheel -->
        <motor gear="10" ctrlrange="-3.5 3.5"/>
      </default>
    </default>
  </default>

  <asset>
    <material name="body_grey" rgba="0.75 0.77 0.80 1"/>
    <material name="housing_dark" rgba="0.25 0.27 0.30 1"/>
    <material name="tyre_black" rgba="0.08 0.08 0.08 1"/>
    <material name="hub_silver" rgba="0.6 0.6 0.62 1"/>
    <material name="basket_blue" rgba="0.20 0.40 0.75 1"/>
  </asset>

  <worldbody>
    <!-- lower body: axle housing with batteries and wheel motors; its origin is the axle centre -->
    <body name="base" pos="0 0 0.10" childclass="pr">
      <freejoint name="root"/>
      <inertial pos="0 0 0" mass="14.0" diaginertia="0.13 0.13 0.21"/>
      <geom name="housing_visual" class="visual" type="box" size="0.15 0.15 0.06" material="housing_dark"/>
      <geom name="housing_collision" class="collision" type="box" size="0.15 0.15 0.06"/>

      <body name="wheel_left" pos="0 0.20 0">
        <joint name="wheel_left" class="wheel_joint"/>
        <inertial pos="0 0 0" mass="2.0" diaginertia="0.006 0.012 0.006"/>
        <geom name="wheel_left_visual" class="visual" type="cylinder" size="0.10 0.025" euler="1.5707963 0 0" material="tyre_black"/>
        <geom name="wheel_left_hub" class="visual" type="cylinder" size="0.05 0.027" euler="1.5707963 0 0" material="hub_silver"/>
        <geom name="wheel_left_tyre" class="tyre" euler="1.5707963 0 0"/>
        <site name="wheel_left_touch" type="sphere" size="0.115" rgba="0 0 0 0"/>
      </body>

      <body name="wheel_right" pos="0 -0.20 0">
        <joint name="wheel_right" class="wheel_joint"/>
        <inertial pos="0 0 0" mass="2.0" diaginertia="0.006 0.012 0.006"/>
        <geom name="wheel_right_visual" class="visual" type="cylinder" size="0.10 0.025" euler="1.5707963 0 0" material="tyre_black"/>
        <geom name="wheel_right_hub" class="visual" type="cylinder" size="0.05 0.027" euler="1.5707963 0 0" material="hub_silver"/>
        <geom name="wheel_right_tyre" class="tyre" euler="1.5707963 0 0"/>
        <site name="wheel_right_touch" type="sphere" size="0.115" rgba="0 0 0 0"/>
      </body>

      <!-- upper body on the roll hinge; roll axis = axle line -->
      <body name="upper" pos="0 0 0">
        <joint name="roll" class="roll_joint"/>
        <!-- M = 18 kg, cg 0.40 m above the roll axis, I_cg = diag(0.32, 0.30, 0.20) -->
        <inertial pos="0 0 0.40" mass="18.0" diaginertia="0.32 0.30 0.20"/>
        <geom name="column_visual" class="visual" type="capsule" fromto="0 0 0.06 0 0 0.30" size="0.04" material="body_grey"/>
        <geom name="trunk_visual" class="visual" type="box" pos="0 0 0.45" size="0.13 0.15 0.17" material="body_grey"/>
        <geom name="basket_visual" class="visual" type="box" pos="0 0 0.66" size="0.14 0.16 0.04" material="basket_blue"/>
        <geom name="head_visual" class="visual" type="sphere" pos="0.08 0 0.74" size="0.05" material="housing_dark"/>
        <geom name="trunk_collision" class="collision" type="box" pos="0 0 0.45" size="0.13 0.15 0.17"/>
        <geom name="basket_collision" class="collision" type="box" pos="0 0 0.66" size="0.14 0.16 0.04"/>
        <!-- IMU (VG440-like) at the upper body's centre-of-gravity height on the body's centre line -->
        <site name="imu" pos="0 0 0.40" size="0.015" rgba="1 0.5 0 1"/>
      </body>
    </body>
  </worldbody>

  <actuator>
    <motor name="wheel_left" class="wheel_motor" joint="wheel_left"/>
    <motor name="wheel_right" class="wheel_motor" joint="wheel_right"/>
    <motor name="roll" class="roll_motor" joint="roll"/>
  </actuator>

  <sensor>
    <!-- hardware: read by pr_sim/sensors.py, which adds noise, bias, quantisation and delay -->
    <accelerometer name="imu_acc" site="imu"/>
    <gyro name="imu_gyro" site="imu"/>
    <framequat name="imu_quat" objtype="site" objname="imu"/>
    <jointpos name="enc_wheel_left" joint="wheel_left"/>
    <jointpos name="enc_wheel_right" joint="wheel_right"/>
    <jointpos name="enc_roll" joint="roll"/>
    <!-- ground truth for metrics only: wheel normal forces -->
    <touch name="fz_left" site="wheel_left_touch"/>
    <touch name="fz_right" site="wheel_right_touch"/>
    <!-- ground truth: each tyre's contacts reduced to their net force and its centre of pressure (world) -->
    <contact name="cop_left" geom1="wheel_left_tyre" num="1" data="found force pos" reduce="netforce"/>
    <contact name="cop_right" geom1="wheel_right_tyre" num="1" data="found force pos" reduce="netforce"/>
  </sensor>

  <keyframe>
    <!-- standing still, upright, at rest on the tyres (1.01 mm static deflection: 176.6 N / 175 kN/m) -->
    <key name="home" qpos="0 0 0.098991 1 0 0 0 0 0 0"/>
  </keyframe>
</mujoco>
