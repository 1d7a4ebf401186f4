"""Unit conversions for the report's imperial figures (section VI) and for CLI input."""

INCH_m = 0.0254
LBF_N = 4.4482216152605
PSI_Pa = LBF_N / INCH_m**2          # 6894.757... Pa
MPH_mps = 0.44704
KMH_mps = 1.0 / 3.6
# lbf·s²/in⁴ -> kg/m³: the report's ρ = 1e-4 lbf·s²/in⁴ is 1068.7 kg/m³
LBF_S2_PER_IN4_kg_m3 = LBF_N / INCH_m**4
