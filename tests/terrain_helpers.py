"""Shared constants of the Ch. 8 closed-loop tests: the HRP-4 of Sect. 8.3 on a coarser grid."""

G = 9.81
ETA = 3.6  # Sect. 8.3
COM_HEIGHT = G / ETA**2  # z̄_c = g/η² ≈ 0.757 m

# HRP-4 of Sect. 8.3 (η 3.6, T_s 0.8 = 0.5 SS + 0.3 DS, d_zz 0.03) on a coarser grid (δ 0.1) to keep the tests short
TOML = f"""
extends = "hrp4"
[robot]
com_height = {COM_HEIGHT!r}
zmp_box_x = 0.09
zmp_box_y = 0.09
[gait]
timing = "fixed"
step_duration = 0.8
single_support_fraction = 0.625
first_support = "left"
[mpc]
sampling_time = 0.1
control_horizon = 1.0
preview_horizon = 2.0
[terrain]
enabled = true
vertical_zmp_box = 0.03
height_weight = 10.0
"""
