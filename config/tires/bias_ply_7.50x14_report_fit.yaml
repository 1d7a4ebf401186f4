# Fitted by tire-shell fit to 'report_fit' (report.yaml) from bias_ply_7.50x14; see provenance.
# tire_shell_ros tire file. SI units; the unit is part of every key.
# Source: "An Analog for the Rolling Pneumatic Tire Under Load", section VI, constants listed
# under Eq. 53 (imperial in the report, converted here), KA from section IV, c̄ from Eq. 55.
name: bias_ply_7.50x14_report_fit
description: 'Standard bias ply passenger tire, 7.50x14 (KA = 350)'
provenance: 'tire-shell fit ''report_fit'' (report.yaml, 11 observations, cost 2.99189) from bias_ply_7.50x14:
  shell.youngs_modulus_Pa = 12444244 +- 3.1e+05 (was 17236893, shared with belted); loss.structural_g
  = 0.38179712 +- 0.12 (was 0.2, shared with belted). Base file: rho = 1e-4 lbf*s^2/in^4,
  E = 2500 psi, a = 12.35 in, a0 = 13.35 in, h = 1.50 in, b_w = 4.625 in (section VI);
  KA = 350 (section IV); c_bar = 0.13 (Eq. 55); 24 psi (section VI). structural_g is ours:
  the report gives no value (see structural_g below).'
shell:
  density_kg_m3: 1068.6895     # 1e-4 lbf*s^2/in^4
  youngs_modulus_Pa: 12444244.258471888  # fitted (base 17236893.2: 2500 psi)
  structural_radius_m: 0.31369  # a = 12.35 in, to the shell mid-line
  outer_radius_m: 0.33909       # a0 = 13.35 in, outside surface; V = Omega * a0
  thickness_m: 0.0381           # h = 1.50 in
  width_m: 0.117475             # b_w = 4.625 in
foundation:
  KA: 350.0                      # dimensionless foundation modulus k_bar / alpha^2 (Eq. 18)
loss:
  viscous_c_bar: 0.13           # Eq. 55
  structural_g: 0.38179711514680204  # fitted (base 0.2: ours: structural drag = viscous drag at 20 mph (bias ply, 24 psi, theta0 0.375))
inflation_pressure_Pa: 165474.18  # 24 psi
validity:
  near_critical_fraction: 0.9   # flag near_critical_speed above 90 % of the critical speed
  weak_decay_threshold: 0.1     # flag weak_wave_decay where exp(-d*pi) > 0.1 (Eq. 41b, 44)
  max_speed_mps: 150.0          # faster is invalid input, not physics (540 km/h)
  max_pressure_Pa: 1000000.0    # higher inflation is invalid input (10 bar)
