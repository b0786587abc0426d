# Vehicle parameter set `paper` (SPEC.md §3). SI units. Keys = tv_sim.params.VehicleParams fields.
name: paper
description: >
  Taherian et al. (ITSC 2021) Table I mass/inertia/geometry; C-segment track; lateral Magic
  Formula tyres (understeering in the linear range and at the limit); 20 ms motor lag.
m: 1360.0            # kg
iz: 2050.0           # kg m^2
r_eff: 0.3           # m
lf: 1.43             # m, C.G. to front axle
lr: 1.21             # m, C.G. to rear axle
tf: 1.5              # m, front track (paper silent)
tr: 1.5              # m, rear track (paper silent)
b_f: 12.0            # 1/rad, Magic Formula B front
b_r: 14.0            # 1/rad, Magic Formula B rear
c_shape: 1.3         # -, Magic Formula C
e_curv: -0.5         # -, Magic Formula E
lambda_f: 0.85       # -, front peak-friction factor
lambda_r: 1.0        # -, rear peak-friction factor
tau_m: 0.02          # s, motor torque lag
t_max: 1000.0        # N m, motor torque limit per wheel
rho: 1.2             # kg/m^3
cd_a: 0.7            # m^2
c_rr: 0.015          # -
g: 9.81              # m/s^2
steering_ratio: 16.0 # -, steering-wheel angle / road-wheel angle
v_min: 1.0           # m/s, slip-angle speed floor
