# gcs vehicle file (docs/flatness.md format), read by gcs and by the bundled simulator. Derived from
# sim/data/default.yaml (the 0.468 kg Luukkonen 2011 quadrotor); three times the linear air drag
# (k = 0.75 N·s/m).
# Write exponents with a decimal point (2.98e-6, not 3e-6): YAML 1.1 readers take "3e-6" for a string.
name: drag3x
mass_kg: 0.468                                  # m, kg
inertia_kgm2: [4.856e-3, 4.856e-3, 8.801e-3]    # [Ix, Iy, Iz], kg·m², principal, body x forward, z along thrust
arm_length_m: 0.225                             # l, m, rotor axis to centre of mass
thrust_factor: 2.98e-6                          # b, N·s²/rad²: rotor thrust b·Ω²
drag_factor: 1.14e-7                            # d, N·m·s²/rad²: rotor reaction torque d·Ω²
rotor_inertia_kgm2: 3.357e-5                    # I_r, kg·m², one rotor about its axis (gyroscopic term, eq. 9)
rotor_speed_min_radps: 100.0                    # Ω_min, rad/s: idle; min thrust 4·b·Ω_min² = 0.12 N
rotor_speed_max_radps: 1000.0                   # Ω_max, rad/s: max thrust 4·b·Ω_max² = 11.9 N, thrust/weight 2.6
motor_time_constant_s: 0.02                     # first-order lag commanded → actual rotor speed, s
linear_drag_coeff: 0.75                         # k, N·s/m: isotropic air drag −k·v, 3 × the default 0.25
gravity_mps2: 9.81                              # g, m/s²
# Hover: every rotor at sqrt(m·g / 4b) = 620.6 rad/s.
