# Observation file for `tire-shell fit` (format: docs/fit.md, issue 14): the numbers and
# comparisons of the report's sections VI and VII that the model can be asked about.
# "An Analog for the Rolling Pneumatic Tire Under Load" (shared/seed report); every entry's
# `source` names the section and figure. SI units throughout: 1 mph = 0.44704 m/s,
# 1 psi = 6894.757 Pa. The report's setting: θ0 = 0.375 rad (Figs. 5-15), viscous loss
# c̄ = 0.13 at 24 and 40 psi (section VI), structural loss at 24 psi (section VII).
#
# How the sigmas are chosen (the comment above each entry names its rule in brackets):
#   speed read   a crossing or peak the text gives as "about N mph", read off a 0-120 mph
#                axis: 2 mph (0.89408 m/s).
#   speed range  a range the text gives ("somewhere between forty and sixty"): the midpoint,
#                sigma = half the range.
#   peak of a    Fig. 10 plots "typical values" without naming the tire, and a maximum's place
#   flat curve   on a flat top reads less sharply: 5 mph (2.2352 m/s), for each tire.
#   pressure     a pressure the text quotes as "about" (28.5, 25.5, 43, 49 psi): 2 % of the
#                value (0.5-1 psi), a few per cent, as a curve on a pressure axis reads.
#
# `free` is the fit shipped as config/tires/*_report_fit.yaml: the shell constant whose fit has
# the lowest cost of the three tried one at a time (h, E, a; docs/claims.md compares them),
# with the structural g shared by both tires, since section VII gives one loss law for both.
# `tire-shell claims --refit` reruns the comparison and rewrites the shipped fit.
name: report_fit
description: >-
  The report's printed results (sections VI and VII): the constants that reproduce them.
tires:
  bias: bias_ply_7.50x14
  belted: belted_7.50x14
free:
  - {key: shell.youngs_modulus_Pa, tires: [bias, belted], bounds: [6894757.0, 34473786.0]}
  - {key: loss.structural_g, tires: [bias, belted], bounds: [0.0, 2.0]}
observations:
  # --- section VI, viscous loss (c̄ = 0.13, Eq. 55) ---------------------------------------
  # Fig. 5: "at about 40 miles an hour the radial tire exhibits a growth of the contact patch
  # which makes the two equal" [speed read]. At 24 psi: Fig. 6's crossover at that pressure is
  # 40 mph too, and load = p0·a·b_w·(θF + θA) (Eq. 53 without shear), so the crossings coincide
  # in the model: the fit weighs that one speed twice, as the report states it twice.
  - {tires: [bias, belted], quantity: crossover_speed_mps, of: patch_length_rad,
     theta0: 0.375, pressure_Pa: 165474.18, loss: viscous, value: 17.8816, sigma: 0.89408,
     source: "section VI, Fig. 5"}
  # Fig. 6: "this situation reverses at a rolling velocity of about 40 miles per hour" (24 psi)
  # [speed read].
  - {tires: [bias, belted], quantity: crossover_speed_mps, of: load_N,
     theta0: 0.375, pressure_Pa: 165474.18, loss: viscous, value: 17.8816, sigma: 0.89408,
     source: "section VI, Fig. 6, 24 psi"}
  # Fig. 6: "at a higher inflation pressure of 40 psi ... the crossover point ... occurs at
  # about 30 miles per hour" [speed read].
  - {tires: [bias, belted], quantity: crossover_speed_mps, of: load_N,
     theta0: 0.375, pressure_Pa: 275790.29, loss: viscous, value: 13.4112, sigma: 0.89408,
     source: "section VI, Fig. 6, 40 psi"}
  # Fig. 8: "at somewhere between forty and sixty miles per hour the belted tire begins to show
  # higher pressures" (the four cases: both pressures) [speed range]: 50 ± 10 mph.
  - {tires: [bias, belted], quantity: crossover_speed_mps, of: max_pressure_Pa,
     theta0: 0.375, pressure_Pa: 165474.18, loss: viscous, value: 22.352, sigma: 4.4704,
     source: "section VI, Fig. 8, 24 psi"}
  - {tires: [bias, belted], quantity: crossover_speed_mps, of: max_pressure_Pa,
     theta0: 0.375, pressure_Pa: 275790.29, loss: viscous, value: 22.352, sigma: 4.4704,
     source: "section VI, Fig. 8, 40 psi"}
  # Fig. 10: "the wave length of bending displacement behind the contact patch reaches a
  # minimum at about 40 miles per hour": b_A peaks there [peak of a flat curve]. The figure
  # does not name its tire: both are held to it.
  - {tire: bias, quantity: peak_speed_mps, of: wavenumber_aft, theta0: 0.375,
     pressure_Pa: 165474.18, loss: viscous, value: 17.8816, sigma: 2.2352,
     source: "section VI, Fig. 10"}
  - {tire: belted, quantity: peak_speed_mps, of: wavenumber_aft, theta0: 0.375,
     pressure_Pa: 165474.18, loss: viscous, value: 17.8816, sigma: 2.2352,
     source: "section VI, Fig. 10"}
  # --- section VII, structural loss, 24 psi ---------------------------------------------------
  # Fig. 14: "The static maximum pressure for the belted tire is about 25.5 psi while for the
  # bias ply tire it is about 28.5 psi" [pressure]. At rest the loss is off (Eq. 23, either
  # law).
  - {tire: bias, quantity: max_pressure_Pa, speed_mps: 0.0, theta0: 0.375,
     pressure_Pa: 165474.18, loss: structural, value: 196500.58, sigma: 3930.01,
     source: "section VII, Fig. 14"}
  - {tire: belted, quantity: max_pressure_Pa, speed_mps: 0.0, theta0: 0.375,
     pressure_Pa: 165474.18, loss: structural, value: 175816.31, sigma: 3516.33,
     source: "section VII, Fig. 14"}
  # Fig. 14: "at 120 miles per hour it is about 49 psi while for the bias ply tire the maximum
  # pressure at this speed is about 43 psi" [pressure]. 120 mph = 53.6448 m/s.
  - {tire: bias, quantity: max_pressure_Pa, speed_mps: 53.6448, theta0: 0.375,
     pressure_Pa: 165474.18, loss: structural, value: 296474.56, sigma: 5929.49,
     source: "section VII, Fig. 14"}
  - {tire: belted, quantity: max_pressure_Pa, speed_mps: 53.6448, theta0: 0.375,
     pressure_Pa: 165474.18, loss: structural, value: 337843.11, sigma: 6756.86,
     source: "section VII, Fig. 14"}
  # Not here, in docs/claims.md instead: Fig. 13's drag peak "such as represented here by the
  # 20 mile per hour calculated point" and Fig. 12's bias ply load dip "up to about 20 miles an
  # hour". The rate-independent loss is fully on at any speed above rest, so the model's drag
  # is largest and its bias ply load smallest at the rolling limit (no peak inside the speed
  # range for peak_speed_mps); the claims table checks both at the report's 20 mph sampling.
